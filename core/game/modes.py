"""Game modes on a live source: Command (gesture -> motion), Copy me (live score) and the runner thread.

Command mode never moves the robot itself: a recognised gesture becomes a
``play`` or ``stop`` command to the :class:`~core.playback.engine.PlaybackEngine`,
so every tick still passes through its one safety layer (limits, velocity
clamps, the e-stop latch). While the e-stop is latched a gesture is refused
(and the engine itself would refuse the play too). Free mode is the existing
:class:`~core.sources.mirror.Mirror` with its clutch and the engine's
tracking watchdog (no skeleton for 1 s -> rest), see :mod:`core.cli.game`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

from core.game.copy_me import CopyScore, score_take
from core.game.spotter import GestureEvent, GestureSpotter
from core.game.vocabulary import STOP_RESPONSE
from core.skeleton import SkeletonFrame, clip_from_frames

#: How long Command mode waits for the engine to take a command (s).
COMMAND_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class CommandOutcome:
    """What Command mode did with one event: ``action`` is ``play``, ``stop``, ``none`` or ``refused``."""

    event: GestureEvent
    action: str
    motion: str | None = None
    reason: str = ""

    def response_text(self) -> str:
        """What was done, e.g. ``played 'bow'`` (the GUI puts its own time stamp in front)."""
        return {"play": f"played {self.motion!r}", "stop": "stopped (ease to rest)",
                "none": "no response bound", "refused": f"refused: {self.reason}"}[self.action]

    def summary(self) -> str:
        """One line for the CLI log; the time is the source's clock (``frame.time``)."""
        e = self.event
        return f"{e.name} ({100 * e.confidence:.0f} %) at {e.end:.1f} s -> {self.response_text()}"


class CommandMode:
    """Turns spotted gestures into engine commands.

    Parameters
    ----------
    spotter : GestureSpotter
    engine : PlaybackEngine
    motions : callable (name) -> Motion
        Looks a bound motion up (``Library.get``).
    bindings : dict of str to str or None
        Gesture -> motion name, :data:`STOP_RESPONSE` or None (editable while running).
    """

    def __init__(self, spotter: GestureSpotter, engine, motions: Callable, bindings: dict[str, str | None]) -> None:
        self.spotter = spotter
        self.engine = engine
        self.motions = motions
        self.bindings = dict(bindings)
        self.log: list[CommandOutcome] = []

    def push(self, frame: SkeletonFrame) -> list[CommandOutcome]:
        """Feed one frame; carry out and return what the gestures it completed asked for."""
        out = [self.handle(e) for e in self.spotter.push(frame)]
        self.log += out
        return out

    def handle(self, event: GestureEvent) -> CommandOutcome:
        response = self.bindings.get(event.name)
        if response is None:
            return CommandOutcome(event, "none")
        if response == STOP_RESPONSE:
            try:
                self.engine.stop().result(COMMAND_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - a latched e-stop refuses stop too; say so
                return CommandOutcome(event, "refused", reason=str(exc) or type(exc).__name__)
            return CommandOutcome(event, "stop")
        if self.engine.state.estop_latched:
            return CommandOutcome(event, "refused", response, "the emergency stop is latched")
        try:
            motion = self.motions(response)
        except Exception as exc:  # noqa: BLE001 - a binding to a removed motion must not end the game
            return CommandOutcome(event, "refused", response, str(exc))
        if motion.model is None:
            return CommandOutcome(event, "refused", response, f"motion {response!r} has no learned model")
        try:
            self.engine.play(motion.played_model(), loop=False, name=response).result(COMMAND_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001 - EStopLatched (a race with the check above), faults
            return CommandOutcome(event, "refused", response, str(exc) or type(exc).__name__)
        return CommandOutcome(event, "play", response)


class LiveCopyScorer:
    """Copy me, live: the player's frames since the start of the motion, scored every ``every_s``.

    Parameters
    ----------
    reference : JointTrajectory
        What the robot performs (robot joint angles).
    profile : RobotProfile
        Retargets the player's angles (the capture path the recorder and trainer use).
    every_s : float
        Stream time between live scores.
    """

    def __init__(self, reference, profile, every_s: float = 0.5) -> None:
        self.reference = reference
        self.profile = profile
        self.every_s = float(every_s)
        self.frames: list[SkeletonFrame] = []
        self.live: CopyScore | None = None
        self._next = None

    def push(self, frame: SkeletonFrame) -> CopyScore | None:
        """Add a frame; return a new live score when one is due (else None)."""
        if self.frames and frame.time <= self.frames[-1].time:
            return None
        self.frames.append(frame)
        if self._next is None:
            self._next = frame.time + self.every_s
        if frame.time < self._next or len(self.frames) < 8:
            return None
        self._next = frame.time + self.every_s
        self.live = self._score(open_end=True)
        return self.live

    def final(self) -> CopyScore:
        """The score of the whole take against the whole motion."""
        return self._score(open_end=False)

    def _score(self, open_end: bool) -> CopyScore:
        from core.capture.pipeline import clip_to_robot
        from core.game.copy_me import CopyError

        tracked = [f for f in self.frames if f.valid.any()]
        if len(tracked) < 8:
            raise CopyError("fewer than 8 tracked frames of the player")
        take = clip_to_robot(clip_from_frames(tracked, source="copy-me take"), self.profile)
        return score_take(self.reference, take, open_end=open_end)


class GameRunner:
    """Drains a live source in its own thread and feeds each frame to a mode's ``push``.

    Parameters
    ----------
    source : SkeletonSource
        Opened; this runner is its only ``drain`` consumer.
    mode : object with ``push(frame)``
        :class:`CommandMode`, :class:`LiveCopyScorer`, or a spotter.
    on_result : callable, optional
        Called in the runner thread with what ``push`` returned when it is not empty/None.
    """

    def __init__(self, source, mode, on_result: Callable | None = None) -> None:
        self.source = source
        self.mode = mode
        self.on_result = on_result
        self.errors: list[str] = []
        self.frames = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def start(self) -> "GameRunner":
        self._thread = threading.Thread(target=self._run, name="game-runner", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()  # the loop waits at most 0.1 s for frames, then sees it
        if self._thread is not None:
            self._thread.join(timeout)

    def swap(self, mode) -> None:
        """Use another mode from the next frame on."""
        with self._lock:
            self.mode = mode

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        while not self._stop.is_set():
            if not self.source.wait(0.1):
                if self.source.finished:
                    return
                continue
            for item in self.source.drain():
                with self._lock:
                    mode = self.mode
                try:
                    result = mode.push(item.frame)
                except Exception as exc:  # noqa: BLE001 - one bad frame must not stop the game
                    self.errors.append(f"{type(exc).__name__}: {exc}")
                    continue
                self.frames += 1
                if result and self.on_result is not None:
                    self.on_result(result)


def wait_for(predicate: Callable[[], bool], timeout: float, poll_s: float = 0.05) -> bool:
    """Poll ``predicate`` until it holds or ``timeout`` passes (for callers without a Qt loop)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


__all__ = ["CommandMode", "CommandOutcome", "GameRunner", "LiveCopyScorer", "wait_for"]
