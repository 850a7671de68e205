"""Numba checks only a cached function's own source file, so the plant kernel would keep
stale compiled callees (aero, kinematics, rotations, wind) after they are edited:
flycore keys its kernel cache by a digest of every kernel module (flycore._kernel_cache).
Reproduced before the fix: doubling the added-mass coefficient in aero.py and restoring
it left the tethered lift at 1.09 × weight instead of 0.98 until the cache was cleared."""

import shutil
from pathlib import Path

import numba

import flycore
from flycore import _kernel_cache


def test_kernel_cache_directory_is_named_by_the_kernel_sources():
    assert Path(numba.config.CACHE_DIR).name == f"kernels-{_kernel_cache.kernel_digest()}"


def test_editing_any_kernel_module_changes_the_cache_directory(tmp_path, monkeypatch):
    src = Path(flycore.__file__).parent
    copy = tmp_path / "flycore"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(_kernel_cache, "_SOURCES", copy)
    original = _kernel_cache.kernel_digest()
    assert original == _kernel_cache.kernel_digest()  # stable
    for name in ("aero.py", "kinematics.py", "rotations.py", "wind.py", "plant.py"):
        path = copy / name
        text = path.read_text()
        path.write_text(text + "\n# edited\n")
        assert _kernel_cache.kernel_digest() != original, name
        path.write_text(text)
    assert _kernel_cache.kernel_digest() == original
    (copy / "cli.py").write_text((copy / "cli.py").read_text() + "\n# no kernels here\n")
    assert _kernel_cache.kernel_digest() == original
