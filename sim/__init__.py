"""The simulated physical world: smoke physics, targets, sensors and autopilots.

Never imports :mod:`mission_service`.
"""
