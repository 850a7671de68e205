"""flycore: an integrative model of insect flight control."""
