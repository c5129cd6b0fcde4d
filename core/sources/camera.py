"""``camera://INDEX?model=PATH[&min_visibility=0.5]``: a webcam through OpenCV and MediaPipe's pose landmarker.

The app cannot download the model: the user gives the path of MediaPipe's
``pose_landmarker_*.task`` file (lite, full or heavy), from the Pose Landmarker
page of Google's MediaPipe models ("Pose landmark detection guide", models
section). Without it, or without the ``mediapipe`` package, opening the source
raises :class:`SourceError` saying where to get it and how to pass it.

The 33 *world* landmarks (metres, origin between the hips; x to the image's
right, y down, z away from the camera) become the canonical joints
(:data:`MEDIAPIPE_JOINTS`) in the Kinect convention (+y up, +z away from the
sensor, x to the sensor's left): ``(-x, -y, z)``, a rotation, so handedness
and the angle layer's conventions hold. Derived joints: ``neck`` = mid
shoulders, ``hip_center`` = mid hips, ``spine`` = between them, ``head`` = mid
ears. A landmark whose visibility is below ``min_visibility`` is invalid (and
so are joints derived from it); a camera frame with no person is a lost frame.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from core.skeleton import CANONICAL_JOINTS, JointSet, SkeletonFrame
from core.sources.base import DEFAULT_CAPACITY, SkeletonSource, SourceError
from core.sources.urls import SourceAddress

MODEL_HELP = ("download MediaPipe's pose landmarker model (pose_landmarker_lite.task, _full or _heavy) from the "
              "Pose Landmarker section of Google's MediaPipe models page "
              "(https://ai.google.dev/edge/mediapipe/solutions/vision/pose_landmarker), then pass its path: "
              "camera://0?model=/path/pose_landmarker_full.task")

#: Canonical joints only: what the angle layer needs, named as itself.
MEDIAPIPE_JOINTS = JointSet(name="mediapipe_pose", joints=CANONICAL_JOINTS,
                            canonical={j: j for j in CANONICAL_JOINTS},
                            parents=(1, 2, 3, -1, 1, 4, 5, 1, 7, 8, 3, 3))

#: MediaPipe pose landmark indices.
LANDMARK = {"nose": 0, "left_ear": 7, "right_ear": 8, "left_shoulder": 11, "right_shoulder": 12,
            "left_elbow": 13, "right_elbow": 14, "left_wrist": 15, "right_wrist": 16,
            "left_hip": 23, "right_hip": 24}
_DIRECT = ("left_shoulder", "left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist",
           "left_hip", "right_hip")
_TO_KINECT = np.array([-1.0, -1.0, 1.0])


def landmarks_to_frame(world: np.ndarray, visibility: np.ndarray, t: float,
                       min_visibility: float = 0.5) -> SkeletonFrame:
    """Map one pose's world landmarks to a canonical-joint frame.

    Parameters
    ----------
    world : ndarray, shape (33, 3)
        MediaPipe world landmarks, metres.
    visibility : ndarray, shape (33,)
        Per-landmark visibility in [0, 1].
    t : float
        Frame time (s).
    min_visibility : float

    Returns
    -------
    SkeletonFrame
        :data:`MEDIAPIPE_JOINTS`, positions shape (12, 3) in the Kinect convention.
    """
    world = np.asarray(world, dtype=np.float64).reshape(33, 3) * _TO_KINECT
    seen = np.asarray(visibility, dtype=np.float64).reshape(33) >= min_visibility
    pos = np.full((MEDIAPIPE_JOINTS.n_joints, 3), np.nan)
    ok = np.zeros(MEDIAPIPE_JOINTS.n_joints, dtype=bool)

    def put(name: str, a: str, b: str | None = None) -> None:
        ia, ib = LANDMARK[a], LANDMARK[b or a]
        if seen[ia] and seen[ib]:
            k = MEDIAPIPE_JOINTS.index(name)
            pos[k] = 0.5 * (world[ia] + world[ib])
            ok[k] = True

    for name in _DIRECT:
        put(name, name)
    put("neck", "left_shoulder", "right_shoulder")
    put("hip_center", "left_hip", "right_hip")
    put("head", "left_ear", "right_ear")
    n, h = MEDIAPIPE_JOINTS.index("neck"), MEDIAPIPE_JOINTS.index("hip_center")
    if ok[n] and ok[h]:
        s = MEDIAPIPE_JOINTS.index("spine")
        pos[s] = 0.5 * (pos[n] + pos[h])
        ok[s] = True
    return SkeletonFrame(MEDIAPIPE_JOINTS, float(t), pos, ok)


class CameraSource(SkeletonSource):
    """Webcam frames -> MediaPipe pose landmarker (video mode) -> canonical skeleton frames."""

    joint_set = MEDIAPIPE_JOINTS

    def __init__(self, url: str, index: int, model: Path, min_visibility: float = 0.5,
                 capacity: int = DEFAULT_CAPACITY):
        super().__init__(url, capacity)
        self.index = index
        self.model = model
        self.min_visibility = float(min_visibility)
        self._capture = None
        self._landmarker = None

    def _setup(self) -> None:
        import cv2
        from mediapipe.tasks.python import BaseOptions
        from mediapipe.tasks.python.vision import PoseLandmarker, PoseLandmarkerOptions, RunningMode

        try:
            options = PoseLandmarkerOptions(base_options=BaseOptions(model_asset_path=str(self.model)),
                                            running_mode=RunningMode.VIDEO, num_poses=1)
            self._landmarker = PoseLandmarker.create_from_options(options)
        except Exception as exc:  # noqa: BLE001 - mediapipe raises plain RuntimeError/ValueError
            raise SourceError(f"{self.url}: cannot load the pose model {self.model} ({exc}); {MODEL_HELP}") from None
        capture = cv2.VideoCapture(self.index)
        if not capture.isOpened():
            self._landmarker.close()
            raise SourceError(f"{self.url}: cannot open camera {self.index} (is it connected and free?)")
        self._capture = capture

    def _run(self) -> None:
        import cv2
        import mediapipe as mp

        start = time.monotonic()
        last_ms = -1
        while not self._stop.is_set():
            ok, bgr = self._capture.read()
            now = time.monotonic()
            if not ok:
                raise SourceError(f"{self.url}: the camera stopped delivering frames")
            stamp_ms = max(last_ms + 1, int((now - start) * 1000))   # the landmarker wants increasing stamps
            last_ms = stamp_ms
            image = mp.Image(image_format=mp.ImageFormat.SRGB, data=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            result = self._landmarker.detect_for_video(image, stamp_ms)
            if result.pose_world_landmarks:
                lms = result.pose_world_landmarks[0]
                world = np.array([[p.x, p.y, p.z] for p in lms])
                vis = np.array([p.visibility if p.visibility is not None else 1.0 for p in lms])
                frame = landmarks_to_frame(world, vis, now - start, self.min_visibility)
            else:
                js = MEDIAPIPE_JOINTS
                frame = SkeletonFrame(js, now - start, np.full((js.n_joints, 3), np.nan), np.zeros(js.n_joints, bool))
            self._accept(frame, now)

    def _teardown(self) -> None:
        if self._capture is not None:
            self._capture.release()
        if self._landmarker is not None:
            self._landmarker.close()


def open_camera_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> CameraSource:
    """Build (not start) a camera source; checks the model and the packages first.

    Raises
    ------
    SourceError
        No ``model``, a model path that does not exist, mediapipe or OpenCV
        missing: the message says where to get the model and how to pass it.
    """
    opts = address.options(model=str, min_visibility=float)
    try:
        index = int(address.netloc or "0")
    except ValueError:
        raise SourceError(f"{address.url}: the camera index must be a number, e.g. camera://0") from None
    model = opts.get("model")
    if not model:
        raise SourceError(f"{address.url}: the camera source needs a pose model file; {MODEL_HELP}")
    path = Path(model).expanduser()
    if not path.is_file():
        raise SourceError(f"{address.url}: pose model {path} not found; {MODEL_HELP}")
    try:
        import cv2  # noqa: F401
        import mediapipe  # noqa: F401
    except ImportError as exc:
        raise SourceError(f"{address.url}: the camera source needs the '{exc.name}' package "
                          f"(pip install mediapipe opencv-python-headless); {MODEL_HELP}") from None
    return CameraSource(address.url, index, path, opts.get("min_visibility", 0.5), capacity)
