"""camera://: the clear message without a model (no camera needed), and the landmark mapping."""

from __future__ import annotations

import numpy as np
import pytest

from core.capture.live import FrameAngles
from core.demo import DemoPerformer
from core.sources import SourceError, open_source
from core.sources.camera import LANDMARK, MEDIAPIPE_JOINTS, landmarks_to_frame


def test_without_model_says_where_to_get_it_and_how_to_pass_it():
    with pytest.raises(SourceError) as err:
        open_source("camera://0")
    text = str(err.value)
    assert "pose_landmarker" in text and "MediaPipe" in text and "camera://0?model=" in text


def test_missing_model_file_is_named(tmp_path):
    missing = tmp_path / "pose_landmarker_full.task"
    with pytest.raises(SourceError, match="pose_landmarker_full.task not found"):
        open_source(f"camera://0?model={missing}")
    with pytest.raises(SourceError, match="camera index must be a number"):
        open_source(f"camera://front?model={missing}")


def test_present_model_without_mediapipe_names_the_package(tmp_path):
    pytest.importorskip("cv2")
    try:
        import mediapipe  # noqa: F401
        pytest.skip("mediapipe is installed here")
    except ImportError:
        pass
    model = tmp_path / "pose_landmarker_lite.task"
    model.write_bytes(b"\0")
    with pytest.raises(SourceError, match="needs the 'mediapipe' package"):
        open_source(f"camera://0?model={model}")


def test_landmarks_map_to_canonical_joints_with_the_same_angles():
    clip = DemoPerformer(seed=5, seconds=1.0, lost_rate=0.0, glitches=False).clip()
    js = clip.joint_set
    frame = clip.frame(10)
    p = {name: frame.positions[js.index(name)] for name in js.joints}
    world = np.zeros((33, 3))
    for name in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                 "left_hip", "right_hip"):
        world[LANDMARK[name]] = p[name]
    world[LANDMARK["left_ear"]] = world[LANDMARK["right_ear"]] = p["head"]
    world = world * np.array([-1.0, -1.0, 1.0])     # into MediaPipe's axes (y down)
    vis = np.ones(33)
    out = landmarks_to_frame(world, vis, 0.5)
    assert out.joint_set is MEDIAPIPE_JOINTS and out.valid.all()
    want = FrameAngles(js)(frame.positions)
    got = FrameAngles(MEDIAPIPE_JOINTS)(out.positions)
    # Arm angles depend only on shoulders, elbows, wrists and the torso frame: equal up to the
    # different "up" (neck = mid-shoulders here), within a few degrees.
    np.testing.assert_allclose(np.array(got)[[2, 5]], np.array(want)[[2, 5]], atol=1e-9)   # elbows exact
    np.testing.assert_allclose(np.array(got)[[0, 1, 3, 4]], np.array(want)[[0, 1, 3, 4]], atol=6.0)
    vis[LANDMARK["left_wrist"]] = 0.1
    vis[LANDMARK["right_hip"]] = 0.0
    low = landmarks_to_frame(world, vis, 0.5)
    invalid = {MEDIAPIPE_JOINTS.joints[i] for i in np.flatnonzero(~low.valid)}
    assert invalid == {"left_wrist", "right_hip", "hip_center", "spine"}


# --- the phone head: an HTTP MJPEG stream (a local server on 127.0.0.1, bounded) -------------------------
class _MjpegServer:
    """Serves ``frames`` JPEG images as multipart/x-mixed-replace, then ends the stream (and stops)."""

    def __init__(self, frames: int = 24, fps: float = 30.0):
        import http.server
        import socketserver
        import threading

        cv2 = pytest.importorskip("cv2")
        images = []
        for k in range(frames):
            # even frames bright (a "person" for the stand-in detector), odd frames dark
            img = np.full((96, 128, 3), 200 if k % 2 == 0 else 20, np.uint8)
            images.append(cv2.imencode(".jpg", img)[1].tobytes())
        period = 1.0 / fps

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - http.server's name
                import time as _time

                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                for jpg in images:
                    self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                     + str(len(jpg)).encode() + b"\r\n\r\n" + jpg + b"\r\n")
                    _time.sleep(period)

            def log_message(self, *args):
                pass

        self.server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def _demo_landmarks():
    clip = DemoPerformer(seed=5, seconds=1.0, lost_rate=0.0, glitches=False).clip()
    js, frame = clip.joint_set, clip.frame(10)
    world = np.zeros((33, 3))
    for name in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                 "left_hip", "right_hip"):
        world[LANDMARK[name]] = frame.positions[js.index(name)]
    world[LANDMARK["left_ear"]] = world[LANDMARK["right_ear"]] = frame.positions[js.index("head")]
    return world * np.array([-1.0, -1.0, 1.0]), np.ones(33)


class _StandInDetector:
    """Finds "a person" in bright images (the landmarks of a demo frame), none in dark ones."""

    def __init__(self):
        self.world, self.vis = _demo_landmarks()
        self.images, self.stamps, self.closed = 0, [], False

    def detect(self, rgb, stamp_ms):
        assert rgb.shape == (96, 128, 3) and rgb.dtype == np.uint8
        self.images += 1
        self.stamps.append(stamp_ms)
        return (self.world, self.vis) if rgb.mean() > 100 else None

    def close(self):
        self.closed = True


def test_an_mjpeg_stream_gives_skeleton_frames_and_its_end_is_an_error_naming_it():
    from core.sources.camera import CameraSource

    server = _MjpegServer(frames=24)
    detector = _StandInDetector()
    url = f"mjpeg://127.0.0.1:{server.port}/video"
    source = CameraSource(url, f"http://127.0.0.1:{server.port}/video", None, detector=lambda: detector,
                          read_timeout_s=2.0)
    try:
        source.open()
        frames = []
        for received in source.frames(timeout=10.0):
            frames.append(received.frame)
        assert source.finished
    finally:
        source.close()
        server.close()
    assert detector.images == len(frames) >= 20 and detector.closed      # every image decoded and seen
    assert np.all(np.diff(detector.stamps) > 0)                           # increasing stamps
    seen = [f for f in frames if f.valid.any()]
    assert 0.3 < len(seen) / len(frames) < 0.7                             # the bright half
    want = landmarks_to_frame(detector.world, detector.vis, 0.0)
    np.testing.assert_allclose(seen[0].positions, want.positions)
    assert all(not f.valid.any() for f in frames if f not in seen)       # no person: a lost frame
    assert isinstance(source.error, SourceError) and url in str(source.error)
    assert "stopped delivering frames" in str(source.error)


def test_an_unreachable_stream_fails_to_open_naming_it():
    import socket

    from core.sources.camera import CameraSource

    with socket.socket() as s:           # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    detector = _StandInDetector()
    source = CameraSource(f"mjpeg://127.0.0.1:{port}/video", f"http://127.0.0.1:{port}/video", None,
                          detector=lambda: detector)
    with pytest.raises(SourceError, match=f"cannot open the stream http://127.0.0.1:{port}/video"):
        source.open()
    assert detector.closed


def test_mjpeg_addresses_are_checked_before_any_network(tmp_path):
    with pytest.raises(SourceError, match="needs a pose model file.*mjpeg://PHONE:8080/video"):
        open_source("mjpeg://192.168.1.20:8080/video")
    with pytest.raises(SourceError, match="expected mjpeg://HOST:PORT/PATH"):
        open_source("mjpeg://?model=x.task")
    with pytest.raises(SourceError, match="unknown option 'fps'"):
        open_source("mjpeg://192.168.1.20:8080/video?fps=30")
