"""The science of the mission: beliefs, expected information, ergodic planning, baselines and
the closed loop, as plain functions and dataclasses with no I/O."""
