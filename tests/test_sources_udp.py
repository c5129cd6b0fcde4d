"""JSON-over-UDP source: real datagrams on 127.0.0.1, good, malformed, out of order and flooding."""

from __future__ import annotations

import functools
import json
import socket
import time

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.joint_sets import KINECT_V1, OPENNI
from core.sources import open_source
from core.sources.udp_json import parse_json_frame, MalformedFrame
from tests.waiting import wait_until


def _quiet(src, for_s: float = 0.3) -> bool:
    """No datagram read for ``for_s``: the flood's backlog is drained (counters then agree)."""
    before = src.datagrams
    time.sleep(for_s)
    return src.datagrams == before


#: ``_wait(pred, timeout=30.0)``: :func:`tests.waiting.wait_until`, polling every 5 ms.
_wait = functools.partial(wait_until, timeout_s=30.0)


@pytest.fixture
def udp_source():
    src = open_source("udp://127.0.0.1:0")
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield src, (lambda data: sender.sendto(data, src.bound))
    sender.close()
    src.close()


def _frame_doc(clip, i, seq=None, **extra):
    joints = {name: (clip.positions[i, k].tolist() if clip.valid[i, k] else None)
              for k, name in enumerate(clip.joint_set.joints)}
    doc = {"t": float(clip.times[i]), "joint_set": "kinect_v1", "joints": joints, **extra}
    if seq is not None:
        doc["seq"] = seq
    return json.dumps(doc).encode()


def test_frames_arrive_with_equal_positions(udp_source):
    src, send = udp_source
    clip = DemoPerformer(seed=3, seconds=2.0).clip()
    for i in range(40):
        send(_frame_doc(clip, i, seq=i))
        time.sleep(0.001)
    assert _wait(lambda: src.stats().received == 40)
    st = src.stats()          # now: its rate is over the last 2 s of arrivals
    got = src.drain()
    assert [g.seq for g in got] == list(range(40))
    for i, g in enumerate(got):
        assert g.frame.joint_set is KINECT_V1
        np.testing.assert_array_equal(g.frame.valid, clip.valid[i])
        np.testing.assert_array_equal(g.frame.positions[clip.valid[i]], clip.positions[i][clip.valid[i]])
        assert g.frame.time == clip.times[i]
    arrivals = [g.received_at for g in got]
    assert arrivals == sorted(arrivals)
    assert st.dropped == 0 and st.rate_hz > 0 and st.last_arrival == arrivals[-1]


def test_malformed_and_truncated_datagrams_are_counted_not_fatal(udp_source):
    src, send = udp_source
    clip = DemoPerformer(seed=1, seconds=1.0).clip()
    good = _frame_doc(clip, 0, seq=1)
    bad = [
        b"\xff\xfe not utf8", b"", b"[1, 2, 3]", b"{\"joints\": 5}", good[: len(good) // 2],  # truncated
        json.dumps({"joints": {"nose": [0, 0, 0]}}).encode(),                  # unknown joint
        json.dumps({"joints": {"head": [0, 0]}}).encode(),                     # two coordinates
        json.dumps({"joints": {"head": [0, "a", 0]}}).encode(),
        json.dumps({"joints": {"head": [0, float("nan"), 0]}}).encode(),      # NaN literal
        json.dumps({"joint_set": "k9", "joints": {}}).encode(),
        json.dumps({"seq": "7", "joints": {}}).encode(),
        json.dumps({"seq": 1.5, "joints": {}}).encode(),
        json.dumps({"valid": "yes", "joints": {}}).encode(),
        json.dumps({"t": True, "joints": {}}).encode(),
        b"{" * 5000,                                                            # deep nesting
    ]
    for data in bad:
        send(data)
    send(good)
    assert _wait(lambda: src.stats().received == 1)
    assert _wait(lambda: src.stats().dropped_malformed == len(bad))
    assert src.running and src.error is None
    np.testing.assert_array_equal(src.drain()[0].frame.positions[0], clip.positions[0, 0])


def test_out_of_order_sequence_and_time_are_dropped(udp_source):
    src, send = udp_source
    clip = DemoPerformer(seed=1, seconds=1.0).clip()
    for seq in (5, 6, 4, 6, 7, 2000, 3):  # 3 is > 1000 below 2000: a sender restart, accepted
        send(_frame_doc(clip, 0, seq=seq))
        time.sleep(0.002)
    assert _wait(lambda: src.stats().received == 5)
    assert src.stats().dropped_out_of_order == 2
    assert [g.seq for g in src.drain()] == [5, 6, 7, 2000, 3]


def test_time_order_without_sequence_numbers(udp_source):
    src, send = udp_source
    for t in (1.0, 2.0, 1.5, 3.0):
        send(json.dumps({"t": t, "joint_set": "openni", "joints": {"head": [0, 1, 2]}}).encode())
        time.sleep(0.002)
    assert _wait(lambda: src.stats().received == 3)
    assert src.stats().dropped_out_of_order == 1
    frames = [g.frame for g in src.drain()]
    assert [f.time for f in frames] == [1.0, 2.0, 3.0]
    assert frames[0].joint_set is OPENNI and frames[0].valid.sum() == 1


def test_lost_frames_and_joint_validity():
    f, seq, t = parse_json_frame(b'{"valid": false, "seq": 3}', 9.0)
    assert f.lost and seq == 3 and t is None and f.time == 9.0
    f, _, _ = parse_json_frame(json.dumps({"joints": {"head": [1, 2, 3], "neck": [0, 1, 0]},
                                           "valid": {"neck": False}}).encode(), 0.0)
    assert f.valid[KINECT_V1.index("head")] and not f.valid[KINECT_V1.index("neck")]
    assert np.isnan(f.positions[KINECT_V1.index("neck")]).all()
    with pytest.raises(MalformedFrame, match="not in joint set"):
        parse_json_frame(b'{"joints": {"l_hand": [0, 0, 0]}}', 0.0)


def test_flood_is_bounded_in_memory_and_time():
    src = open_source("udp://127.0.0.1:0", capacity=64)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        clip = DemoPerformer(seed=2, seconds=1.0).clip()
        template = _frame_doc(clip, 5, seq=123456789)
        sent = 0
        for k in range(20000):   # nobody drains: the buffer must stay bounded
            data = template.replace(b"123456789", str(k).encode()) if k % 7 else b"garbage" * 50
            try:
                sender.sendto(data, src.bound)
                sent += 1
            except BlockingIOError:
                pass
        assert _wait(lambda: src.datagrams > 0)
        assert _wait(lambda: _quiet(src))   # the backlog is read: the counters hold still
        assert len(src.buffer) <= 64
        st = src.stats()
        assert st.received + st.dropped_malformed + st.dropped_out_of_order <= sent
        assert st.received > 64 and st.dropped_overflow == st.received - len(src.buffer)
        assert st.dropped_malformed > 0
        # Still alive and current after the flood.
        sender.sendto(json.dumps({"seq": 10 ** 9, "joints": {"head": [7, 7, 7]}}).encode(), src.bound)
        assert _wait(lambda: src.latest() is not None and src.latest().seq == 10 ** 9)
    finally:
        sender.close()
        src.close(timeout=30.0)        # joins the thread (generous: a loaded machine)
        assert not src.running
