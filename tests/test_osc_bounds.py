"""OSC coordinates have the limits of ``udp://``: finite, at most ``MAX_ABS_COORD`` in magnitude, else malformed.

Before, ``/joint head 1 1e30 0 0`` became a valid joint 1e30 m away in the recording
(the angle maths squares coordinates: inf), while ``udp://`` dropped it as malformed.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import SimpleUDPClient

from core.joint_sets import OPENNI
from core.sources import open_source
from core.sources.recorder import Recorder
from core.sources.udp_json import MAX_ABS_COORD

pytestmark = pytest.mark.timeout(120)

HEAD = OPENNI.joints.index("head")


from tests.test_sources_udp import _wait  # noqa: E402  (the sources' liveness wait)


def _msg(address: str, *args):
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build()


def _head_with(value: object, axis: int, kind: str | None):
    """``/joint head 1 x y z`` with ``value`` on ``axis`` as OSC type ``kind`` (None: python-osc's guess)."""
    b = OscMessageBuilder("/joint")
    b.add_arg("head")
    b.add_arg(1)
    for k in range(3):
        b.add_arg(value, kind) if k == axis else b.add_arg(0.0)
    return b.build()


def _send_and_count(url: str, bad: list, good) -> tuple:
    """Send ``bad`` then ``good`` messages; (malformed count, the frame ``good`` made)."""
    src = open_source(url)
    try:
        client = SimpleUDPClient(*src.bound)
        for m in [*bad, good]:
            client.send(m)
        assert _wait(lambda: src.stats().received >= 1)
        time.sleep(0.1)                        # a late bad datagram would still be counted
        return src.stats().dropped_malformed, src.latest().frame
    finally:
        src.close()


@pytest.mark.parametrize("value, kind", [(1e30, None), (-2e6, None), (2_000_000, None), (1e300, "d"),
                                          (-(2**40), "h"), (float("inf"), None)])
def test_osceleton_coordinate_out_of_range_is_malformed(value, kind):
    bad = [_head_with(value, axis, kind) for axis in range(3)]
    n, frame = _send_and_count("osc://127.0.0.1:0?format=osceleton", bad, _msg("/joint", "head", 1, 0.5, 1.5, 2.5))
    assert n == 3
    np.testing.assert_array_equal(frame.positions[HEAD], [0.5, 1.5, 2.5])


def test_the_limit_itself_is_accepted():
    edge = float(MAX_ABS_COORD)         # 1e6 is exact in float32
    n, frame = _send_and_count("osc://127.0.0.1:0?format=osceleton", [],
                               _msg("/joint", "head", 1, edge, -edge, 0.0))
    assert n == 0 and frame.valid[HEAD]
    np.testing.assert_array_equal(frame.positions[HEAD], [edge, -edge, 0.0])


@pytest.mark.parametrize("url, bad, good", [
    ("osc://127.0.0.1:0?format=nimate", _msg("/Head", 1e7, 0.0, 0.0), _msg("/Head", 0.5, 1.5, 2.5)),
    ("osc://127.0.0.1:0?format=dpkinect", _msg("/skel/1/head", 0.0, 0.0, 1e30, 1.0),
     _msg("/skel/1/head", 0.5, 1.5, 2.5, 1.0)),
])
def test_other_dialects_have_the_same_limit(url, bad, good):
    n, frame = _send_and_count(url, [bad], good)
    assert n == 1
    np.testing.assert_array_equal(frame.positions[0], [0.5, 1.5, 2.5])


def test_the_limit_holds_after_scale():
    # 2000 m is within the limit as sent, but 2e6 once scale=1000 (metres to millimetres) applies.
    n, frame = _send_and_count("osc://127.0.0.1:0?format=osceleton&scale=1000",
                               [_msg("/joint", "head", 1, 2000.0, 0.0, 0.0)], _msg("/joint", "head", 1, 1.0, 0.0, 0.0))
    assert n == 1
    np.testing.assert_array_equal(frame.positions[HEAD], [1000.0, 0.0, 0.0])


def _bundle(head_x: float) -> bytes:
    bb = OscBundleBuilder(IMMEDIATELY)
    for name in OPENNI.joints:
        bb.add_content(_msg("/joint", name, 1, head_x if name == "head" else 0.1, 0.5, 2.5))
    return bb.build()


def test_a_recording_keeps_no_absurd_joint_and_counts_it():
    src = open_source("osc://127.0.0.1:0?format=osceleton")
    rec = Recorder(src).start()
    try:
        client = SimpleUDPClient(*src.bound)
        for head_x in (0.0, 1e30, 0.0):          # one bundle = one frame
            client.send(_bundle(head_x))
            time.sleep(0.02)
        assert _wait(lambda: rec.n_frames >= 3)
        clip = rec.stop()
    finally:
        src.close()
    assert np.nanmax(np.abs(clip.positions)) <= MAX_ABS_COORD
    assert not clip.valid[1, HEAD] and clip.valid[1].sum() == OPENNI.n_joints - 1
    assert clip.meta["source_dropped"]["malformed"] == 1
