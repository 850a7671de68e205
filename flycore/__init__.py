"""flycore: an integrative model of insect flight control."""

from flycore._kernel_cache import key_cache_directory

__version__ = "0.1.0"

key_cache_directory()  # before any kernel is compiled or loaded
