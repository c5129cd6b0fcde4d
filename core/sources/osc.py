"""``osc://HOST:PORT[?format=osceleton|nimate|dpkinect&user=N&timeout=0.05&scale=1&flip_y=0]``: OSC trackers.

Datagrams are decoded with python-osc's packet parser (messages and bundles)
on the shared bounded UDP loop (:mod:`core.sources.udp`) rather than
python-osc's server, so a bundle's end is visible (it closes a frame) and a
malformed datagram is counted instead of logged and forgotten. The dialects
are in :mod:`core.sources.osc_formats`; without ``format`` the first joint
message decides (``/joint`` -> OSCeleton, ``/skel/...`` -> dp.kinect, a NI
mate joint address -> NI mate).

**Frame assembly** (per tracked user): joint samples are collected until
one of these closes the frame, whichever comes first:

1. every joint of the dialect's joint set has arrived;
2. a joint arrives that the frame already has (the next frame began);
3. the datagram that carried the samples was a bundle (one bundle = one frame);
4. no sample for ``timeout`` seconds (default 0.05).

Joints that did not arrive are invalid in that frame. ``/lost_user`` of
the tracked user closes its frame and emits one lost frame (no valid joint),
so recorders mark the loss and the mirror's watchdog takes over. Only one
user is followed: ``user=N``, or else the first user that sends joints (after
it is lost, the next one). Samples of other users are ignored (counted in
``meta["other_user_samples"]``).

Counters: a datagram python-osc cannot parse, and a joint message with wrong
arguments (missing or non-finite values, a coordinate of more than 1e6 in
magnitude as sent or after ``scale``, the limit of ``udp://``; an unknown
joint name), count as malformed (the message is dropped). Other addresses
(hands, colour coordinates ...) are ignored and counted in
``meta["ignored_messages"]``. OSC carries no sequence numbers, so
nothing is out of order. Coordinates are multiplied by ``scale`` (e.g.
``0.001`` for millimetres; angles do not depend on it); ``flip_y=1`` negates y
for trackers whose y points down.
"""

from __future__ import annotations

import time

import numpy as np

from core.skeleton import JointSet, SkeletonFrame
from core.sources import osc_formats as fmts
from core.sources.base import DEFAULT_CAPACITY, SourceError
from core.sources.udp import UdpSource
from core.sources.urls import SourceAddress

DEFAULT_TIMEOUT_S = 0.05


class OscSource(UdpSource):
    """OSC skeleton receiver (see the module docstring for the rules)."""

    def __init__(self, url: str, host: str, port: int, fmt: str | None = None, user: int | None = None,
                 timeout_s: float = DEFAULT_TIMEOUT_S, scale: float = 1.0, flip_y: bool = False,
                 capacity: int = DEFAULT_CAPACITY):
        super().__init__(url, host, port, capacity)
        if fmt is not None and fmt not in fmts.FORMATS:
            raise SourceError(f"{url}: format must be one of {', '.join(fmts.FORMATS)}, got {fmt!r}")
        self.format = fmt
        self.joint_set = fmts.JOINT_SET_OF[fmt] if fmt else None
        self.fixed_user = user
        self.user: int | None = user
        self.timeout_s = float(timeout_s)
        self._sy = -scale if flip_y else scale
        self._scale = float(scale)
        self._pending: dict[int, tuple[float, float, float]] = {}
        self._last_sample = 0.0
        self.meta = {"format": fmt, "users_seen": [], "other_user_samples": 0, "ignored_messages": 0}

    # --- datagrams (source thread) -------------------------------------------------------
    def _datagram(self, data: bytes, now: float) -> None:
        from pythonosc.osc_bundle import OscBundle
        from pythonosc.osc_packet import OscPacket, ParseError

        # OSC packets are whole 4-byte words: python-osc would read a truncated
        # float's remaining bytes as a wrong number rather than fail.
        if len(data) % 4 != 0:
            self._count_malformed()
            return
        try:
            packet = OscPacket(data)
        except (ParseError, ValueError, IndexError, TypeError, OverflowError):
            self._count_malformed()
            return
        if not packet.messages:          # e.g. a bundle whose content is not OSC
            self._count_malformed()
            return
        self._flush_if_stale(now)
        for timed in packet.messages:
            msg = timed.message
            try:
                self._message(msg.address, list(msg.params), now)
            except fmts.BadMessage:
                self._count_malformed()
        if OscBundle.dgram_is_bundle(data):
            self._emit(now)

    def _message(self, address: str, params: list, now: float) -> None:
        event = fmts.parse_user_event(address, params)
        if event is not None:
            self._user_event(*event, now)
            return
        if self.format is None:
            detected = fmts.detect_format(address)
            if detected is None:
                self.meta["ignored_messages"] += 1
                return
            self.format = self.meta["format"] = detected
            self.joint_set = fmts.JOINT_SET_OF[detected]
        sample = fmts.parse_joint(self.format, address, params)
        if sample is None:
            self.meta["ignored_messages"] += 1
            return
        # Checked before the sample counts for anything: a malformed message leaves no trace but the counter.
        nan = (np.nan, np.nan, np.nan)                   # arrived, but not tracked
        xyz = self._scaled(sample.xyz) if sample.confidence > 0.0 else nan
        if self.user is None:
            self.user = sample.user
        if sample.user not in self.meta["users_seen"] and len(self.meta["users_seen"]) < 64:
            self.meta["users_seen"].append(sample.user)
        if sample.user != self.user:
            self.meta["other_user_samples"] += 1
            return
        if sample.joint in self._pending:
            self._emit(now)          # rule 2: the next frame began
        self._pending[sample.joint] = xyz
        self._last_sample = now
        assert self.joint_set is not None
        if len(self._pending) == self.joint_set.n_joints:
            self._emit(now)          # rule 1: complete

    def _scaled(self, xyz: tuple[float, float, float]) -> tuple[float, float, float]:
        """Scale (and flip) a sample; beyond ``MAX_ABS_COORD`` after ``scale`` it is malformed too.

        The raw limit alone would let ``scale=1e300`` turn any sample into inf.
        """
        x, y, z = xyz
        scaled = (x * self._scale, y * self._sy, z * self._scale)
        if not all(abs(v) <= fmts.MAX_ABS_COORD for v in scaled):      # False for inf and NaN too
            raise fmts.BadMessage(f"coordinate {scaled} beyond {fmts.MAX_ABS_COORD:g} after scale {self._scale:g}")
        return scaled

    def _user_event(self, kind: str, user: int, now: float) -> None:
        if kind != "lost" or self.user is None or user != self.user:
            return
        self._emit(now)
        js = self.joint_set
        if js is not None:
            self._accept(SkeletonFrame(js, now, np.full((js.n_joints, 3), np.nan), np.zeros(js.n_joints, bool)), now)
        if self.fixed_user is None:
            self.user = None

    def _idle(self, now: float) -> None:
        self._flush_if_stale(now)

    def _flush_if_stale(self, now: float) -> None:
        if self._pending and now - self._last_sample >= self.timeout_s:
            self._emit(self._last_sample)   # rule 4: timeout

    def _emit(self, now: float) -> None:
        if not self._pending:
            return
        js: JointSet = self.joint_set  # type: ignore[assignment]
        positions = np.full((js.n_joints, 3), np.nan)
        for i, xyz in self._pending.items():
            positions[i] = xyz
        self._pending = {}
        valid = np.isfinite(positions).all(axis=1)
        self._accept(SkeletonFrame(js, now, positions, valid), now)

    def _run(self) -> None:
        try:
            super()._run()
        finally:
            self._emit(time.monotonic())


def open_osc_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> OscSource:
    """Build (not start) an OSC source from ``osc://HOST:PORT?...``."""
    host, port = address.host_port()
    opts = address.options(format=str, user=int, timeout=float, scale=float, flip_y=bool)
    fmt = opts.get("format")
    if fmt is not None:
        fmt = fmt.lower().replace(".", "").replace("_", "").replace(" ", "")
    if fmt is not None and fmt not in fmts.FORMATS:
        raise SourceError(f"{address.url}: format must be one of {', '.join(fmts.FORMATS)}, got {opts['format']!r}")
    timeout = opts.get("timeout", DEFAULT_TIMEOUT_S)
    if not timeout > 0:
        raise SourceError(f"{address.url}: timeout must be positive, got {timeout}")
    scale = opts.get("scale", 1.0)
    if not (scale > 0 and np.isfinite(scale)):
        raise SourceError(f"{address.url}: scale must be positive, got {scale}")
    return OscSource(address.url, host, port, fmt=fmt, user=opts.get("user"), timeout_s=timeout, scale=scale,
                     flip_y=opts.get("flip_y", False), capacity=capacity)
