"""The installed package (non-editable) finds or makes its URDF without the checkout."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_non_editable_install_runs_simulate(tmp_path):
    # Build from a copy of the sources so the build leaves nothing in the checkout.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "twin", "telemetry"):
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        copy(ROOT / name, src / name)
    target = tmp_path / "site"
    res = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target",
         str(target), str(src)],
        capture_output=True, text=True, timeout=600,
    )
    assert res.returncode == 0, res.stderr
    assert not (target / "urdf").exists()  # the repository's urdf/ is not shipped
    env = {**os.environ, "PYTHONPATH": str(target)}
    run = subprocess.run(
        [sys.executable, "-m", "twin", "simulate", "--seconds", "0.3", "--json", "--no-plot",
         "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env,
    )
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["fell"] is False
    # It really ran the installed copy, not the checkout.
    where = subprocess.run([sys.executable, "-c", "import twin; print(twin.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path, env=env)
    assert str(target) in where.stdout
    # `twin urdf` writes into the current folder, never into the installed package.
    made = subprocess.run([sys.executable, "-m", "twin", "urdf"], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path, env=env)
    assert made.returncode == 0, made.stderr
    assert (tmp_path / "unicycle.urdf").read_text(encoding="utf-8").startswith("<?xml")
    assert not (target / "urdf").exists()
