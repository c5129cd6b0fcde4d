"""Robot profiles (TOML files in ``resources/robots``) and retargeting.

A profile names each robot joint, its servo, direction, zero offset, limits and
speed, and which human angle drives it. Loading validates every field and
raises :class:`~core.errors.ProfileError` naming the file and the field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InputFormatError, ProfileError
from core.robot_chain import ArmSpec, parse_retarget_table
from core.trajectory import HUMAN_ANGLES, JointTrajectory

RESOURCES = Path(__file__).resolve().parent.parent / "resources"
ROBOTS_DIR = RESOURCES / "robots"


@dataclass(frozen=True)
class ServoModel:
    """Position encoding of one servo model (e.g. AX-12A: 1024 over 300 degrees)."""

    name: str
    resolution: int
    range_deg: float
    center: int
    max_speed_dps: float


@dataclass(frozen=True)
class JointSpec:
    """One robot joint: its servo and safety envelope (degrees, joint frame)."""

    name: str
    servo_id: int
    direction: int
    zero_offset_deg: float
    min_deg: float
    max_deg: float
    max_speed_dps: float
    rest_deg: float
    source: str | None = None
    scale: float = 1.0
    offset_deg: float = 0.0


@dataclass(frozen=True)
class RobotProfile:
    """A validated robot profile.

    Attributes
    ----------
    joints : tuple of JointSpec
        In profile order; this is the column order of robot trajectories.
    """

    name: str
    description: str
    protocol: float
    baudrate: int
    servo_model: ServoModel
    retarget_mode: str
    joints: tuple[JointSpec, ...]
    path: str = ""
    mjcf: str | None = None
    #: "chain" (solve the arm chains of ``arms``) or "geometric" (angle by angle, ``source``/``scale``/``offset_deg``).
    retarget_method: str = "geometric"
    #: (MJCF torso body, its forward, left and up axes) for the chain method.
    torso_frame: tuple[str, str, str, str] = ("torso", "+x", "+y", "+z")
    arms: tuple[ArmSpec, ...] = ()

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def servo_ids(self) -> tuple[int, ...]:
        return tuple(j.servo_id for j in self.joints)

    @property
    def min_deg(self) -> np.ndarray:
        """Lower limits, shape (n_joints,)."""
        return np.array([j.min_deg for j in self.joints])

    @property
    def max_deg(self) -> np.ndarray:
        """Upper limits, shape (n_joints,)."""
        return np.array([j.max_deg for j in self.joints])

    @property
    def max_speed_dps(self) -> np.ndarray:
        """Velocity limits in degrees per second, shape (n_joints,)."""
        return np.array([j.max_speed_dps for j in self.joints])

    @property
    def rest_deg(self) -> np.ndarray:
        """The safe rest pose, shape (n_joints,)."""
        return np.array([j.rest_deg for j in self.joints])

    def joint(self, name: str) -> JointSpec:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"robot {self.name!r} has no joint {name!r}")

    def mjcf_path(self) -> Path | None:
        """Absolute path of the MuJoCo model named by the profile, if any."""
        if self.mjcf is None:
            return None
        base = Path(self.path).parent if self.path else ROBOTS_DIR
        p = (base / self.mjcf) if not Path(self.mjcf).is_absolute() else Path(self.mjcf)
        if not p.exists() and not Path(self.mjcf).is_absolute() and (RESOURCES / self.mjcf).exists():
            # the built-in profiles name their models from resources/ (and so does a copy of one)
            p = RESOURCES / self.mjcf
        return p                # missing: the path beside the profile, which the error then names

    # --- servo units -------------------------------------------------------
    def degrees_to_positions(self, angles_deg: np.ndarray) -> np.ndarray:
        """Joint angles -> integer goal positions (clipped to the servo's range).

        Parameters
        ----------
        angles_deg : ndarray, shape (..., n_joints)

        Returns
        -------
        ndarray of int, shape (..., n_joints)
        """
        m = self.servo_model
        d = np.array([j.direction for j in self.joints], dtype=np.float64)
        z = np.array([j.zero_offset_deg for j in self.joints])
        units = m.center + d * (np.asarray(angles_deg) + z) * (m.resolution - 1) / m.range_deg
        return np.clip(np.rint(units), 0, m.resolution - 1).astype(np.int64)

    def positions_to_degrees(self, positions: np.ndarray) -> np.ndarray:
        """Servo positions -> joint angles in degrees, shape (..., n_joints)."""
        m = self.servo_model
        d = np.array([j.direction for j in self.joints], dtype=np.float64)
        z = np.array([j.zero_offset_deg for j in self.joints])
        return (np.asarray(positions, dtype=np.float64) - m.center) * m.range_deg / (m.resolution - 1) / d - z

    # --- retargeting --------------------------------------------------------
    def source_map(self) -> list[str | None]:
        """Human angle name driving each robot joint, after the retarget mode."""
        out: list[str | None] = []
        for j in self.joints:
            src = j.source
            if src is not None and self.retarget_mode == "mirror":
                if src.startswith("left_"):
                    src = "right_" + src[5:]
                elif src.startswith("right_"):
                    src = "left_" + src[6:]
            out.append(src)
        return out

    def retarget(self, human: JointTrajectory, clip_to_limits: bool = True,
                 method: str | None = None) -> JointTrajectory:
        """Human angles -> robot joint targets inside the joint limits.

        With the chain method (the profile's ``[retarget]`` arms), each arm's
        joints are solved so that the robot's upper arm and forearm point
        where the human reference chain of the human angles points
        (:mod:`core.robot_chain`), frame after frame with continuity. Other
        joints, and every joint with ``method="geometric"``, take their
        ``source`` angle times ``scale`` plus ``offset_deg``. Joints without a
        source, and samples whose source angle is invalid, take the rest
        pose; invalid samples are marked.

        Parameters
        ----------
        human : JointTrajectory
            Columns named as in :data:`core.trajectory.HUMAN_ANGLES` (any subset).
        clip_to_limits : bool
            Clip to ``[min_deg, max_deg]`` (the safety layer clips again later).
        method : {"chain", "geometric"}, optional
            Default: the profile's ``retarget_method``.

        Returns
        -------
        JointTrajectory
            Columns in :attr:`joint_names` order, degrees; ``meta["at_limit"]``
            lists, per joint, whether the chain solution sat at a limit (chain method).
        """
        method = method or self.retarget_method
        n = human.n_frames
        out = np.empty((n, len(self.joints)))
        valid = np.zeros((n, len(self.joints)), dtype=bool)
        repaired = np.zeros((n, len(self.joints)), dtype=bool)
        sources = self.source_map()
        for k, (spec, src) in enumerate(zip(self.joints, sources)):
            if src is None:
                # A joint nobody drives holds its rest pose: a defined, valid target.
                out[:, k] = spec.rest_deg
                valid[:, k] = True
                continue
            if src not in human.joints:
                out[:, k] = spec.rest_deg
                continue
            c = human.joints.index(src)
            value = human.angles[:, c]
            # Mirroring swaps sides; yaw-like angles also change sign.
            if self.retarget_mode == "mirror" and src == "head_yaw":
                value = -value
            ok = human.valid[:, c] & np.isfinite(value)
            out[:, k] = np.where(ok, spec.scale * value + spec.offset_deg, spec.rest_deg)
            valid[:, k] = ok
            repaired[:, k] = human.repaired[:, c]
        meta: dict = {"robot": self.name, "method": method}
        if method == "chain" and self.arms:
            from core.robot_chain import retarget_arms

            meta["at_limit"] = retarget_arms(self, human, out, valid, repaired)
        if clip_to_limits:
            out = np.clip(out, self.min_deg, self.max_deg)
        return JointTrajectory(
            times=human.times.copy(), angles=out, joints=self.joint_names, valid=valid,
            repaired=repaired, source=human.source, meta=meta,
        )

    def retarget_frame(self, human_angles: dict[str, float], method: str | None = None) -> np.ndarray:
        """One live sample: human angle name -> degrees; returns shape (n_joints,).

        The same mapping as :meth:`retarget` for a single frame (the chain
        method starts each arm from the angle-by-angle mapping, so it needs
        no state). Missing or NaN sources give NaN for that joint (the caller holds it).
        """
        method = method or self.retarget_method
        out = np.full(len(self.joints), np.nan)
        for k, (spec, src) in enumerate(zip(self.joints, self.source_map())):
            if src is None:
                out[k] = spec.rest_deg
                continue
            v = human_angles.get(src, math.nan)
            if self.retarget_mode == "mirror" and src == "head_yaw":
                v = -v
            out[k] = spec.scale * v + spec.offset_deg
        if method == "chain" and self.arms:
            from core.robot_chain import retarget_arms_frame

            retarget_arms_frame(self, human_angles, out)
        return np.clip(out, self.min_deg, self.max_deg)

    def arm_chains(self) -> tuple:
        """The arms of the chain method (:func:`core.robot_chain.robot_arms`; reads the MJCF once)."""
        from core.robot_chain import robot_arms

        return robot_arms(self)


# --- loading -----------------------------------------------------------------

def _check_known_servo_model(model: "ServoModel", protocol: float, where: str) -> None:
    """A servo model the project has a control table for must be described in that model's units.

    A ``[servo_models.XM430-W350]`` table copied from the Bioloid's (1024 positions over 300
    degrees, centre 512) loaded, read a servo at 2048 as 440 degrees, and the robot swung about 132
    degrees to the rest pose when torque came on. Models without a table are checked where a servo
    bus is opened for them.
    """
    from core.io.dynamixel.control_tables import control_table

    try:
        table = control_table(model.name)
    except ProfileError:
        return
    wrong = []
    if model.resolution != table.resolution:
        wrong.append(f"resolution {model.resolution} (the {table.model} has {table.resolution} positions)")
    if abs(model.range_deg - table.range_deg) > 0.5:
        wrong.append(f"range_deg {model.range_deg:g} (the {table.model} turns {table.range_deg:g} degrees)")
    centres = {table.resolution // 2, table.resolution // 2 - 1}
    if model.center not in centres:
        wrong.append(f"center {model.center} (the {table.model}'s centre is {table.resolution // 2})")
    if float(protocol) != float(table.protocol):
        wrong.append(f"[robot] protocol {protocol:g} (the {table.model} speaks protocol {table.protocol:g})")
    if wrong:
        raise ProfileError(f"{where}: not the {table.model}'s units: " + "; ".join(wrong)
                           + " (copied from another servo model's table?)")


def _field(table: dict, key: str, kind: type | tuple, where: str, default=None, required: bool = True):
    if key not in table:
        if required:
            raise ProfileError(f"{where}: missing field {key!r}")
        return default
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, kind):
        name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        raise ProfileError(f"{where}: field {key!r} must be {name}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ProfileError(f"{where}: field {key!r} must be finite, got {value!r}")
    return value


def profile_from_dict(data: dict, path: str = "<profile>") -> RobotProfile:
    """Validate a parsed profile table; raise :class:`ProfileError` naming the field."""
    robot = data.get("robot")
    if not isinstance(robot, dict):
        raise ProfileError(f"{path}: missing [robot] table")
    w = f"{path}: [robot]"
    name = _field(robot, "name", str, w)
    protocol = _field(robot, "protocol", float, w)
    if protocol not in (1.0, 2.0):
        raise ProfileError(f"{w}: field 'protocol' must be 1.0 or 2.0, got {protocol}")
    baud = _field(robot, "baudrate", int, w)
    model_name = _field(robot, "servo_model", str, w)
    mode = _field(robot, "retarget_mode", str, w, default="direct", required=False)
    if mode not in ("direct", "mirror"):
        raise ProfileError(f"{w}: field 'retarget_mode' must be 'direct' or 'mirror', got {mode!r}")
    models = data.get("servo_models", {})
    if model_name not in models:
        raise ProfileError(f"{path}: servo model {model_name!r} has no [servo_models.{model_name}] table")
    mt = models[model_name]
    mw = f"{path}: [servo_models.{model_name}]"
    model = ServoModel(
        name=model_name,
        resolution=_field(mt, "resolution", int, mw),
        range_deg=_field(mt, "range_deg", float, mw),
        center=_field(mt, "center", int, mw),
        max_speed_dps=_field(mt, "max_speed_dps", float, mw),
    )
    if model.resolution < 2 or not (0 <= model.center < model.resolution) or model.range_deg <= 0:
        raise ProfileError(f"{mw}: resolution, center and range_deg are inconsistent")
    _check_known_servo_model(model, protocol, mw)
    raw_joints = data.get("joints")
    if not isinstance(raw_joints, list) or not raw_joints:
        raise ProfileError(f"{path}: no [[joints]] entries")
    joints: list[JointSpec] = []
    seen_names: set[str] = set()
    seen_ids: set[int] = set()
    half = model.range_deg / 2
    for i, jt in enumerate(raw_joints):
        jw = f"{path}: joints[{i}]"
        jname = _field(jt, "name", str, jw)
        jw = f"{path}: joint {jname!r}"
        spec = JointSpec(
            name=jname,
            servo_id=_field(jt, "servo_id", int, jw),
            direction=_field(jt, "direction", int, jw),
            zero_offset_deg=_field(jt, "zero_offset_deg", float, jw),
            min_deg=_field(jt, "min_deg", float, jw),
            max_deg=_field(jt, "max_deg", float, jw),
            max_speed_dps=_field(jt, "max_speed_dps", float, jw),
            rest_deg=_field(jt, "rest_deg", float, jw),
            source=_field(jt, "source", str, jw, required=False),
            scale=_field(jt, "scale", float, jw, default=1.0, required=False),
            offset_deg=_field(jt, "offset_deg", float, jw, default=0.0, required=False),
        )
        unknown = set(jt) - {f for f in JointSpec.__dataclass_fields__}
        if unknown:
            raise ProfileError(f"{jw}: unknown field(s) {', '.join(sorted(unknown))}")
        if jname in seen_names:
            raise ProfileError(f"{jw}: duplicate joint name")
        if not (0 <= spec.servo_id <= 252):
            raise ProfileError(f"{jw}: field 'servo_id' must be 0..252, got {spec.servo_id}")
        if spec.servo_id in seen_ids:
            raise ProfileError(f"{jw}: servo_id {spec.servo_id} is used by another joint")
        if spec.direction not in (1, -1):
            raise ProfileError(f"{jw}: field 'direction' must be 1 or -1, got {spec.direction}")
        if spec.min_deg >= spec.max_deg:
            raise ProfileError(f"{jw}: min_deg ({spec.min_deg}) must be below max_deg ({spec.max_deg})")
        for lim in ("min_deg", "max_deg"):
            servo_angle = getattr(spec, lim) + spec.zero_offset_deg
            if abs(servo_angle) > half + 1e-9:
                raise ProfileError(f"{jw}: field {lim!r} ({getattr(spec, lim)}) is outside the servo's range "
                                   f"(+-{half} degrees around centre, with zero_offset_deg {spec.zero_offset_deg})")
        if not (spec.min_deg <= spec.rest_deg <= spec.max_deg):
            raise ProfileError(f"{jw}: field 'rest_deg' ({spec.rest_deg}) is outside [min_deg, max_deg]")
        if not (0 < spec.max_speed_dps <= model.max_speed_dps):
            raise ProfileError(f"{jw}: field 'max_speed_dps' must be in (0, {model.max_speed_dps}]")
        if spec.source is not None and spec.source not in HUMAN_ANGLES:
            raise ProfileError(f"{jw}: field 'source' {spec.source!r} is not a human angle "
                               f"(one of {', '.join(HUMAN_ANGLES)})")
        seen_names.add(jname)
        seen_ids.add(spec.servo_id)
        joints.append(spec)
    unknown_tables = set(data) - {"robot", "servo_models", "joints", "retarget"}
    if unknown_tables:
        raise ProfileError(f"{path}: unknown table(s) {', '.join(sorted(unknown_tables))}")
    method, torso_frame, arms = "geometric", ("torso", "+x", "+y", "+z"), ()
    if "retarget" in data:
        method, torso_frame, arms = parse_retarget_table(data["retarget"], tuple(j.name for j in joints), path)
    mjcf = _field(robot, "mjcf", str, w, required=False)
    if arms and mjcf is None:
        raise ProfileError(f"{path}: [retarget] arms need [robot] field 'mjcf' (the MuJoCo model they are read from)")
    return RobotProfile(
        name=name,
        description=_field(robot, "description", str, w, default="", required=False),
        protocol=protocol, baudrate=baud, servo_model=model, retarget_mode=mode,
        joints=tuple(joints), path=path, mjcf=mjcf,
        retarget_method=method, torso_frame=torso_frame, arms=arms,
    )


def load_profile(name_or_path: str | Path = "bioloid") -> RobotProfile:
    """Load a profile by built-in name (``"bioloid"``) or by file path.

    Raises
    ------
    ProfileError
        The file is missing, not TOML, or any field is invalid.
    """
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        p = ROBOTS_DIR / f"{name_or_path}.toml"
        if not p.exists():
            known = ", ".join(sorted(f.stem for f in ROBOTS_DIR.glob("*.toml")))
            raise ProfileError(f"unknown robot {str(name_or_path)!r}: built-in profiles are {known}, or give a file path")
    from core.io.input_limits import MAX_PROFILE_BYTES, check_toml_depth, decode_text, read_bytes_limited

    try:  # size, encoding and nesting checked before tomllib (recursive) parses it
        text = decode_text(read_bytes_limited(p, MAX_PROFILE_BYTES, "robot profile"), p, "robot profile (TOML)")
        check_toml_depth(text, p)
    except InputFormatError as exc:
        raise ProfileError(f"{exc}; cannot read it as a robot profile") from None
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as exc:  # ValueError: e.g. a 10^4-digit integer
        raise ProfileError(f"{p}: not valid TOML ({exc})") from None
    return profile_from_dict(data, str(p))
