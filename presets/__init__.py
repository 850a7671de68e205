"""The preset scenarios, shipped as package data (`flycore.scenario.preset_paths`)."""
