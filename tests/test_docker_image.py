"""The Dockerfile, built and run for real (`make docker-check`, .ci/docker_check.py): a
minimal Debian bookworm root (python:3.11-slim's release and variant, cached outside the
repository), the Dockerfile's instructions carried out in it, its CMD started in a network
namespace of its own and asked for `/health` and `/`. Minutes: the `pip install .` of the
image fetches every dependency, as `docker build` does."""

import subprocess
import sys
from pathlib import Path

import pytest

CHECK = Path(__file__).resolve().parent.parent / ".ci" / "docker_check.py"
CANNOT_RUN = 77  # the script's exit status where chroot and namespaces are out of reach


def test_the_image_builds_from_the_dockerfile_and_serves_health_and_the_front_page():
    proc = subprocess.run([sys.executable, str(CHECK)], capture_output=True, text=True,
                          timeout=1500)
    report = proc.stdout + proc.stderr
    print(report[-4000:])
    if proc.returncode == CANNOT_RUN:
        pytest.skip(report.strip().splitlines()[-1])
    assert proc.returncode == 0, report[-6000:]
    assert "/health → [200, {'status': 'ok'" in report
    assert "/ → [200, 'text/html" in report
