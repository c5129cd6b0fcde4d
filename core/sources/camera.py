"""Camera skeletons: a webcam or a phone's MJPEG stream through OpenCV and MediaPipe's pose landmarker.

Addresses: ``camera://INDEX?model=PATH[&min_visibility=0.5]`` (a local camera)
and ``mjpeg://HOST:PORT/PATH?model=PATH`` (the HTTP MJPEG stream a phone
IP-camera app serves, for example ``mjpeg://192.168.1.20:8080/video``, read as
``http://192.168.1.20:8080/video``; ``https=1`` for HTTPS). OpenCV's FFmpeg
backend opens both; a stream that cannot be reached, or stops delivering
frames for ``read_timeout`` seconds (default 5), ends the source with a
:class:`SourceError` naming the address, so the consumer (mirror, the app)
puts the robot in its safe state as for any lost source.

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

The pose detector is an object with ``detect(rgb, stamp_ms) -> (world (33, 3),
visibility (33,)) | None`` and ``close()`` (:class:`MediaPipePose` by default),
so the frame path can be tested with a stand-in detector and no model file.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Protocol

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


#: Seconds to wait for a camera or stream to open, and for its next frame.
OPEN_TIMEOUT_S = 5.0
READ_TIMEOUT_S = 5.0


class PoseDetector(Protocol):
    """What the camera source needs of a pose estimator."""

    def detect(self, rgb: np.ndarray, stamp_ms: int) -> tuple[np.ndarray, np.ndarray] | None:
        """World landmarks (33, 3) and visibilities (33,) of the person in ``rgb`` (H, W, 3), or None."""

    def close(self) -> None:
        """Release the model."""


class MediaPipePose:
    """MediaPipe's pose landmarker in video mode (one person)."""

    def __init__(self, model: Path, url: str = "camera"):
        from mediapipe.tasks.python import BaseOptions
        from mediapipe.tasks.python.vision import PoseLandmarker, PoseLandmarkerOptions, RunningMode

        try:
            options = PoseLandmarkerOptions(base_options=BaseOptions(model_asset_path=str(model)),
                                            running_mode=RunningMode.VIDEO, num_poses=1)
            self._landmarker = PoseLandmarker.create_from_options(options)
        except Exception as exc:  # noqa: BLE001 - mediapipe raises plain RuntimeError/ValueError
            raise SourceError(f"{url}: cannot load the pose model {model} ({exc}); {MODEL_HELP}") from None

    def detect(self, rgb: np.ndarray, stamp_ms: int) -> tuple[np.ndarray, np.ndarray] | None:
        import mediapipe as mp

        result = self._landmarker.detect_for_video(mp.Image(image_format=mp.ImageFormat.SRGB, data=rgb), stamp_ms)
        if not result.pose_world_landmarks:
            return None
        lms = result.pose_world_landmarks[0]
        world = np.array([[p.x, p.y, p.z] for p in lms])
        vis = np.array([p.visibility if p.visibility is not None else 1.0 for p in lms])
        return world, vis

    def close(self) -> None:
        self._landmarker.close()


def open_video(target: int | str, label: str, open_timeout_s: float = OPEN_TIMEOUT_S,
               read_timeout_s: float = READ_TIMEOUT_S):
    """A ``cv2.VideoCapture`` of a camera index or a stream URL, opened, with timeouts.

    Raises
    ------
    SourceError
        It cannot be opened (the message names ``label`` and what to check).
    """
    import cv2

    if isinstance(target, int):
        capture = cv2.VideoCapture(target)
        what = f"camera {target} (is it connected and free?)"
    else:
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(open_timeout_s * 1000),
                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(read_timeout_s * 1000)]
        capture = cv2.VideoCapture(target, cv2.CAP_FFMPEG, params)
        what = (f"the stream {target} (is the phone's camera app serving, on the same network, "
                "and is the address right?)")
    if not capture.isOpened():
        capture.release()
        raise SourceError(f"{label}: cannot open {what}")
    return capture


class CameraSource(SkeletonSource):
    """Camera or stream frames -> a pose detector -> canonical skeleton frames.

    Parameters
    ----------
    url : str
        The address (for messages).
    target : int or str
        Camera index, or the stream URL OpenCV opens.
    model : Path or None
        The MediaPipe model file (used by the default detector).
    detector : callable ``() -> PoseDetector``, optional
        Builds the detector in :meth:`open` (default: :class:`MediaPipePose` of ``model``).
    read_timeout_s : float
        A stream that delivers no frame for this long ends the source with an error.
    """

    joint_set = MEDIAPIPE_JOINTS

    def __init__(self, url: str, target: int | str, model: Path | None, min_visibility: float = 0.5,
                 capacity: int = DEFAULT_CAPACITY, detector: Callable[[], PoseDetector] | None = None,
                 read_timeout_s: float = READ_TIMEOUT_S):
        super().__init__(url, capacity)
        self.target = target
        self.model = model
        self.min_visibility = float(min_visibility)
        self.read_timeout_s = float(read_timeout_s)
        self._make_detector = detector or (lambda: MediaPipePose(self.model, self.url))
        self._capture = None
        self._detector: PoseDetector | None = None

    def _setup(self) -> None:
        self._detector = self._make_detector()
        try:
            self._capture = open_video(self.target, self.url, read_timeout_s=self.read_timeout_s)
        except BaseException:
            self._detector.close()
            self._detector = None
            raise

    def _run(self) -> None:
        import cv2

        start = time.monotonic()
        last_ms = -1
        js = MEDIAPIPE_JOINTS
        while not self._stop.is_set():
            ok, bgr = self._capture.read()
            now = time.monotonic()
            if not ok:
                if self._stop.is_set():
                    break
                what = "camera" if isinstance(self.target, int) else "stream"
                raise SourceError(f"{self.url}: the {what} stopped delivering frames")
            stamp_ms = max(last_ms + 1, int((now - start) * 1000))   # the landmarker wants increasing stamps
            last_ms = stamp_ms
            found = self._detector.detect(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), stamp_ms)
            if found is not None:
                frame = landmarks_to_frame(found[0], found[1], now - start, self.min_visibility)
            else:
                frame = SkeletonFrame(js, now - start, np.full((js.n_joints, 3), np.nan), np.zeros(js.n_joints, bool))
            self._accept(frame, now)

    def _teardown(self) -> None:
        if self._capture is not None:
            self._capture.release()
        if self._detector is not None:
            self._detector.close()


def open_camera_source(address: SourceAddress, capacity: int = DEFAULT_CAPACITY) -> CameraSource:
    """Build (not start) a ``camera://`` or ``mjpeg://`` source; checks the model and the packages first.

    Raises
    ------
    SourceError
        No ``model``, a model path that does not exist, mediapipe or OpenCV
        missing, a malformed address: the message says where to get the model
        and how to pass it.
    """
    if address.scheme == "mjpeg":
        opts = address.options(model=str, min_visibility=float, https=bool, read_timeout=float)
        if not address.netloc:
            raise SourceError(f"{address.url}: expected mjpeg://HOST:PORT/PATH, e.g. mjpeg://192.168.1.20:8080/video")
        target: int | str = f"{'https' if opts.get('https') else 'http'}://{address.netloc}{address.path}"
        example = "mjpeg://PHONE:8080/video?model=/path/pose_landmarker_full.task"
    else:
        opts = address.options(model=str, min_visibility=float)
        try:
            target = int(address.netloc or "0")
        except ValueError:
            raise SourceError(f"{address.url}: the camera index must be a number, e.g. camera://0 "
                              "(a phone's stream: mjpeg://HOST:PORT/PATH)") from None
        example = "camera://0?model=/path/pose_landmarker_full.task"
    model = opts.get("model")
    if not model:
        raise SourceError(f"{address.url}: the camera source needs a pose model file; {MODEL_HELP} "
                          f"(for this address: {example})")
    path = Path(model).expanduser()
    if not path.is_file():
        raise SourceError(f"{address.url}: pose model {path} not found; {MODEL_HELP}")
    try:
        import cv2  # noqa: F401
        import mediapipe  # noqa: F401
    except ImportError as exc:
        raise SourceError(f"{address.url}: the camera source needs the '{exc.name}' package "
                          f"(pip install mediapipe opencv-python-headless); {MODEL_HELP}") from None
    timeout = opts.get("read_timeout", READ_TIMEOUT_S)
    if not timeout > 0:
        raise SourceError(f"{address.url}: read_timeout must be positive seconds, got {timeout}")
    return CameraSource(address.url, target, path, opts.get("min_visibility", 0.5), capacity,
                        read_timeout_s=timeout)
