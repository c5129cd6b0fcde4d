"""``udp://HOST:PORT``: one skeleton frame per UDP datagram, as a JSON object.

Format (UTF-8 JSON, one object per datagram)::

    {"seq": 1042, "t": 12.345, "joint_set": "kinect_v1",
     "joints": {"left_shoulder": [-0.21, 0.54, 2.48], "right_shoulder": [0.18, 0.55, 2.47], ...},
     "valid": true}

* ``joints`` (required unless ``valid`` is false): joint name -> ``[x, y, z]``
  in metres (finite numbers), or ``null`` for a joint the tracker lost.
  Joints not listed are invalid in the frame. Names must belong to the joint set.
* ``joint_set`` (optional, default ``kinect_v1``): ``kinect_v1``, ``kinect_v2`` or ``openni``
  (:mod:`core.joint_sets`).
* ``seq`` (optional, integer from 0 to 2**63 - 1): sender's frame counter. A
  datagram whose ``seq`` is not above the last accepted one is dropped as out
  of order, unless the sender restarted: it is more than 1000 below it, or no
  datagram was accepted for :data:`RESTART_PAUSE_S` (0.5 s) before it. A
  restart is accepted, the order restarts from it, and it is counted in
  ``SourceStats.restarts``.
* ``t`` (optional, seconds, at most 1e10 in magnitude): sender's clock, kept as
  ``frame.time``; without ``seq``, a ``t`` not above the last accepted one is
  out of order, unless it comes after such a pause (a restart, as for ``seq``).
* ``valid`` (optional): ``false`` marks the whole frame lost (tracking lost);
  an object ``{"joint": false, ...}`` invalidates single joints.

Anything else (not JSON, not an object, unknown joint set or joint, a
coordinate that is not three finite numbers of at most 1e6 in magnitude,
``seq`` not an integer in range, ``t`` not a number in range; a JSON ``true``
is not a number) drops the datagram, counted as malformed.
"""

from __future__ import annotations

import json

import numpy as np

from core.joint_sets import JOINT_SETS
from core.skeleton import JointSet, SkeletonFrame
from core.sources.base import DEFAULT_CAPACITY
from core.sources.udp import UdpSource
from core.sources.urls import SourceAddress

DEFAULT_JOINT_SET = "kinect_v1"
#: A sequence number this far below the last one means the sender restarted.
SEQ_RESTART = 1000
#: A datagram not above the last accepted one, after this long without an accepted datagram, is a
#: restarted sender: a reordered datagram arrives within milliseconds of its neighbours, a tracker
#: restarting its counter after a gap. 0.5 s is 15 frame periods at 30 Hz and 4 at 8 Hz, and short
#: enough that a restarted sender is tracked again at once (under the 1000-below rule alone, a
#: sender restarting at seq 1 stayed dropped until it passed the old counter: 33 s at 30 fps).
RESTART_PAUSE_S = 0.5
#: Largest ``seq``: a 64-bit counter, the widest a sender keeps. Python's JSON reads integers of any
#: size, so 10**30 would be taken as a counter (and fit no int64 log of ``ReceivedFrame.seq``);
#: a counter is never negative.
MAX_SEQ = 2**63 - 1
#: Largest ``|t|`` in seconds: Unix-epoch seconds fit (until 2286) with a sub-microsecond float
#: resolution. A finite but absurd clock (1e308) would overflow time differences, and would
#: make every later frame "out of order" until a pause (without ``seq``, only the pause rule
#: restarts the order).
MAX_ABS_T = 1e10
#: Largest ``|coordinate|``: a kilometre in millimetres, so any unit a tracker uses fits (the
#: angle layer is scale-free). The angle maths squares coordinates: 1e308 would become inf.
MAX_ABS_COORD = 1e6


class MalformedFrame(ValueError):
    """A datagram that is not a frame in the documented format (the message says why)."""


def parse_json_frame(data: bytes, arrival: float) -> tuple[SkeletonFrame, int | None, float | None]:
    """Decode one datagram.

    Parameters
    ----------
    data : bytes
        The datagram.
    arrival : float
        Frame time to use when the datagram has no ``t``.

    Returns
    -------
    frame : SkeletonFrame
        Positions shape (n_joints, 3), NaN where invalid.
    seq : int or None
    t : float or None
        The sender's ``t`` if present.

    Raises
    ------
    MalformedFrame
    """
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        # ValueError also covers an integer of over 4300 digits; RecursionError, deep nesting.
        raise MalformedFrame(f"not UTF-8 JSON: {type(exc).__name__}: {exc}") from None
    if not isinstance(doc, dict):
        raise MalformedFrame("a frame must be a JSON object")
    js_name = doc.get("joint_set", DEFAULT_JOINT_SET)
    js: JointSet | None = JOINT_SETS.get(js_name) if isinstance(js_name, str) else None
    if js is None:
        raise MalformedFrame(f"unknown joint_set {js_name!r}; known: {', '.join(JOINT_SETS)}")
    seq = _check_seq(doc.get("seq"))
    t = _check_t(doc.get("t"))
    valid_field = doc.get("valid", True)
    positions = np.full((js.n_joints, 3), np.nan)
    valid = np.zeros(js.n_joints, dtype=bool)
    if valid_field is False:
        return SkeletonFrame(js, arrival if t is None else t, positions, valid), seq, t
    if not (valid_field is True or isinstance(valid_field, dict)):
        raise MalformedFrame(f"valid must be true, false or an object, got {valid_field!r}")
    joints = doc.get("joints")
    if not isinstance(joints, dict):
        raise MalformedFrame("field 'joints' must be an object of joint name -> [x, y, z]")
    index = {name: i for i, name in enumerate(js.joints)}
    for name, xyz in joints.items():
        i = index.get(name)
        if i is None:
            raise MalformedFrame(f"joint {name!r} is not in joint set {js.name!r}")
        if xyz is None:
            continue
        if not isinstance(xyz, list) or len(xyz) != 3 or not all(_in_range(v, MAX_ABS_COORD) for v in xyz):
            raise MalformedFrame(f"joint {name!r} must be [x, y, z] finite numbers of at most {MAX_ABS_COORD:g} "
                                 f"in magnitude, or null, got {xyz!r}")
        positions[i] = xyz
        valid[i] = True
    if isinstance(valid_field, dict):
        for name, ok in valid_field.items():
            i = index.get(name)
            if i is None or not isinstance(ok, bool):
                raise MalformedFrame(f"valid: {name!r} must be a joint of {js.name!r} mapped to true/false")
            if not ok:
                valid[i] = False
                positions[i] = np.nan
    return SkeletonFrame(js, arrival if t is None else t, positions, valid), seq, t


def _in_range(v: object, limit: float) -> bool:
    """Whether ``v`` is a JSON number (not a bool) with ``|v| <= limit`` (NaN and inf are not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return abs(float(v)) <= limit       # False for NaN
    except OverflowError:                   # an integer beyond any float
        return False


def _check_seq(seq: object) -> int | None:
    """The datagram's ``seq``: None, or an int in 0..MAX_SEQ (a bool is not an integer)."""
    if seq is None:
        return None
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ:
        raise MalformedFrame(f"seq must be an integer from 0 to {MAX_SEQ}, got {seq!r}")
    return seq


def _check_t(t: object) -> float | None:
    """The datagram's ``t`` as a float: None, or a finite number of at most MAX_ABS_T in magnitude."""
    if t is None:
        return None
    if not _in_range(t, MAX_ABS_T):
        raise MalformedFrame(f"t must be a finite number of at most {MAX_ABS_T:g} s in magnitude, got {t!r}")
    return float(t)


class JsonUdpSource(UdpSource):
    """Skeleton frames as JSON datagrams (format in the module docstring)."""

    def __init__(self, url: str, host: str, port: int, capacity: int = DEFAULT_CAPACITY):
        super().__init__(url, host, port, capacity)
        self._last_seq: int | None = None
        self._last_t: float | None = None
        #: Arrival (monotonic) of the last accepted datagram: the pause rule measures from it.
        self._last_accept_at: float | None = None

    def _datagram(self, data: bytes, now: float) -> None:
        try:
            frame, seq, t = parse_json_frame(data, now)
        except MalformedFrame:
            self._count_malformed()
            return
        if not self._in_order(seq, t, now):
            self._count_out_of_order()
            return
        if seq is not None:
            self._last_seq = seq
        if t is not None:
            self._last_t = t
        self._last_accept_at = now
        if self.joint_set is None:
            self.joint_set = frame.joint_set
        self._accept(frame, now, seq)

    def _in_order(self, seq: int | None, t: float | None, now: float) -> bool:
        """Whether to accept the datagram: newer than the last accepted one, or a sender restart (counted).

        ``seq`` orders when present; otherwise ``t`` does; with neither, everything is accepted.
        """
        if seq is not None:
            if self._last_seq is None or seq > self._last_seq:
                return True
            restarted = self._last_seq - seq > SEQ_RESTART or self._paused(now)
        elif t is not None and self._last_t is not None and t <= self._last_t:
            restarted = self._paused(now)
        else:
            return True
        if restarted:
            self._count_restart()
        return restarted

    def _paused(self, now: float) -> bool:
        """No datagram accepted for :data:`RESTART_PAUSE_S`: an old one now is a restarted sender, not a reordering."""
        return self._last_accept_at is not None and now - self._last_accept_at >= RESTART_PAUSE_S


def open_udp_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> JsonUdpSource:
    """Build (not start) a JSON-over-UDP source from ``udp://HOST:PORT``."""
    host, port = address.host_port()
    address.options()
    return JsonUdpSource(address.url, host, port, capacity)
