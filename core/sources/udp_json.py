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
* ``seq`` (optional, integer): sender's frame counter. A datagram whose
  ``seq`` is not above the last accepted one is dropped as out of order,
  unless it is more than 1000 below it (the sender restarted: accepted).
* ``t`` (optional, seconds): sender's clock, kept as ``frame.time``; without
  ``seq``, a ``t`` not above the last accepted one is out of order.
* ``valid`` (optional): ``false`` marks the whole frame lost (tracking lost);
  an object ``{"joint": false, ...}`` invalidates single joints.

Anything else (not JSON, not an object, unknown joint set or joint, a
coordinate that is not three finite numbers, ``seq`` not an integer) drops the
datagram, counted as malformed.
"""

from __future__ import annotations

import json
import math

import numpy as np

from core.joint_sets import JOINT_SETS
from core.skeleton import JointSet, SkeletonFrame
from core.sources.base import DEFAULT_CAPACITY
from core.sources.udp import UdpSource
from core.sources.urls import SourceAddress

DEFAULT_JOINT_SET = "kinect_v1"
#: A sequence number this far below the last one means the sender restarted.
SEQ_RESTART = 1000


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
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MalformedFrame(f"not UTF-8 JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise MalformedFrame("a frame must be a JSON object")
    js_name = doc.get("joint_set", DEFAULT_JOINT_SET)
    js: JointSet | None = JOINT_SETS.get(js_name) if isinstance(js_name, str) else None
    if js is None:
        raise MalformedFrame(f"unknown joint_set {js_name!r}; known: {', '.join(JOINT_SETS)}")
    seq = doc.get("seq")
    if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int)):
        raise MalformedFrame(f"seq must be an integer, got {seq!r}")
    t = doc.get("t")
    if t is not None:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise MalformedFrame(f"t must be a finite number, got {t!r}")
        t = float(t)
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
        if not isinstance(xyz, list) or len(xyz) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in xyz):
            raise MalformedFrame(f"joint {name!r} must be [x, y, z] finite numbers or null, got {xyz!r}")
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


class JsonUdpSource(UdpSource):
    """Skeleton frames as JSON datagrams (format in the module docstring)."""

    def __init__(self, url: str, host: str, port: int, capacity: int = DEFAULT_CAPACITY):
        super().__init__(url, host, port, capacity)
        self._last_seq: int | None = None
        self._last_t: float | None = None

    def _datagram(self, data: bytes, now: float) -> None:
        try:
            frame, seq, t = parse_json_frame(data, now)
        except MalformedFrame:
            self._count_malformed()
            return
        if seq is not None:
            last = self._last_seq
            if last is not None and seq <= last and last - seq <= SEQ_RESTART:
                self._count_out_of_order()
                return
            self._last_seq = seq
        elif t is not None and self._last_t is not None and t <= self._last_t:
            self._count_out_of_order()
            return
        if t is not None:
            self._last_t = t
        if self.joint_set is None:
            self.joint_set = frame.joint_set
        self._accept(frame, now, seq)


def open_udp_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> JsonUdpSource:
    """Build (not start) a JSON-over-UDP source from ``udp://HOST:PORT``."""
    host, port = address.host_port()
    address.options()
    return JsonUdpSource(address.url, host, port, capacity)
