"""Mirroring a replayed BVH whose rig the name matching does not know: stopped with the reason (it sent nothing
and said nothing before), and mirrored once a joint map is given in the address."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from core.sources.base import SourceError
from core.sources.file import open_file_source
from core.sources.registry import parse_source
from tests.test_io_bvh_rigs import MMD_NAMES, _mmd_file

REPO = Path(__file__).resolve().parents[1]


def _mirror(source: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", "mirror", "--source", source, "--sink", "mujoco",
                           "--seconds", "3", "--status-every", "0", "--no-realtime", *extra], cwd=REPO,
                          capture_output=True, text=True, timeout=240, env={**os.environ, "MUJOCO_GL": "egl"})


def _joint_map(tmp_path: Path) -> Path:
    path = tmp_path / "mmd.toml"
    path.write_text("".join(f'{role} = "{name}"\n' for name, role in MMD_NAMES.items()), encoding="utf-8")
    return path


@pytest.mark.parametrize("sync", ["--arrival-sync", "--no-arrival-sync"])   # tracked in the source / mirror thread
def test_an_unknown_rig_stops_the_mirror_with_the_joints_it_found(tmp_path, sync):
    src = _mmd_file(tmp_path)
    r = _mirror(f"file://{src}?loop=1", sync)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "error: mirroring stopped:" in r.stderr and "joints found:" in r.stderr and "joint_map=" in r.stderr
    assert "0 poses sent" in r.stdout


def test_a_joint_map_in_the_address_mirrors_the_rig(tmp_path):
    src = _mmd_file(tmp_path)
    r = _mirror(f"file://{src}?loop=1&joint_map={_joint_map(tmp_path)}")
    assert r.returncode == 0, r.stdout + r.stderr
    sent = int(r.stdout.split(" poses sent")[0].rsplit(" ", 1)[1])
    assert sent > 0 and "0 lost" in r.stdout


def test_file_source_rig_options_are_checked(tmp_path):
    src = _mmd_file(tmp_path)
    clip = open_file_source(parse_source(f"file://{src}?joint_map={_joint_map(tmp_path)}&up=y")).clip
    assert "left_elbow" in clip.joint_set.canonical
    with pytest.raises(SourceError, match="up must be auto, y or z"):
        open_file_source(parse_source(f"file://{src}?up=x"))
    with pytest.raises(SourceError, match="absent.toml: joint map not found"):
        open_file_source(parse_source(f"file://{src}?joint_map={tmp_path / 'absent.toml'}"))


def test_the_control_rooms_file_source_takes_the_same_address(tmp_path):
    pytest.importorskip("PySide6")
    from app.live_feed import SourceUnavailable, open_source

    src = _mmd_file(tmp_path)
    frames, label = open_source("file", f"file://{src}?joint_map={_joint_map(tmp_path)}")
    first = next(iter(frames))
    assert "left_elbow" in first.joint_set.canonical and label.startswith("file://")
    with pytest.raises(SourceUnavailable, match="up must be"):
        open_source("file", f"file://{src}?up=sideways")
