"""Motions and libraries written before sections and ramps (schema 1) load, play and save as schema 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.io.library import Library
from core.io.library.motion import Motion
from core.optim import fit
from core.optim.synthetic import synthetic_motion, synthetic_trajectory
from core.upg.model import SCHEMA_VERSION, LearnedMotion
from core.upg.player import MotionPlayer
from core.upg.rollout import rollout_motion

FIXTURES = Path(__file__).parent / "fixtures"


def test_a_schema_1_motion_file_loads_as_a_motion_without_a_loop_and_plays():
    raw = json.loads((FIXTURES / "motion_v1.json").read_text())
    assert raw["schema_version"] == 1 and "sections" not in raw
    motion = LearnedMotion.from_json(json.dumps(raw))
    assert not motion.has_loop and [s.name for s in motion.sections] == ["intro"]
    assert all(not j.discrete.has_ramps for j in motion.joints)
    out = rollout_motion(motion, np.linspace(0, motion.duration, 50))
    assert np.all(np.isfinite(out))
    player = MotionPlayer(motion, loop=True)
    assert np.all(np.isfinite([player.step(0.01) for _ in range(600)]))
    again = motion.to_dict()
    assert again["schema_version"] == SCHEMA_VERSION == 2
    assert again["sections"] == [{"name": "intro", "start": 0.0, "end": motion.duration}]
    assert LearnedMotion.from_dict(again).to_dict() == again


def test_a_library_written_by_the_old_code_loads_and_saves_in_the_new_schema(tmp_path):
    old = FIXTURES / "library_v1.upglib"
    lib = Library.load(old)
    assert lib.names() == ["wave_fast", "wave_enac"]
    for m in lib:
        assert m.model is not None and not m.model.has_loop
    path = tmp_path / "migrated.upglib"
    lib.save(path, backup=False)
    back = Library.load(path)
    for name in lib.names():
        a, b = lib[name].model, back[name].model
        assert b.to_dict()["schema_version"] == 2
        times = np.linspace(0, a.duration, 40)
        np.testing.assert_allclose(rollout_motion(a, times), rollout_motion(b, times))


def test_sections_and_ramps_survive_the_library(tmp_path):
    traj = synthetic_trajectory(synthetic_motion(1.0, 5.0), fps=30.0)
    motion = fit(traj, "fast")
    assert motion.has_loop and any(j.discrete.has_ramps for j in motion.joints)
    lib = Library()
    lib.add(Motion(name="wave", model=motion, trajectories={"robot": traj}, optimiser="fast"))
    path = tmp_path / "show.upglib"
    lib.save(path, backup=False)
    back = Library.load(path)["wave"].model
    assert (back.loop_start, back.loop_end) == (motion.loop_start, motion.loop_end)
    assert [s.name for s in back.sections] == [s.name for s in motion.sections]
    for a, b in zip(motion.joints, back.joints):
        np.testing.assert_array_equal(a.discrete.ramps, b.discrete.ramps)


@pytest.mark.parametrize("sections, message", [
    ([{"name": "loop", "start": 0.0, "end": 2.0}, {"name": "intro", "start": 2.0, "end": 4.0}], "in that order"),
    ([{"name": "intro", "start": 0.0, "end": 1.0}, {"name": "loop", "start": 1.5, "end": 4.0}], "must start where"),
    ([{"name": "intro", "start": 0.0, "end": 3.0}], "cover the motion"),
    ([{"name": "chorus", "start": 0.0, "end": 4.0}], "intro, loop or outro"),
])
def test_bad_sections_are_refused_naming_the_field(sections, message):
    d = synthetic_motion(1.0, 4.0).to_dict()
    d["sections"] = sections
    with pytest.raises(ValueError, match=message):
        LearnedMotion.from_dict(d)


def test_a_ramp_that_overruns_the_next_goal_is_refused():
    d = synthetic_motion(1.0, 4.0).to_dict()
    d["joints"][0]["discrete"]["ramps"] = [0.0, 5.0, 0.0]
    with pytest.raises(ValueError, match="ramps.*ends at"):
        LearnedMotion.from_dict(d)
