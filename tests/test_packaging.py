"""The built wheel ships the Hydra config tree: ``rsac-train --cfg job`` works outside the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_ships_conf_and_composes_outside_checkout(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels)],
        check=True,
        capture_output=True,
    )
    (whl,) = wheels.glob("rsac_rl-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert "rsac_rl/conf/config.yaml" in names and "rsac_rl/conf/algo/rsac.yaml" in names
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "RL_WARNINGS": "0"}
    code = "import rsac_rl.cli.train as t, sys; print(t.__file__); sys.argv=['rsac-train', '--cfg', 'job']; t.main()"
    p = subprocess.run([sys.executable, "-c", code], cwd=outside, env=env, capture_output=True, text=True, check=True)
    assert str(site) in p.stdout.splitlines()[0]  # the wheel's copy, not the checkout's
    assert "name: rsac" in p.stdout and "n_step: 5" in p.stdout
