"""Service-wide configuration: the settings class read from the environment."""
