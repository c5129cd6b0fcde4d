"""MuJoCo's free camera aimed at a robot, for a model without a camera of the preview's default name.

Split from :mod:`core.io.mujoco_preview` (the preview's physics and rendering): this is
only the geometry of where to look from, for a user's own MJCF that defines no cameras.
"""

from __future__ import annotations

import math

import numpy as np

# mujoco_model imports mujoco with MUJOCO_GL chosen (egl by default) before anything else can.
import core.io.mujoco_model  # noqa: F401
import mujoco  # noqa: E402
from core.robot import RobotProfile  # noqa: E402

#: The free camera's view: from the robot's front, this many degrees towards its right,
#: looking down this many degrees (about the Bioloid's ``front_side`` camera).
FREE_CAMERA_RIGHT_DEG = 27.0
FREE_CAMERA_DOWN_DEG = 15.0


def _robot_bounds(model: "mujoco.MjModel", data: "mujoco.MjData") -> tuple[np.ndarray, float]:
    """(centre (3,), radius) of a sphere holding the robot's geoms in the current pose.

    The robot is every geom of a body other than the world (the floor and any
    scenery in ``<worldbody>`` itself are left out), boxed by its axis-aligned
    bounding box (``geom_aabb``) turned into the world frame. A model with no
    such geom falls back on MuJoCo's own ``stat.center`` and ``stat.extent``.
    """
    infinite = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))
    ids = [g for g in range(model.ngeom) if model.geom_bodyid[g] > 0 and int(model.geom_type[g]) not in infinite]
    if not ids:
        return np.array(model.stat.center, dtype=np.float64), float(max(model.stat.extent, 1e-3))
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for g in ids:
        rot = data.geom_xmat[g].reshape(3, 3)
        centre = data.geom_xpos[g] + rot @ model.geom_aabb[g, :3]
        half = np.abs(rot) @ model.geom_aabb[g, 3:]
        lo = np.minimum(lo, centre - half)
        hi = np.maximum(hi, centre + half)
    return (lo + hi) / 2.0, float(max(np.linalg.norm(hi - lo) / 2.0, 1e-3))


def _axis(spec: str) -> np.ndarray:
    """``"+x"``, ``"-y"``, ... -> unit vector."""
    v = np.zeros(3)
    v["xyz".index(spec[1])] = 1.0 if spec[0] == "+" else -1.0
    return v


def free_camera(model: "mujoco.MjModel", data: "mujoco.MjData", profile: RobotProfile,
                width: int, height: int) -> "mujoco.MjvCamera":
    """MuJoCo's free camera aimed at the robot from its front right, the whole robot in the frame.

    For a model without a camera of :data:`core.io.mujoco_preview.DEFAULT_CAMERA` (a user's MJCF).
    It looks at the centre of the robot's geoms in the pose of ``data`` (the
    rest pose), from far enough (``model.vis.global_.fovy``, the frame's aspect)
    that a sphere holding them fits. Its direction follows the profile's torso
    frame (``[retarget] torso_body``, ``forward``, ``left``: the robot faces
    ``forward``), else the project's convention (facing +x, left +y, z up):
    from the front, :data:`FREE_CAMERA_RIGHT_DEG` towards the robot's right,
    :data:`FREE_CAMERA_DOWN_DEG` above.
    """
    centre, radius = _robot_bounds(model, data)
    body, forward, left, _up = profile.torso_frame
    fwd, lft = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid >= 0:
        rot = data.xmat[bid].reshape(3, 3)   # columns: the body's axes in the world
        fwd, lft = rot @ _axis(forward), rot @ _axis(left)
    fwd, lft = fwd[:2], lft[:2]   # the view turns about the world's z (up)
    if np.linalg.norm(fwd) < 1e-6 or np.linalg.norm(lft) < 1e-6:
        fwd, lft = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    fwd, lft = fwd / np.linalg.norm(fwd), lft / np.linalg.norm(lft)
    a = math.radians(FREE_CAMERA_RIGHT_DEG)
    towards_camera = math.cos(a) * fwd - math.sin(a) * lft   # from the robot: ahead, to its right
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = centre
    # mjvCamera looks along (cos el cos az, cos el sin az, sin el): azimuth of the way it looks.
    cam.azimuth = math.degrees(math.atan2(-towards_camera[1], -towards_camera[0]))
    cam.elevation = -FREE_CAMERA_DOWN_DEG
    half_fovy = math.radians(float(model.vis.global_.fovy)) / 2.0
    half_fov = min(half_fovy, math.atan(math.tan(half_fovy) * width / height))
    cam.distance = 1.05 * radius / math.sin(half_fov)
    return cam
