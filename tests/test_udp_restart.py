"""A JSON-over-UDP sender that restarts its ``seq`` after a pause is tracked again at once; reordered
datagrams in a steady stream are still dropped; the Live skeleton panel shows the counters."""

from __future__ import annotations

import json
import socket
import time

import pytest

from core.sources import SourceStats, open_source
from core.sources.udp_json import RESTART_PAUSE_S, JsonUdpSource

_PERIOD = 1 / 30          # a 30 Hz tracker


def _doc(seq: int | None = None, t: float | None = None) -> bytes:
    doc: dict = {"joint_set": "openni", "joints": {"head": [0.0, 1.0, 2.0]}}
    if seq is not None:
        doc["seq"] = seq
    if t is not None:
        doc["t"] = t
    return json.dumps(doc).encode()


def _fed(events) -> JsonUdpSource:
    """A source (not opened) fed ``(arrival, datagram)`` pairs directly: the rule on a made-up clock."""
    src = JsonUdpSource("udp://test", "127.0.0.1", 0)
    for now, data in events:
        src._datagram(data, now)
    return src


from tests.test_sources_udp import _wait  # noqa: E402  (the sources' liveness wait)


# --- the rule, on a made-up clock (no sockets, no timing) ----------------------------------------
def test_restart_after_a_one_second_pause_is_accepted_at_once():
    first = [(i * _PERIOD, _doc(seq=s)) for i, s in enumerate(range(1, 31))]       # 1 s at 30 Hz
    resume = 30 * _PERIOD + 1.0                                                     # then 1 s of silence
    again = [(resume + i * _PERIOD, _doc(seq=s)) for i, s in enumerate(range(1, 6))]
    src = _fed(first + again)
    st = src.stats()
    assert [g.seq for g in src.drain()][-5:] == [1, 2, 3, 4, 5]
    assert st.received == 35 and st.dropped_out_of_order == 0 and st.restarts == 1


def test_reordered_datagrams_in_a_steady_stream_are_still_dropped():
    order = [1, 2, 3, 5, 4, 6, 7, 7, 8]              # 4 arrives one frame after 5; 7 repeated
    src = _fed([(i * _PERIOD, _doc(seq=s)) for i, s in enumerate(order)])
    st = src.stats()
    assert [g.seq for g in src.drain()] == [1, 2, 3, 5, 6, 7, 8]
    assert st.dropped_out_of_order == 2 and st.restarts == 0


def test_far_below_rule_is_kept_and_counted():
    src = _fed([(0.0, _doc(seq=5000)), (0.01, _doc(seq=3)), (0.02, _doc(seq=2))])
    st = src.stats()
    assert [g.seq for g in src.drain()] == [5000, 3]
    assert st.restarts == 1 and st.dropped_out_of_order == 1


def test_a_pause_restarts_the_order_by_t_without_seq():
    events = [(0.0, _doc(t=10.0)), (0.03, _doc(t=10.03)), (0.06, _doc(t=10.0)),     # reordered: dropped
              (0.06 + RESTART_PAUSE_S + 0.5, _doc(t=0.0))]                          # clock restarted
    src = _fed(events)
    st = src.stats()
    assert [g.frame.time for g in src.drain()] == [10.0, 10.03, 0.0]
    assert st.dropped_out_of_order == 1 and st.restarts == 1


# --- the same over a real socket --------------------------------------------------------------------
def test_real_sender_restarting_after_a_pause_is_tracked_again():
    src = open_source("udp://127.0.0.1:0")
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for seq in range(1, 31):
            sender.sendto(_doc(seq=seq), src.bound)
            time.sleep(_PERIOD)
        assert _wait(lambda: src.stats().received == 30)
        time.sleep(1.0)
        sender.sendto(_doc(seq=1), src.bound)                   # the tracker restarted
        assert _wait(lambda: src.stats().received == 31)       # its first frame is taken
        for seq in range(2, 6):
            sender.sendto(_doc(seq=seq), src.bound)
            time.sleep(_PERIOD)
        assert _wait(lambda: src.stats().received == 35)
        st = src.stats()
        assert st.dropped_out_of_order == 0 and st.restarts == 1
        assert [g.seq for g in src.drain()][-5:] == [1, 2, 3, 4, 5]
    finally:
        sender.close()
        src.close()


# --- the Live skeleton panel ------------------------------------------------------------------------
def _stats(**counts) -> SourceStats:
    base = dict(received=10, lost_frames=0, dropped_malformed=0, dropped_out_of_order=0, dropped_overflow=0,
                last_arrival=None, rate_hz=0.0, restarts=0)
    return SourceStats(**{**base, **counts})


class _Feed:
    """What the panel reads of ``app.live_feed.LiveFeed``, with the live source's counters."""

    label = "udp://127.0.0.1:9000"
    kind, argument = "udp", "127.0.0.1:9000"
    recording = False

    def __init__(self, stats):
        self.stats = stats

    def tracking_state(self):
        return "stalled"

    def frame_rate(self):
        return 0.0

    def recorded_frames(self):
        return 0

    def latest(self):
        return None

    def source_stats(self):
        return self.stats


class _Signal:
    def connect(self, _slot):
        pass


class _Model:
    def __init__(self, feed):
        self.feed = feed
        self.sourceChanged = _Signal()


def test_counters_text_lists_only_the_non_zero_counters():
    from app.widgets.skeleton_view import counters_text

    assert counters_text(None) == ""
    assert counters_text(_stats()) == ""
    text = counters_text(_stats(dropped_out_of_order=40, dropped_malformed=2, restarts=1))
    assert "dropped 42" in text and "40 out of order" in text and "2 malformed" in text
    assert "1 sender restart" in text and "overflow" not in text


def test_panel_shows_the_out_of_order_count(qtbot):
    pytest.importorskip("PySide6")
    from app.widgets.skeleton_view import SkeletonPanel

    feed = _Feed(_stats(dropped_out_of_order=40))
    panel = SkeletonPanel(_Model(feed))
    qtbot.addWidget(panel)
    panel.refresh()
    assert "stalled" in panel.state_label.text() and "40 out of order" in panel.state_label.text()
    feed.stats = _stats()                   # all zero again: no counters on the line
    panel.refresh()
    assert "out of order" not in panel.state_label.text() and "dropped" not in panel.state_label.text()


def test_the_control_rooms_feed_hands_the_live_sources_counters_to_the_panel():
    # The panel could show the counters, but the feed hid its source: a stalled stream said nothing.
    import socket as _socket
    import time as _time

    from app.live_feed import LiveFeed
    from core.robot import load_profile

    feed = LiveFeed(load_profile("bioloid"))
    feed.start("udp", "127.0.0.1:0")
    try:
        sock = _socket.socket(_socket.AF_INET, _socket.SOCK_DGRAM)
        sock.sendto(b"not json", feed._source.bound)
        deadline = _time.monotonic() + 10
        while _time.monotonic() < deadline and feed.source_stats().dropped_malformed == 0:
            _time.sleep(0.01)
        assert feed.source_stats().dropped_malformed == 1
    finally:
        feed.stop()
    feed.start("demo")
    try:
        assert feed.source_stats() is not None            # the demo runs through the core's sources too
    finally:
        feed.stop()
