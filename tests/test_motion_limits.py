"""Bounds on learned motions (core/upg/limits.py): no motion file can make playback do unbounded work.

Issue 15, item 3: ``"duration": 1e-300`` passed validation and froze the
engine thread in the player's first step; 10^6 goal or amplitude knots made
multi-second gaps between goal packets. Each bound is tested at the limit
(accepted) and just past it (refused, naming the joint and field), and the
hostile motions are refused by ``play`` with exit code 2.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.cli import main
from core.errors import LibraryError
from core.io.library import Library, Motion, decode_bytes
from core.upg import limits
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import MotionPlayer

REPO = Path(__file__).resolve().parent.parent


def wave(duration: float = 4.0, n_goals: int = 5, n_amps: int = 3, n_osc: int = 2, n_joints: int = 2) -> dict:
    """A learner-shaped motion as JSON data: shared, evenly spread knots."""
    joints = []
    for j in range(n_joints):
        joints.append({
            "name": ["r_shoulder_pitch", "r_elbow", "l_shoulder_pitch", "l_elbow"][j],
            "discrete": {"y0": 10.0, "goal_times": (np.arange(n_goals) * duration / n_goals).tolist(),
                         "goals": np.linspace(0, 40, n_goals).tolist(), "b": 20.0, "d": 10.0},
            "rhythmic": {"freq_ratio": list(range(1, n_osc + 1)), "phase": [0.0] * n_osc,
                         "amp_times": (np.arange(n_amps) * duration / n_amps).tolist(),
                         "amplitudes": [[15.0] * n_amps for _ in range(n_osc)], "a": 10.0, "c": 5.0},
        })
    return {"schema_version": 1, "omega": 6.0, "duration": duration, "dt": 0.01, "meta": {}, "joints": joints}


def test_learner_shaped_motions_and_the_worst_admitted_one_pass():
    LearnedMotion.from_dict(wave())
    ten_minutes = wave(duration=600.0, n_goals=limits.MAX_KNOTS_PER_SCHEDULE, n_amps=1000, n_osc=3)
    LearnedMotion.from_dict(ten_minutes)  # 12,000 knots at 0.05 s: what the fast learner makes of 10 min
    worst = limits.worst_step_motion()
    assert len(worst.joints) == limits.MAX_JOINTS
    player = MotionPlayer(worst)
    player.set_tempo(2.0, smooth=False)
    out = np.array([player.step(0.01) for _ in range(200)])
    assert np.all(np.isfinite(out))


def _set(data: dict, path: str, value) -> dict:
    data = copy.deepcopy(data)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    node[keys[-1]] = value
    return data


@pytest.mark.parametrize("path, value, message", [
    ("duration", 1e-300, "field 'duration' is 1e-300"),
    ("duration", limits.MIN_DURATION_S * 0.99, "field 'duration'"),
    ("duration", limits.MAX_DURATION_S * 1.01, "field 'duration'"),
    ("dt", 1e-9, "field 'dt'"),
    ("dt", 1.0, "field 'dt'"),
    ("omega", 1e-9, "field 'omega'"),
    ("omega", 1e6, "field 'omega'"),
    ("joints.0.discrete.b", 1e300, "joint 'r_shoulder_pitch': field 'b'"),
    ("joints.0.discrete.d", 1e-300, "joint 'r_shoulder_pitch': field 'd'"),
    ("joints.1.rhythmic.a", 1e5, "joint 'r_elbow': field 'a'"),
    ("joints.1.rhythmic.c", 1e-5, "joint 'r_elbow': field 'c'"),
    ("joints.0.discrete.y0", 1e300, "field 'y0'"),
    ("joints.0.discrete.goals", [0.0, 1e9, 0.0, 0.0, 0.0], "field 'goals'"),
    ("joints.0.rhythmic.amplitudes", [[1e9, 0.0, 0.0], [0.0, 0.0, 0.0]], "field 'amplitudes'"),
    ("joints.0.discrete.goal_times", [0.0, 1e-300, 1.0, 2.0, 3.0], "field 'goal_times': knots 0 and 1"),
    ("joints.1.rhythmic.amp_times", [0.0, 1.0, 1.005], "joint 'r_elbow': field 'amp_times': knots 1 and 2"),
    ("joints.0.rhythmic.freq_ratio", [1.0, 100.0], "field 'freq_ratio'.*Hz"),
])
def test_values_past_a_limit_are_refused_naming_joint_and_field(path, value, message):
    with pytest.raises(ValueError, match=message):
        LearnedMotion.from_dict(_set(wave(), path, value))


def test_limits_themselves_are_accepted():
    for path, value in [("duration", limits.MIN_DURATION_S), ("duration", limits.MAX_DURATION_S),
                        ("dt", limits.MIN_DT_S), ("dt", limits.MAX_DT_S), ("omega", limits.MIN_OMEGA),
                        ("joints.0.discrete.b", limits.MAX_RATE), ("joints.0.rhythmic.c", limits.MIN_RATE),
                        ("joints.0.discrete.goal_times", [0.0, limits.MIN_KNOT_SPACING_S, 1.0, 2.0, 3.0])]:
        LearnedMotion.from_dict(_set(wave(), path, value))


def test_a_million_knots_are_refused():
    """10^6 knots gave 4 s gaps between goal packets; now refused (it counts, never steps them)."""
    n = 10**6
    times = (np.arange(n) * 1e-5).tolist()
    goals = wave(duration=10.0)
    goals["joints"][0]["discrete"].update(goal_times=times, goals=[0.0] * n)
    with pytest.raises(ValueError, match=f"joint 'r_shoulder_pitch': field 'goal_times' has {n} knots"):
        LearnedMotion.from_dict(goals)
    amps = wave(duration=10.0)
    amps["joints"][1]["rhythmic"].update(amp_times=times, amplitudes=[[1.0] * n, [1.0] * n])
    with pytest.raises(ValueError, match=f"joint 'r_elbow': field 'amp_times' has {n} knots"):
        LearnedMotion.from_dict(amps)


def test_counts_of_joints_oscillators_and_table_cells_are_bounded():
    names = [f"j{k}" for k in range(limits.MAX_JOINTS + 1)]
    joints = [JointModel(n, DiscretePart(0.0, [0.0], [0.0]), RhythmicPart.empty()) for n in names]
    with pytest.raises(ValueError, match=f"lists {limits.MAX_JOINTS + 1} joints"):
        LearnedMotion(tuple(joints), omega=6.0, duration=2.0)
    m = limits.MAX_OSCILLATORS_PER_JOINT + 1
    rhy = RhythmicPart(np.ones(m) * 0.5, np.zeros(m), [0.0], np.ones((m, 1)))
    with pytest.raises(ValueError, match=f"joint 'a': field 'freq_ratio' lists {m} oscillators"):
        LearnedMotion((JointModel("a", DiscretePart(0.0, [0.0], [0.0]), rhy),), omega=6.0, duration=2.0)
    # Knots spread so that no window is crowded, on many joints: the schedule table is what overflows.
    big = wave(duration=1200.0, n_goals=12_000, n_amps=12_000, n_osc=8, n_joints=4)
    for k, joint in enumerate(big["joints"]):  # distinct knots per joint: 4 x 24,000 events
        joint["discrete"]["goal_times"] = [t + (0.011 * k if t else 0.0) for t in joint["discrete"]["goal_times"]]
        joint["rhythmic"]["amp_times"] = [t + (0.05 + 0.011 * k if t else 0.0) for t in joint["rhythmic"]["amp_times"]]
    with pytest.raises(ValueError, match="table cells; at most"):
        LearnedMotion.from_dict(big)


def test_crowded_knots_across_joints_are_refused():
    """Each schedule spaced by the minimum, but 4 joints offset so that knots pile up in one window."""
    data = wave(duration=2.0, n_joints=4)
    for k, joint in enumerate(data["joints"]):
        base = 0.5 + 0.002 * k
        joint["discrete"]["goal_times"] = [0.0] + [base + 0.01 * i for i in range(5)]
        joint["discrete"]["goals"] = [0.0] * 6
    with pytest.raises(ValueError, match=r"20 distinct knot times \(of all joints\) fall within 0.1 s"):
        LearnedMotion.from_dict(data)


def test_a_library_refuses_a_model_past_the_limits():
    """The library's validation goes through the same limits (LearnedMotion.from_dict)."""
    lib = Library([Motion("wave", model=LearnedMotion.from_dict(wave()))])
    data = lib.to_bytes()
    import io
    import zipfile

    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist()}
    doc = json.loads(members["library.json"])
    doc["motions"][0]["model"]["duration"] = 1e-300
    members["library.json"] = json.dumps(doc).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, blob in members.items():
            zf.writestr(name, blob)
    with pytest.raises(LibraryError, match="show.upglib: motion 'wave', model: field 'duration' is 1e-300"):
        decode_bytes(buf.getvalue(), label="show.upglib")


def test_play_refuses_a_motion_that_would_freeze_the_engine(tmp_path, capsys):
    """The motion that froze the engine thread (issue 15, item 3): now exit code 2 before any sink opens."""
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(_set(wave(), "duration", 1e-300)))
    # A subprocess with a timeout: the old code never returned from the first step.
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "core", "play", str(path), "--sink", "mujoco", "--seconds", "1"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f"{path}: not a learned motion: field 'duration' is 1e-300" in proc.stderr
    assert "Traceback" not in proc.stderr
    path.write_text(json.dumps(_set(wave(), "joints.0.discrete.goal_times", [0.0, 1e-9, 1.0, 2.0, 3.0])))
    assert main(["play", str(path), "--sink", "mujoco", "--seconds", "1"]) == 2
    assert "joint 'r_shoulder_pitch': field 'goal_times'" in capsys.readouterr().err
