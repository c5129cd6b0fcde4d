"""A library motion plays with its trims on every path, not only from the transport.

The control room's trims (offset, gain, mute per joint) were applied by the transport and the
timeline only: a gesture command, Copy me, a show, a voice command and ``play``/``render`` of
``LIB::NAME`` played the untrimmed model, so a joint the operator had muted moved again.
"""

from __future__ import annotations

from concurrent.futures import Future
from types import SimpleNamespace

import numpy as np
import pytest

from core.game.modes import CommandMode
from core.game.spotter import GestureEvent
from core.errors import LibraryError
from core.io.library import Library, Motion
from core.io.library.transfer import library_model
from core.sound.show_runner import prepare_show
from core.sound.shows import Show, ShowItem
from core.upg.rollout import rollout_motion
from core.upg.trims import JointTrim
from tests.test_playback_engine import wave

MUTED = {"r_shoulder_roll": JointTrim(mute=True), "r_elbow": JointTrim(offset_deg=10.0)}


def _library() -> Library:
    lib = Library()
    lib.add(Motion(name="bow", model=wave(name="bow"), trims=dict(MUTED)))
    return lib


def _is_trimmed(model) -> None:
    assert "r_shoulder_roll" not in model.joint_names          # muted: it holds rest
    times = np.linspace(0.0, 2.0, 21)
    elbow = np.asarray(rollout_motion(model, times))[:, model.joint_names.index("r_elbow")]
    plain = wave(name="bow")
    untrimmed = np.asarray(rollout_motion(plain, times))[:, plain.joint_names.index("r_elbow")]
    assert np.allclose(elbow - untrimmed, 10.0, atol=1e-6)


def test_played_model_applies_the_trims_and_leaves_the_model_alone():
    motion = _library().get("bow")
    _is_trimmed(motion.played_model())
    assert "r_shoulder_roll" in motion.model.joint_names
    assert Motion(name="raw").played_model() is None


def test_play_and_render_of_lib_name_play_the_trimmed_model():
    _is_trimmed(library_model(_library(), "bow", "lib.upglib::bow"))


def test_every_joint_muted_is_a_clear_error_naming_the_motion():
    lib = Library()
    lib.add(Motion(name="bow", model=wave(name="bow"),
                   trims={"r_shoulder_roll": JointTrim(mute=True), "r_elbow": JointTrim(mute=True)}))
    with pytest.raises(LibraryError, match="lib.upglib::bow"):
        library_model(lib, "bow", "lib.upglib::bow")


class _Engine:
    """Takes what a mode plays (the routing is what is tested here; the emulator tests play it)."""

    def __init__(self) -> None:
        self.state = SimpleNamespace(estop_latched=False)
        self.played = []

    def play(self, model, loop=False, name=None) -> Future:
        self.played.append(model)
        fut = Future()
        fut.set_result(None)
        return fut


def test_a_gesture_command_plays_the_trimmed_model():
    engine, lib = _Engine(), _library()
    mode = CommandMode(spotter=SimpleNamespace(), engine=engine, motions=lib.get, bindings={"wave": "bow"})
    outcome = mode.handle(GestureEvent("wave", 0.9, 0.0, 1.0, 1.0))
    assert outcome.action == "play"
    _is_trimmed(engine.played[0])


def test_a_show_plays_the_trimmed_model(tmp_path):
    lib = _library()
    items = prepare_show(lib, Show("s", [ShowItem("bow")]), tmp_path)
    _is_trimmed(items[0].model)
