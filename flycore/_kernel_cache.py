"""Where numba caches flycore's compiled kernels.

Numba's on-disk cache checks only the source file of each cached function. The plant
kernel calls kernels of other modules (aero, kinematics, rotations, wind), so after an
edit of, say, `flycore/aero.py` it would keep running the old compiled wing forces. The
cache directory is therefore keyed by a digest of every flycore module that defines
kernels: any edit starts a fresh cache (one compile, ≈ 30 s), never a stale one.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba.core.config

_SOURCES = Path(__file__).resolve().parent


def kernel_digest() -> str:
    """Digest of the sources of every flycore module with numba kernels."""
    h = hashlib.sha256()
    for path in sorted(_SOURCES.glob("*.py")):
        text = path.read_bytes()
        if b"@njit" in text:
            h.update(path.name.encode() + b"\0" + text)
    return h.hexdigest()[:16]


def key_cache_directory() -> None:
    """Point numba's cache at a directory named by :func:`kernel_digest`, inside
    NUMBA_CACHE_DIR when it is set, else beside the sources (or in ~/.cache/flycore
    where the sources are read-only)."""
    if numba.core.config.CACHE_DIR:
        base = Path(numba.core.config.CACHE_DIR)
    elif os.access(_SOURCES, os.W_OK):
        base = _SOURCES / "__pycache__"
    else:
        base = Path.home() / ".cache" / "flycore"
    numba.core.config.CACHE_DIR = str(base / f"kernels-{kernel_digest()}")
