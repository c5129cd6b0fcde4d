"""OSC source: real OSC datagrams (python-osc's client) on 127.0.0.1 in the OSCeleton, NI mate and dp.kinect dialects."""

from __future__ import annotations

import functools
import socket
import time

import numpy as np
import pytest
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import SimpleUDPClient

from core.joint_sets import OPENNI
from core.sources import SourceError, open_source
from core.sources.osc_formats import DPKINECT, NIMATE
from tests.waiting import wait_until


def _quiet(src, for_s: float = 0.3) -> bool:
    """No datagram read for ``for_s``: the flood's backlog is drained (counters then agree)."""
    before = src.datagrams
    time.sleep(for_s)
    return src.datagrams == before


#: ``_wait(pred, timeout=30.0)``: :func:`tests.waiting.wait_until`, polling every 5 ms.
_wait = functools.partial(wait_until, timeout_s=30.0)


def _msg(address, *args):
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build()


def _poses(n_frames, n_joints, seed=0):
    # float32-exact values: OSC sends 32-bit floats.
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 3, size=(n_frames, n_joints, 3)).astype(np.float32).astype(np.float64)


@pytest.fixture
def osc(request):
    url = getattr(request, "param", "osc://127.0.0.1:0")
    src = open_source(url)
    client = SimpleUDPClient(*src.bound)
    yield src, client
    src.close()


@pytest.mark.parametrize("osc", ["osc://127.0.0.1:0?format=osceleton", "osc://127.0.0.1:0"], indirect=True)
def test_osceleton_frames_other_users_and_loss(osc):
    src, client = osc
    poses = _poses(5, OPENNI.n_joints)
    client.send_message("/new_user", 1)
    for f in range(5):
        for j, name in enumerate(OPENNI.joints):
            client.send_message("/joint", [name, 1, *poses[f, j].tolist()])
            client.send_message("/joint", [name, 2, 9.0, 9.0, 9.0])   # a second person: ignored
        time.sleep(0.002)
    client.send_message("/lost_user", 2)   # not the tracked user: nothing happens
    client.send_message("/lost_user", 1)
    assert _wait(lambda: src.stats().received == 6)
    got = [g.frame for g in src.drain()]
    assert src.format == "osceleton" and got[0].joint_set is OPENNI
    for f in range(5):
        assert got[f].valid.all()
        np.testing.assert_array_equal(got[f].positions, poses[f])
    assert got[5].lost and src.stats().lost_frames == 1
    assert src.meta["other_user_samples"] == 5 * OPENNI.n_joints and src.meta["users_seen"] == [1, 2]
    # After the loss the next person to send joints is followed.
    for j, name in enumerate(OPENNI.joints):
        client.send_message("/joint", [name, 2, *poses[0, j].tolist()])
    assert _wait(lambda: src.stats().received == 7) and src.user == 2


def test_nimate_frames_repeat_boundary_and_timeout(osc):
    src, client = osc
    poses = _poses(3, NIMATE.n_joints, seed=1)
    for f in range(2):
        for j, name in enumerate(NIMATE.joints):
            client.send_message("/" + name, poses[f, j].tolist())
    assert _wait(lambda: src.stats().received == 2)
    # A partial frame, then the same joint again: rule 2 closes the first one.
    client.send_message("/Head", poses[2, 0].tolist())
    client.send_message("/Left_Hand", poses[2, 5].tolist())
    client.send_message("/Head", poses[2, 0].tolist())
    assert _wait(lambda: src.stats().received == 3)
    # ... and the lone /Head is closed by the timeout.
    assert _wait(lambda: src.stats().received == 4)
    got = [g.frame for g in src.drain()]
    assert src.format == "nimate" and got[0].joint_set is NIMATE
    np.testing.assert_array_equal(got[1].positions, poses[1])
    assert got[2].valid.sum() == 2 and got[2].valid[0] and got[2].valid[5]
    np.testing.assert_array_equal(got[2].positions[5], poses[2, 5])
    assert got[3].valid.sum() == 1


def test_dpkinect_bundles_confidence_and_users(osc):
    src, client = osc
    poses = _poses(3, DPKINECT.n_joints, seed=2)
    for f in range(3):
        bundle = OscBundleBuilder(IMMEDIATELY)
        for j, name in enumerate(DPKINECT.joints[:12]):   # upper body only: the bundle closes the frame
            conf = 0.0 if (f == 1 and name == "l_wrist") else 1.0
            bundle.add_content(_msg(f"/skel/3/{name}", *poses[f, j].tolist(), conf))
        bundle.add_content(_msg("/skelcolor/3/head", 300, 200, 1.0))   # other data: ignored
        client.send(bundle.build())
    assert _wait(lambda: src.stats().received == 3)
    got = [g.frame for g in src.drain()]
    assert src.format == "dpkinect" and src.user == 3
    for f in range(3):
        np.testing.assert_array_equal(got[f].valid[12:], False)
        np.testing.assert_array_equal(got[f].positions[:12][got[f].valid[:12]], poses[f, :12][got[f].valid[:12]])
    assert not got[1].valid[DPKINECT.index("l_wrist")] and got[0].valid[:12].all()
    assert src.meta["ignored_messages"] == 3


def test_malformed_osc_is_counted_and_harmless(osc):
    src, client = osc
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = _msg("/joint", "head", 1, 0.5, 1.5, 2.5).dgram
    try:
        for data in (b"garbage", b"/joint\x00\x00", good[:-3], b"#bundle\x00" + b"\x01" * 20, b"\x00" * 64):
            raw.sendto(data, src.bound)
    finally:
        raw.close()
    client.send_message("/joint", ["head", 1, 0.5])                     # too few values
    client.send_message("/joint", ["head", 1, 0.5, float("nan"), 1.0])   # NaN
    client.send_message("/joint", ["nose", 1, 0.5, 1.0, 1.0])            # unknown joint
    client.send_message("/joint", ["head", "one", 0.5, 1.0, 1.0])        # user not a number
    client.send_message("/joint", [3, 1, 0.5, 1.0, 1.0])                 # name not a string
    client.send_message("/lost_user", "x")
    client.send_message("/joint", ["head", 1, 0.5, 1.5, 2.5])
    assert _wait(lambda: src.stats().received == 1)
    st = src.stats()
    assert st.dropped_malformed == 11 and src.running and src.error is None
    np.testing.assert_array_equal(src.latest().frame.positions[0], [0.5, 1.5, 2.5])


def test_flood_stays_bounded():
    src = open_source("osc://127.0.0.1:0?format=osceleton", capacity=32)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        dgrams = [_msg("/joint", name, 1, 0.1 * k, 1.0, 2.0).dgram for k, name in enumerate(OPENNI.joints)]
        sent = 0
        for k in range(30000):
            try:
                raw.sendto(dgrams[k % len(dgrams)] if k % 11 else b"junk", src.bound)
                sent += 1
            except BlockingIOError:
                pass
        assert _wait(lambda: src.stats().received > 32)
        assert _wait(lambda: _quiet(src))   # the backlog is read: the counters hold still
        st = src.stats()
        assert len(src.buffer) <= 32 and st.dropped_overflow == st.received - len(src.buffer)
        assert src.datagrams <= sent and st.dropped_malformed <= src.datagrams
        assert len(src._pending) <= OPENNI.n_joints
    finally:
        raw.close()
        src.close(timeout=30.0)        # joins the thread (generous: a loaded machine)
        assert not src.running


def test_osc_address_errors():
    with pytest.raises(SourceError, match="format must be one of"):
        open_source("osc://127.0.0.1:0?format=tuio")
    with pytest.raises(SourceError, match="unknown option"):
        open_source("osc://127.0.0.1:0?speed=2")
    with pytest.raises(SourceError, match="HOST:PORT"):
        open_source("osc://localhost")
    with open_source("osc://127.0.0.1:0") as busy:
        with pytest.raises(SourceError, match="cannot listen"):
            open_source(f"osc://127.0.0.1:{busy.bound[1]}")
