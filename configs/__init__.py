"""Packaged configuration: ``default.toml`` and robot models under ``robots/``."""
