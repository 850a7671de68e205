"""A regular (non-editable) install works on its own, away from the checkout."""

import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                    "-q", "-w", str(out), str(ROOT)], check=True, capture_output=True)
    return next(out.glob("flycore-*.whl"))


def test_wheel_installs_only_names_of_its_own(wheel):
    with zipfile.ZipFile(wheel) as z:
        tops = {n.split("/")[0] for n in z.namelist()}
        names = z.namelist()
    assert {t for t in tops if not t.endswith(".dist-info")} == {"flycore", "flycore_server"}
    assert "flycore/presets/hover.yaml" in names
    assert {"flycore/data/buchner1971_receptor_directions.csv",
            "flycore/data/LICENSE-drosophila_eye_map.txt"} <= set(names)  # the measured eye
    assert {"flycore_server/web/index.html", "flycore_server/web/app.js"} <= set(names)


def test_installed_wheel_runs_outside_the_checkout(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True,
                               check=True).stdout.strip())
    # The dependencies come from this interpreter's site-packages (appended after the new
    # venv's own, so the wheel's flycore wins and no editable finder is loaded): the test
    # proves the wheel, not the network.
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "-q", str(wheel)], check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()

    def flycore(*args):
        return subprocess.run([env_dir / "bin" / "flycore", *args], cwd=work,
                              capture_output=True, text=True, timeout=300)

    where = subprocess.run([py, "-c", "import flycore; print(flycore.__file__)"], cwd=work,
                           capture_output=True, text=True, check=True).stdout
    assert str(env_dir) in where and str(ROOT) not in where
    presets = flycore("presets")
    assert presets.returncode == 0 and "hover " in presets.stdout, presets.stderr
    run = flycore("run", "hover", "--duration", "0.02", "--out", "x.csv")
    assert run.returncode == 0, run.stderr
    assert len((work / "x.csv").read_text().splitlines()) == 1 + 41  # header + 0..20 ms
    bench = flycore("bench", "--help")
    assert bench.returncode == 0 and "--json" in bench.stdout
