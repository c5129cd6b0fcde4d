"""Owns the playback engine, its sinks, the servo emulator and the preview renderer.

No Qt here. Everything that can block (opening sinks, shutting an engine
down, starting the emulator) runs on one "host" thread, one job at a time, and
returns a ``Future``; the GUI never waits on it. Changing the servo port
rebuilds the engine with the new sink list (the engine's sinks are fixed for
its lifetime), reusing one :class:`MujocoPreview` so the shaders compile once.
A separate render thread keeps the latest preview frame for the GUI to show:
EGL contexts are per thread, and rendering (15-25 ms) must not run on the GUI
thread.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable

import numpy as np

from core.robot import RobotProfile

#: A preview frame is rendered again only when a joint moved more than this (rad) since the last one.
POSE_EPS_RAD = 2e-4
#: The port name that means "the in-process servo emulator".
EMULATOR_PORT = "emulator"


class EngineHost:
    """Builds, rebuilds and shuts down the engine off the GUI thread.

    Parameters
    ----------
    profile : RobotProfile
    preview : bool
        Include the MuJoCo preview sink (and the render thread).
    listener : callable ``(EngineState)``, optional
        Engine event listener (called from the engine thread).
    render_fps : float
        Preview frames per second rendered for the GUI.
    """

    def __init__(self, profile: RobotProfile, preview: bool = True,
                 listener: Callable | None = None, render_fps: float = 12.0,
                 preview_size: tuple[int, int] = (320, 240)):
        self.profile = profile
        self.want_preview = preview
        self.listener = listener
        self.render_fps = float(render_fps)
        self.preview_size = preview_size
        self.engine = None              # PlaybackEngine, replaced by one reference assignment
        self.port: str | None = None    # servo port of the running engine (None: no servo sink)
        self.emulator = None            # ServoEmulator while the emulator port is used
        self.mujoco_sink = None
        self._preview = None
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="engine-host")
        self._frame: np.ndarray | None = None
        self._frame_seq = 0
        self._render_stop = threading.Event()
        self._render_thread: threading.Thread | None = None
        self.render_error: str | None = None
        #: A note about the preview that is no error (the model has no front_side camera: the free camera is used).
        self.preview_note: str | None = None
        #: False while no panel shows the preview: the render thread then sleeps (the physics runs on).
        self.render_wanted = True
        self.estop_reason_on_start: Callable[[], str | None] = lambda: None

    # --- jobs (return at once) ---------------------------------------------------
    def configure(self, port: str | None) -> Future:
        """(Re)build the engine with the preview and, if ``port`` is given, a servo sink.

        ``port`` is a serial device or :data:`EMULATOR_PORT`. The Future
        resolves to the port in use, or raises what opening failed with (then
        an engine without the servo sink is running, so the preview still works).
        """
        return self._pool.submit(self._configure, port)

    def shutdown(self) -> Future:
        """Stop the engine (servos torque off), the emulator and the renderer."""
        self._render_stop.set()
        fut = self._pool.submit(self._shutdown)
        self._pool.shutdown(wait=False)
        return fut

    # --- reading ------------------------------------------------------------------
    def latest_frame(self) -> tuple[int, np.ndarray | None]:
        """(sequence number, RGB frame (H, W, 3) uint8 or None)."""
        return self._frame_seq, self._frame

    # --- host thread ----------------------------------------------------------------
    def _make_preview(self):
        if self._preview is None and self.want_preview:
            from core.io.mujoco_preview import MujocoPreview

            w, h = self.preview_size
            # No camera named: the model's front_side camera if it has one (the Bioloid's), else
            # MuJoCo's free camera aimed at the robot (a user's MJCF without cameras), said once.
            self._preview = MujocoPreview(self.profile, width=w, height=h, physics=True)
            self.preview_note = self._preview.camera_note
        return self._preview

    def _configure(self, port: str | None) -> str | None:
        self._stop_engine()
        error: Exception | None = None
        try:
            self._start_engine(port)
        except Exception as exc:
            error = exc
            self._stop_engine()
            self._start_engine(None)   # keep the preview going without the failed servo sink
        if self.want_preview and self._render_thread is None:
            self._render_thread = threading.Thread(target=self._render_loop, name="preview-render", daemon=True)
            self._render_thread.start()
        if error is not None:
            raise error
        return self.port

    def _start_engine(self, port: str | None) -> None:
        from core.io.mujoco_sink import MujocoSink
        from core.playback.engine import PlaybackEngine

        sinks = []
        preview = self._make_preview()
        if preview is not None:
            preview.reset()
            self.mujoco_sink = MujocoSink(self.profile, preview=preview)
            sinks.append(self.mujoco_sink)
        if port is not None:
            from core.io.dynamixel.sink import DynamixelSink

            if port == EMULATOR_PORT:
                sinks.append(emulator_sink(self._emulator().device_path, self.profile))
            elif port.startswith("/dev/pts/"):
                # A pseudo-terminal is never a USB adapter: it is an emulator someone started.
                sinks.append(emulator_sink(port, self.profile))
            else:
                sinks.append(DynamixelSink(port, self.profile))
        engine = PlaybackEngine(self.profile, sinks, rate_hz=100.0, estop_category=1)
        if self.listener is not None:
            engine.add_listener(self.listener)
        # The app's latch outlives any one engine: a rebuilt engine starts latched too,
        # with torque off before its first tick (latched after start, the servos were
        # powered for the stop's ramp and hold, about 1.5 s).
        engine.start(latched=self.estop_reason_on_start() or None)
        self.engine = engine
        self.port = port

    def _emulator(self) -> "EmulatorProcess":
        if self.emulator is None or not self.emulator.alive():
            self.emulator = EmulatorProcess(int(self.profile.protocol), self.profile.servo_ids,
                                            profile=self.profile)
        return self.emulator

    def _stop_engine(self) -> None:
        engine, self.engine = self.engine, None
        self.port = None
        if engine is not None:
            engine.shutdown()

    def _shutdown(self) -> None:
        self._render_stop.set()
        if self._render_thread is not None:
            self._render_thread.join(2.0)
        self._stop_engine()
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None
        if self._preview is not None:
            self._preview.close()
            self._preview = None

    # --- render thread ------------------------------------------------------------------
    def _preview_pose(self) -> np.ndarray | None:
        """The preview's joint positions (rad), or None if it has none to read."""
        preview = self._preview
        data = getattr(preview, "data", None)
        return None if data is None else np.array(data.qpos)

    def _render_loop(self) -> None:
        period = 1.0 / self.render_fps
        t_next = time.monotonic()
        shown_pose: np.ndarray | None = None
        while not self._render_stop.is_set():
            sink = self.mujoco_sink
            try:
                if sink is not None and self.render_wanted:
                    # Rendering (llvmpipe, 15-30 ms of CPU) is the preview's cost: only when the
                    # robot moved since the frame on screen (a held or stopped pose costs nothing).
                    pose = self._preview_pose()
                    if pose is None or shown_pose is None or pose.shape != shown_pose.shape \
                            or float(np.max(np.abs(pose - shown_pose))) > POSE_EPS_RAD:
                        frame = sink.render()
                        shown_pose = None if pose is None else pose.copy()
                        self._frame = frame
                        self._frame_seq += 1
            except Exception as exc:  # reported once in the preview panel; rendering stops
                self.render_error = f"preview: {exc}"
                return
            t_next += period
            delay = t_next - time.monotonic()
            if delay < 0:
                t_next = time.monotonic()
            self._render_stop.wait(max(delay, 0.0))


def emulator_sink(device: str, profile: RobotProfile):
    """A DynamixelSink for an emulator: the core's pty tolerances (see ``core.io.dynamixel.sink``)."""
    from core.io.dynamixel.sink import EMULATOR_TOLERANCES, DynamixelSink

    return DynamixelSink(device, profile, **EMULATOR_TOLERANCES)


class EmulatorProcess:
    """``python -m core servo-emulator`` in a child process, answering on a pty.

    A child process, not a thread: an in-process emulator shares the GIL with
    the GUI, the live feed and training, and on a loaded machine it answered
    pings too late and let the pty buffer fill (write timeouts), which a real
    servo never does. As a separate process it behaves like the hardware.
    """

    def __init__(self, protocol: int = 1, ids=range(1, 19), start_timeout_s: float = 20.0,
                 profile: RobotProfile | None = None):
        import os
        import select
        import subprocess
        import sys
        from pathlib import Path

        from core.errors import ServoBusError

        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        id_list = ",".join(str(i) for i in ids)
        self.process = subprocess.Popen([sys.executable, "-m", "core", "servo-emulator", "--protocol",
                                         str(protocol), "--ids", id_list],
                                        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, cwd=root,
                                        text=True)
        deadline = time.monotonic() + start_timeout_s
        ready, _, _ = select.select([self.process.stdout], [], [], start_timeout_s)
        line = self.process.stdout.readline().strip() if ready else ""
        if not line.startswith("/dev/"):
            self.stop()
            raise ServoBusError(f"servo emulator did not start (printed {line!r})")
        self.device_path = line
        if profile is not None:
            # It prints its path once it serves; still, wait until every servo has
            # answered (a loaded machine can delay a fresh process by a second) rather
            # than race it: the sink's open then finds a bus that is up.
            from core.io.dynamixel.bus import ServoBus

            bus = ServoBus(line, profile)
            try:
                bus.open()
                silent = bus.wait_until_answering(max(1.0, deadline - time.monotonic()))
            finally:
                bus.close()
            if silent:
                self.stop()
                raise ServoBusError(f"servo emulator on {line}: servo(s) {', '.join(map(str, silent))} did not "
                                    f"answer within {start_timeout_s:g} s of its start")

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self) -> None:
        """Terminate the child and wait for it (host thread only)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(3.0)
            except Exception:
                self.process.kill()
                self.process.wait(3.0)
        if self.process.stdout is not None:
            self.process.stdout.close()
