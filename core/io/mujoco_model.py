"""The robot's MJCF model: loading it and checking it against the robot profile.

The preview relies on the model having exactly the profile's joints, with the
same names and limits, each driven by one position actuator; a model edited
without its profile (or the reverse) is refused with a message listing every
difference.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from core.errors import ProfileError, UPGError
from core.robot import RobotProfile


class PreviewError(UPGError):
    """The MuJoCo preview cannot load MuJoCo or its model, or cannot render."""


# Before mujoco's first import, which picks its GL backend.
os.environ.setdefault("MUJOCO_GL", "egl")
try:
    import mujoco  # noqa: E402
except (ImportError, AttributeError, OSError) as _exc:  # PyOpenGL fails this way when the GL library is missing
    raise PreviewError(
        f"cannot load MuJoCo with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({_exc!r}); use MUJOCO_GL=egl "
        "(apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or MUJOCO_GL=osmesa (libosmesa6)") from None


def model_mismatches(model: "mujoco.MjModel", profile: RobotProfile, tol_deg: float = 0.01) -> list[str]:
    """Differences between an MJCF model and a robot profile (empty if they match).

    Checks that every profile joint is a limited hinge in the model with the
    profile's ``[min_deg, max_deg]`` range, driven by exactly one position
    actuator of the same name whose ``ctrlrange`` is that range in radians,
    and that the model has no other joints or actuators.

    Parameters
    ----------
    model : mujoco.MjModel
    profile : RobotProfile
    tol_deg : float
        Allowed difference of a limit, degrees.

    Returns
    -------
    list of str
        One human-readable line per problem.
    """
    problems: list[str] = []
    model_joints = {model.joint(i).name for i in range(model.njnt)}
    model_acts = {model.actuator(i).name for i in range(model.nu)}
    names = set(profile.joint_names)
    for extra in sorted(model_joints - names):
        problems.append(f"model joint {extra!r} is not in the profile")
    for extra in sorted(model_acts - names):
        problems.append(f"model actuator {extra!r} is not a profile joint")
    for spec in profile.joints:
        if spec.name not in model_joints:
            problems.append(f"profile joint {spec.name!r} has no model joint")
            continue
        j = model.joint(spec.name)
        if int(j.type[0]) != int(mujoco.mjtJoint.mjJNT_HINGE):
            problems.append(f"joint {spec.name!r} is not a hinge")
        if not bool(model.jnt_limited[j.id]):
            problems.append(f"joint {spec.name!r} has no range")
        lo, hi = np.degrees(model.jnt_range[j.id])
        if abs(lo - spec.min_deg) > tol_deg or abs(hi - spec.max_deg) > tol_deg:
            problems.append(f"joint {spec.name!r} range {lo:.3f}..{hi:.3f} deg != profile "
                            f"{spec.min_deg}..{spec.max_deg}")
        if spec.name not in model_acts:
            problems.append(f"profile joint {spec.name!r} has no actuator")
            continue
        a = model.actuator(spec.name)
        if int(model.actuator_trnid[a.id, 0]) != j.id:
            problems.append(f"actuator {spec.name!r} does not drive joint {spec.name!r}")
        if int(model.actuator_biastype[a.id]) != int(mujoco.mjtBias.mjBIAS_AFFINE) or model.actuator_gainprm[a.id, 0] <= 0:
            problems.append(f"actuator {spec.name!r} is not a position actuator")
        clo, chi = np.degrees(model.actuator_ctrlrange[a.id])
        if not bool(model.actuator_ctrllimited[a.id]) or abs(clo - spec.min_deg) > tol_deg \
                or abs(chi - spec.max_deg) > tol_deg:
            problems.append(f"actuator {spec.name!r} ctrlrange {clo:.3f}..{chi:.3f} deg != profile "
                            f"{spec.min_deg}..{spec.max_deg}")
    return problems


def load_model(profile: RobotProfile, mjcf_path: str | Path | None = None) -> "mujoco.MjModel":
    """Load the profile's MJCF and check it against the profile.

    Raises
    ------
    ProfileError
        The profile names no model, the file is missing or invalid, or its
        joints/limits differ from the profile (the message lists them).
    """
    path = Path(mjcf_path) if mjcf_path is not None else profile.mjcf_path()
    if path is None:
        raise ProfileError(f"{profile.path or profile.name}: [robot] has no 'mjcf' field naming a MuJoCo model")
    if not path.exists():
        raise ProfileError(f"{profile.path or profile.name}: MuJoCo model {str(path)!r} not found")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ProfileError(f"{path}: cannot load MuJoCo model ({exc})") from None
    problems = model_mismatches(model, profile)
    if problems:
        raise ProfileError(f"{path}: model does not match robot profile {profile.name!r}: " + "; ".join(problems))
    return model
