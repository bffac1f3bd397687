"""A PX4 built from source, laid out by scripts/px4-sitl-from-source.sh, starts and is found
through COMPANION_PX4_SITL (the prebuilt PX4 stands in for a build tree)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from companion.sim.px4_sitl import Px4Sitl, find_px4_sitl

from .conftest import NO_PX4

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.px4
def test_a_source_build_is_laid_out_and_flies(tmp_path, monkeypatch):
    prebuilt = find_px4_sitl()
    if prebuilt is None:
        pytest.skip(NO_PX4)
    build = tmp_path / "PX4-Autopilot" / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    os.symlink(prebuilt / "bin" / "px4", build / "bin" / "px4")
    subprocess.run(["cp", str(prebuilt / "bin" / "px4-alias.sh"), str(build / "bin")], check=True)
    for name in (prebuilt / "px4-commands.txt").read_text().split():
        os.symlink("px4", build / "bin" / name)
    subprocess.run(["cp", "-R", str(prebuilt / "etc"), str(build / "etc")], check=True)
    dest = tmp_path / "sitl"
    out = subprocess.run(
        ["bash", str(ROOT / "scripts" / "px4-sitl-from-source.sh"), str(build.parent.parent),
         str(dest)], capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert f"COMPANION_PX4_SITL={dest}" in out.stdout
    monkeypatch.setenv("COMPANION_PX4_SITL", str(dest))
    assert find_px4_sitl() == dest.resolve()
    px4 = Px4Sitl(tmp_path / "run")
    try:
        px4.wait_started()
        assert "commander" in px4.shell("commander", "status") or px4.alive()
        assert px4.truth.samples > 0  # SIH's truth arrives
    finally:
        px4.stop()
