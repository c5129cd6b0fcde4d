"""``python -m core train`` and ``python -m core bench learn`` as real subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.upg.model import LearnedMotion
from core.upg.rollout import rollout_motion

REPO = Path(__file__).resolve().parent.parent


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=300)


def test_train_writes_a_motion_that_plays_back(msr_dir, tmp_path):
    clip = msr_dir / "a01_s01_e01_skeleton3D.txt"
    out = tmp_path / "wave.json"
    proc = _run("train", str(clip), "--optimizer", "fast", "--seed", "1", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "NRMSE" in proc.stdout and "r_shoulder_pitch" in proc.stdout
    motion = LearnedMotion.from_json(out.read_text())
    assert motion.meta["optimizer"] == "fast" and motion.meta["seed"] == 1
    assert motion.meta["robot_profile"] == "bioloid"
    # a sanity bound on one short, noisy clip (6.7 % since the chain counts the upper arm twice, 4.5 % before);
    # the learning figures that matter are bench learn's and bench continue's over every clip
    assert motion.meta["metrics"]["nrmse_mean"] < 8.0
    out_rollout = rollout_motion(motion, np.linspace(0, motion.duration, 50))
    assert np.all(np.isfinite(out_rollout))
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temporary file


def test_train_into_a_library_and_errors(msr_dir, tmp_path, capsys):
    from core.cli import main

    clip = msr_dir / "a02_s01_e01_skeleton3D.txt"
    lib = tmp_path / "moves.upglib"
    assert main(["train", str(clip), "-o", f"{lib}::wave"]) == 0
    assert lib.exists()
    capsys.readouterr()
    assert main(["train", str(tmp_path / "missing.txt"), "-o", str(tmp_path / "x.json")]) == 2
    assert "missing.txt" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["train", str(clip), "--optimizer", "sgd", "-o", "x.json"])
    assert exc.value.code == 2


def test_bench_learn_prints_table_and_writes_json(msr_dir, tmp_path):
    out = tmp_path / "bench.json"
    proc = _run("bench", "learn", str(msr_dir), "--optimizers", "fast", "--subjects", "5", "--actions", "1",
                "--jobs", "2", "--json", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "conv. rate %" in proc.stdout and "not held out" in proc.stdout
    doc = json.loads(out.read_text())
    (row,) = doc["rows"]
    assert set(row) >= {"method", "convergence_rate", "mean_nrmse", "median_nrmse", "train_time_median_s",
                        "train_time_total_s"}
    assert row["method"] == "fast" and row["n_clips"] == 3
    # what the motion does between the 15 fps samples, at the robot's rate
    assert 0 <= row["beyond_range_p95_pct"] <= row["beyond_range_max_pct"] and 0 <= row["overspeed_ticks_pct"] <= 100
    assert all(t["beyond_range_pct"] is not None for t in doc["trajectories"] if t["joint"] is not None)
    assert "beyond p95/max %" in proc.stdout
    assert {t["subject"] for t in doc["trajectories"]} == {5}
    assert doc["rows_heldout"][0]["n_trajectories"] == row["n_trajectories"]
    assert all(t["method"] == "fast" for t in doc["trajectories"])
    empty = _run("bench", "learn", str(tmp_path), "--optimizers", "fast")
    assert empty.returncode == 2
