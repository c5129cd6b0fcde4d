"""The grey demonstration trace follows what plays while a loop is held.

Held, the player's motion time runs on past the hold point while its clock turns; the trace
took that time modulo the whole duration and dipped into the intro and outro while the robot
waved on (12.9 degrees apart on average, 50 at most, on the demo motion).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from core.io.library import Motion  # noqa: E402
from core.optim.synthetic import synthetic_motion, synthetic_trajectory  # noqa: E402
from core.upg.player import MotionPlayer  # noqa: E402


def test_the_demonstration_in_a_held_loop_is_the_loops_at_the_same_phase(qtbot):
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)
    try:
        motion = synthetic_motion(freq_hz=1.0, duration=4.0)
        model.library.add(Motion(name="wave", model=motion, trajectories={"robot": synthetic_trajectory(motion, 50.0)}))
        player = MotionPlayer(motion, loop=False)
        player.hold_loop(True)
        col = model.profile.joint_names.index("r_shoulder_pitch")
        gaps = []
        for _ in range(1200):                        # 12 s: held for about 9 s past the loop's end
            out = player.step(0.01)
            if player.holding and player.time > motion.loop_end + 0.5:
                demo = model.demonstration_at("wave", player.time, player.section)
                gaps.append(abs(out[0] - demo[col]))
        assert len(gaps) > 500
        assert np.mean(gaps) < 2.0 and np.max(gaps) < 6.0     # the amplitude is 15 degrees, the raise 80
    finally:
        model.shutdown()


def test_a_motion_renamed_while_it_plays_keeps_its_name_everywhere(qtbot):
    # The engine kept the old name: the status line, Hold ("nothing is playing"), Blend, the
    # playhead and the demonstration trace all lost the motion after a rename.
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)
    try:
        model.host.configure(None).result(60)            # an engine with no sink: nothing to connect
        motion = synthetic_motion(freq_hz=1.0, duration=4.0)
        model.library.add(Motion(name="wave", model=motion, trajectories={"robot": synthetic_trajectory(motion, 50.0)}))
        model.select("wave")
        model.play_selected(True)
        qtbot.waitUntil(lambda: model.host.engine.state.motion == "wave", timeout=30000)
        assert model.rename_motion("wave", "big wave")
        qtbot.waitUntil(lambda: model.host.engine.state.motion == "big wave", timeout=30000)
        assert model.playing_name == "big wave"
        st = model.host.engine.state
        assert model.demonstration_at(st.motion, st.motion_time, st.section) is not None
    finally:
        model.shutdown()
