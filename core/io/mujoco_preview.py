"""MuJoCo preview of the robot: physics in lockstep with playback, offscreen frames.

The MJCF model (``resources/mjcf/bioloid.xml``, named by the robot profile's
``mjcf`` field) has one hinge joint and one position actuator per profile
joint, with the same names and limits. Angles here are degrees in the robot
joint frame, in the profile's joint order, exactly as the playback engine and
the servo bus use them.

Rendering is offscreen: ``MUJOCO_GL`` picks the backend and defaults to
``egl`` (Mesa llvmpipe works without a GPU); ``osmesa`` also works where
libosmesa is installed. EGL contexts belong to one thread, so a
``mujoco.Renderer`` is created lazily in each thread that calls
:meth:`MujocoPreview.render`.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from pathlib import Path

import numpy as np

# mujoco_model imports mujoco first, with MUJOCO_GL defaulting to egl (the GL
# backend is chosen at that import), and turns a broken GL setup into PreviewError.
from core.io.mujoco_model import PreviewError, load_model, model_mismatches  # noqa: F401  (re-exported)
from core.robot import RobotProfile, load_profile

import mujoco  # noqa: E402  (already imported by mujoco_model)

# Where the preview looks when the model has no camera, and what the demo moves: each its own module.
from core.io.mujoco_camera import FREE_CAMERA_DOWN_DEG, FREE_CAMERA_RIGHT_DEG, free_camera  # noqa: E402,F401
from core.io.preview_demo import (SWEEP_HZ, SWEEP_MAX_DEG, WAVE_JOINTS, demo_description,  # noqa: E402,F401
                                  demo_has_wave, demo_sweep_deg, demo_wave_deg)

#: Cameras defined in the Bioloid MJCF.
CAMERAS: tuple[str, ...] = ("front_side", "front", "side")
#: The camera the preview prefers when none is asked for. A model without a camera of
#: this name (a user's own MJCF) is shown through MuJoCo's free camera instead.
DEFAULT_CAMERA = "front_side"
#: ``camera=`` value asking for MuJoCo's free camera aimed at the robot (unless the model
#: has a camera of that name).
FREE_CAMERA = "free"

log = logging.getLogger("upg.preview")
#: Model files whose camera fallback was already reported (said once per process).
_noted_fallbacks: set[str] = set()

#: Most simulated time one :meth:`MujocoPreview.step` call advances (s); a long
#: stall of the caller must not freeze it for seconds of catch-up physics.
MAX_STEP_S = 1.0


def _release_gl_context() -> None:
    """Unbind this thread's EGL context after drawing.

    mujoco leaves the context current in the thread that drew; a context
    current in a (possibly finished) GUI thread cannot be freed from another
    one (EGL_BAD_ACCESS), so :meth:`MujocoPreview.close` could not release it.
    Each render makes it current again (cheap).
    """
    if os.environ.get("MUJOCO_GL") != "egl":
        return
    try:
        from mujoco import egl
    except ImportError:
        return
    if egl.EGL_DISPLAY is not None:
        egl.EGL.eglMakeCurrent(egl.EGL_DISPLAY, egl.EGL.EGL_NO_SURFACE, egl.EGL.EGL_NO_SURFACE,
                               egl.EGL.EGL_NO_CONTEXT)


class MujocoPreview:
    """The robot in MuJoCo, following joint targets; renders RGB frames offscreen.

    Parameters
    ----------
    profile : RobotProfile or str
        Robot profile (or built-in name / path); its ``mjcf`` names the model.
    width, height : int
        Frame size in pixels.
    physics : bool
        True: position actuators track the targets under gravity (the pose
        lags and sags like servos). False: the pose is set to the targets
        exactly at each :meth:`step` (kinematic).
    camera : str, optional
        A camera of the model (the Bioloid's: :data:`CAMERAS`), or
        :data:`FREE_CAMERA`. A named camera the model lacks is an error naming
        the model file and its cameras. None (default): :data:`DEFAULT_CAMERA`
        if the model has it, else MuJoCo's free camera aimed at the robot from
        its front right (:func:`free_camera`), said once in a note
        (:attr:`camera_note`, logged to ``upg.preview``).
    shadows, reflections : bool
        Off by default: on llvmpipe they multiply the render time several-fold.
    multisample : int
        Anti-aliasing samples per pixel (0 = off). Off by default for the live
        preview: on llvmpipe 4x costs about twice the render time; ``render``
        files use 4.
    mjcf_path : str or Path, optional
        Use this model file instead of the profile's.

    Notes
    -----
    ``set_targets``/``step`` may run in one thread (the playback engine) and
    ``render`` in another (the GUI): a lock guards the simulation state.
    """

    def __init__(self, profile: RobotProfile | str = "bioloid", width: int = 320, height: int = 240,
                 physics: bool = True, camera: str | None = None, shadows: bool = False,
                 reflections: bool = False, multisample: int = 0, mjcf_path: str | Path | None = None):
        self.profile = load_profile(profile) if isinstance(profile, (str, Path)) else profile
        if width < 16 or height < 16:
            raise PreviewError(f"frame size {width}x{height} is too small (at least 16x16)")
        self.width, self.height = int(width), int(height)
        self.physics = bool(physics)
        self.shadows, self.reflections = bool(shadows), bool(reflections)
        self.model = load_model(self.profile, mjcf_path)
        #: The MJCF file the model was loaded from.
        self.mjcf_file = Path(mjcf_path) if mjcf_path is not None else self.profile.mjcf_path()
        #: The model camera drawn from, or None: MuJoCo's free camera (:attr:`free_camera`).
        self.camera: str | None = self._choose_camera(camera)
        #: Why the free camera is used although no one asked for it (None: it is not).
        self.camera_note: str | None = None
        #: The free camera (an ``mujoco.MjvCamera``) when :attr:`camera` is None.
        self.free_camera: mujoco.MjvCamera | None = None
        # The offscreen buffer must hold the frame; it is fixed when a context is made.
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.height)
        if not 0 <= multisample <= 16:
            raise PreviewError(f"multisample must be 0..16, got {multisample}")
        self.model.vis.quality.offsamples = int(multisample)
        self.data = mujoco.MjData(self.model)
        names = self.profile.joint_names
        self._qadr = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in names])
        self._dadr = np.array([self.model.jnt_dofadr[self.model.joint(n).id] for n in names])
        self._act = np.array([self.model.actuator(n).id for n in names])
        self._gain0 = self.model.actuator_gainprm[:, 0].copy()
        self._bias0 = self.model.actuator_biasprm[:, :3].copy()
        self._lock = threading.Lock()
        self._renderers: dict[int, mujoco.Renderer] = {}
        self._debt_s = 0.0
        self._torque_on = True
        self._closed = False
        self.reset()
        if self.camera is None:
            self.free_camera = free_camera(self.model, self.data, self.profile, self.width, self.height)
            if camera is None:
                self.camera_note = (f"{self.mjcf_file} has no camera {DEFAULT_CAMERA!r}: the preview uses MuJoCo's "
                                    "free camera aimed at the robot from its front right (add a <camera> to the "
                                    "model to choose the view; see docs/preview.md)")
                if str(self.mjcf_file) not in _noted_fallbacks:
                    _noted_fallbacks.add(str(self.mjcf_file))
                    log.warning("note: %s", self.camera_note)

    def _choose_camera(self, camera: str | None) -> str | None:
        """The model camera to draw from (None: the free camera); an unknown asked-for name raises."""
        names = [self.model.camera(i).name for i in range(self.model.ncam)]
        if camera is None:
            return DEFAULT_CAMERA if DEFAULT_CAMERA in names else None
        if camera in names:
            return camera
        if camera == FREE_CAMERA:
            return None
        named = [n for n in names if n]
        if named:
            raise PreviewError(f"unknown camera {camera!r}: {self.mjcf_file} has the camera(s) {', '.join(named)} "
                               f"(or ask for {FREE_CAMERA!r}: MuJoCo's free camera aimed at the robot)")
        if names:
            raise PreviewError(f"unknown camera {camera!r}: {self.mjcf_file} has {len(names)} camera(s), none of "
                               f"them named; give one a name=\"{camera}\" attribute (or ask for {FREE_CAMERA!r}: "
                               "MuJoCo's free camera aimed at the robot)")
        raise PreviewError(
            f"unknown camera {camera!r}: {self.mjcf_file} has no cameras; add one inside its <worldbody>, e.g. "
            f"{self._camera_example(camera)}, or ask for no camera (render: leave out --camera) or "
            f"{FREE_CAMERA!r} to get MuJoCo's free camera aimed at the robot")

    def _camera_example(self, name: str) -> str:
        """An MJCF ``<camera>`` element named ``name`` where the free camera would be, aimed at the torso."""
        data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, data)
        cam = free_camera(self.model, data, self.profile, self.width, self.height)
        az, el = math.radians(cam.azimuth), math.radians(cam.elevation)
        look = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        pos = " ".join(f"{v:.2f}" for v in np.asarray(cam.lookat) - cam.distance * look)
        target = self.profile.torso_frame[0]
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, target) < 0:
            named = [self.model.body(b).name for b in range(1, self.model.nbody) if self.model.body(b).name]
            target = named[0] if named else "BODY"
        return f'<camera name="{name}" pos="{pos}" mode="targetbody" target="{target}"/>'

    # --- state ---------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.profile.joint_names

    @property
    def timestep(self) -> float:
        """Physics step (s) of the model."""
        return float(self.model.opt.timestep)

    @property
    def sim_time(self) -> float:
        """Simulated time (s) since the last reset."""
        return float(self.data.time)

    @property
    def torque_enabled(self) -> bool:
        return self._torque_on

    def reset(self, pose_deg: np.ndarray | None = None) -> None:
        """Put the robot at ``pose_deg`` (default the rest pose), at rest, targets there."""
        pose = self.profile.rest_deg if pose_deg is None else self._check(pose_deg, "pose_deg")
        pose = np.clip(np.where(np.isfinite(pose), pose, self.profile.rest_deg),
                       self.profile.min_deg, self.profile.max_deg)
        with self._lock:
            mujoco.mj_resetData(self.model, self.data)
            self.data.qpos[self._qadr] = np.radians(pose)
            self.data.ctrl[self._act] = np.radians(pose)
            self._debt_s = 0.0
            mujoco.mj_forward(self.model, self.data)

    def place(self, pose_deg: np.ndarray) -> None:
        """Put the robot at ``pose_deg`` (n_joints,) degrees at once, still, targets there.

        Unlike :meth:`reset` the simulated time and the torque state stay as
        they are; NaN entries leave that joint where it is. Used to make the
        preview show where the real robot is (the playback engine on start
        and re-arm, and while the servos are limp).
        """
        pose = self._check(pose_deg, "pose_deg")
        take = np.isfinite(pose)
        pose = np.clip(np.where(take, pose, 0.0), self.profile.min_deg, self.profile.max_deg)
        with self._lock:
            self.data.qpos[self._qadr[take]] = np.radians(pose[take])
            self.data.qvel[self._dadr[take]] = 0.0
            self.data.ctrl[self._act[take]] = np.radians(pose[take])
            mujoco.mj_forward(self.model, self.data)

    def _check(self, values: np.ndarray, what: str) -> np.ndarray:
        a = np.asarray(values, dtype=np.float64)
        if a.shape != (len(self.joint_names),):
            raise ValueError(f"{what} must have shape ({len(self.joint_names)},), got {a.shape}")
        return a

    def set_targets(self, targets_deg: np.ndarray) -> None:
        """Command joint angles, shape (n_joints,), degrees in profile order.

        Values outside the joint limits are clipped to them (as the actuators'
        ctrlrange does); NaN entries keep that joint's previous target.
        """
        t = self._check(targets_deg, "targets_deg")
        with self._lock:
            current = self.data.ctrl[self._act]
            new = np.where(np.isfinite(t), np.radians(np.clip(t, self.profile.min_deg, self.profile.max_deg)), current)
            self.data.ctrl[self._act] = new

    def step(self, dt: float) -> int:
        """Advance the simulation by ``dt`` seconds of engine time.

        Runs whole model timesteps; the remainder is carried to the next call,
        so over many engine ticks simulated time equals engine time (lockstep).
        At most :data:`MAX_STEP_S` is simulated per call.

        Returns
        -------
        int
            Physics substeps taken.
        """
        if not (dt >= 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite number >= 0, got {dt!r}")
        h = self.timestep
        with self._lock:
            self._debt_s = min(self._debt_s + dt, MAX_STEP_S)
            n = int(math.floor(self._debt_s / h + 1e-9))
            self._debt_s = max(0.0, self._debt_s - n * h)
            if self.physics:
                for _ in range(n):
                    mujoco.mj_step(self.model, self.data)
            else:
                if self._torque_on:
                    self.data.qpos[self._qadr] = self.data.ctrl[self._act]
                self.data.qvel[:] = 0.0
                self.data.time += n * h
                mujoco.mj_forward(self.model, self.data)
        return n

    def joint_positions_deg(self) -> np.ndarray:
        """Measured joint angles, shape (n_joints,), degrees in profile order."""
        with self._lock:
            return np.degrees(self.data.qpos[self._qadr])

    def joint_velocities_dps(self) -> np.ndarray:
        """Measured joint velocities, shape (n_joints,), degrees per second."""
        with self._lock:
            return np.degrees(self.data.qvel[self._dadr])

    def targets_deg(self) -> np.ndarray:
        """Current commanded angles, shape (n_joints,), degrees."""
        with self._lock:
            return np.degrees(self.data.ctrl[self._act])

    def torque_off(self) -> None:
        """Zero every actuator's gains: the robot goes limp (arms drop under gravity)."""
        with self._lock:
            self.model.actuator_gainprm[:, 0] = 0.0
            self.model.actuator_biasprm[:, :3] = 0.0
            self._torque_on = False

    def torque_on(self) -> None:
        """Restore the actuators' gains, holding the current pose (no jump)."""
        with self._lock:
            self.data.ctrl[self._act] = self.data.qpos[self._qadr]
            self.model.actuator_gainprm[:, 0] = self._gain0
            self.model.actuator_biasprm[:, :3] = self._bias0
            self._torque_on = True

    # --- rendering -----------------------------------------------------------
    def _renderer(self) -> "mujoco.Renderer":
        key = threading.get_ident()
        r = self._renderers.get(key)
        if r is None:
            try:
                r = mujoco.Renderer(self.model, height=self.height, width=self.width)
                _release_gl_context()
            except Exception as exc:  # the GL backend's own exception types vary
                raise PreviewError(_renderer_problem(exc, self.width, self.height)) from None
            self._renderers[key] = r
        return r

    def render(self) -> np.ndarray:
        """Draw the current pose from :attr:`camera`.

        Returns
        -------
        ndarray of uint8, shape (height, width, 3)
            RGB, row 0 at the top.
        """
        if self._closed:
            raise PreviewError("render() after close()")
        r = self._renderer()
        with self._lock:
            r.update_scene(self.data, camera=self.camera if self.camera is not None else self.free_camera)
        flags = r.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.reflections
        try:
            return r.render()
        finally:
            _release_gl_context()

    def close(self) -> None:
        """Release the renderers (GL contexts). Safe to call twice."""
        self._closed = True
        renderers, self._renderers = self._renderers, {}
        for r in renderers.values():
            try:
                r.close()
            except Exception:  # a context made by another, finished thread may be gone already
                pass

    def __enter__(self) -> "MujocoPreview":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def measure_preview_fps(width: int = 320, height: int = 240, seconds: float = 2.0,
                        profile: RobotProfile | str = "bioloid", frame_rate: float = 30.0,
                        multisample: int = 0) -> dict:
    """Frame rate of the preview: physics for one frame period, then one render.

    Each frame steps the physics by ``1 / frame_rate`` s of simulated time (what
    a real-time preview at that rate must simulate) with the demo wave as
    targets, then renders (``multisample`` as in :class:`MujocoPreview`). The
    first frame (shader compilation) is timed separately and not counted.

    Returns
    -------
    dict
        ``fps`` (frames per second achieved), ``frames``, ``render_ms_p50``,
        ``render_ms_p99``, ``physics_ms_p50`` (per frame), ``first_frame_ms``,
        ``width``, ``height``, ``multisample``, ``backend`` (MUJOCO_GL),
        ``substeps_per_frame``.
    """
    render_ms: list[float] = []
    physics_ms: list[float] = []
    with MujocoPreview(profile, width=width, height=height, physics=True, multisample=multisample) as preview:
        t0 = time.perf_counter()
        preview.render()
        first_ms = (time.perf_counter() - t0) * 1e3
        period = 1.0 / frame_rate
        substeps = 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            a = time.perf_counter()
            preview.set_targets(demo_wave_deg(preview.profile, preview.sim_time))
            substeps = preview.step(period)
            b = time.perf_counter()
            preview.render()
            c = time.perf_counter()
            physics_ms.append((b - a) * 1e3)
            render_ms.append((c - b) * 1e3)
        elapsed = time.perf_counter() - start
    return {
        "fps": len(render_ms) / elapsed,
        "frames": len(render_ms),
        "render_ms_p50": float(np.percentile(render_ms, 50)),
        "render_ms_p99": float(np.percentile(render_ms, 99)),
        "physics_ms_p50": float(np.percentile(physics_ms, 50)),
        "first_frame_ms": first_ms,
        "width": width,
        "height": height,
        "multisample": multisample,
        "backend": os.environ.get("MUJOCO_GL", ""),
        "substeps_per_frame": substeps,
    }


def _renderer_problem(exc: Exception, width: int, height: int) -> str:
    """Why no renderer could be made, with the fix that fits: the frame's size, or the GL backend."""
    text = str(exc)
    if "framebuffer" in text.lower() or "offwidth" in text.lower() or "offheight" in text.lower():
        # The GL backend works; the size does not fit its offscreen buffer (or the model's limit).
        return (f"cannot render {width}x{height} pixels offscreen ({text}): the frame size is too large "
                "for the GL backend; use a smaller width and height")
    return (f"cannot create a MuJoCo offscreen renderer with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} "
            f"({text}); use MUJOCO_GL=egl (Mesa libegl1) or MUJOCO_GL=osmesa (libosmesa6)")
