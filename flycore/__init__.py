"""flycore: an integrative model of insect flight control."""

__version__ = "0.1.0"
