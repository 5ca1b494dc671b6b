"""Install from a wheel, as a user would, and run from another directory (issue 12).

The wheel is built from a copy of the packages (so the checkout stays clean), installed into a
fresh venv without pip, whose dependencies come from this venv's site-packages through a
``.pth`` line (no download; the editable install's finder there is not run, since path
entries of a ``.pth`` file are not site directories): what runs is the installed wheel only.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("common", "configs", "devices", "interact", "render", "sim")


def _run(cmd: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(cwd)}  # no PYTHONPATH, no venv of ours
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The venv's bin/ with the wheel of this checkout installed."""
    pytest.importorskip("setuptools", minversion="77")
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in PACKAGES:
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    wheels = root / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                        "--no-build-isolation", "-w", str(wheels), str(src)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (wheel,) = wheels.glob("interact-*.whl")
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; "
                              "print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "_interact_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                        "--no-deps", "--no-index", str(wheel)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return env_dir / "bin"


def test_the_wheel_runs_simulate_and_demo_from_another_directory(installed, tmp_path):
    """Issue 12: the wheel ships every default config (read through importlib.resources),
    ``simulate`` and ``demo --headless`` run from elsewhere, MuJoCo's warnings write no
    MUJOCO_LOG.TXT into the working directory, and --keyframes names the set everywhere."""
    where = _run([str(installed / "python"), "-c", "import configs, interact, sim; "
                  "print(interact.__file__); print(configs.__file__)"], tmp_path)
    assert where.returncode == 0, where.stderr
    assert all(line.startswith(str(installed.parent)) for line in where.stdout.split())
    interact = str(installed / "interact")
    r = _run([interact, "simulate", "--duration", "0.5", "--out", "t.csv"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "site-packages/configs/paper.toml" in r.stdout and (tmp_path / "t.csv").is_file()
    r = _run([interact, "demo", "--headless", "--no-video", "--duration", "1.2"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "strong push to the chest" in r.stdout and "fell" in r.stdout
    shipped = installed.parent.glob("lib/python*/site-packages/configs")
    kset = next(shipped) / "keyframes" / "paper.toml"
    for cmd in (["pose", "--at", "b=stand_up"], ["keyframes", "list"]):
        r = _run([interact, *cmd, "--keyframes", str(kset)], tmp_path)
        assert r.returncode == 0, (cmd, r.stderr)
    r = _run([interact, "simulate", "--impact", "at=0.2,force=1e12,h=1,pos=0,dir=0",
              "--duration", "0.5"], tmp_path)
    assert r.returncode == 2 and "MuJoCo" in r.stderr and "character 0" in r.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
