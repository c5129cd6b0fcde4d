"""Commands to the playback engine: queued from any thread, executed by the engine thread.

Each public method returns a :class:`concurrent.futures.Future` that resolves
once the engine thread has carried the command out (its state snapshot is
already updated then), or raises what the command raised (e.g.
:class:`~core.playback.safety.EStopLatched`, :class:`~core.playback.safety.RearmRefused`).
"""

from __future__ import annotations

import queue
import time
from concurrent.futures import Future
from typing import Any, Callable

import numpy as np

from core.errors import UPGError
from core.playback.safety import EStopLatched
from core.playback.state import Mode
from core.playback.targets import (CriticallyDampedBlend, HoldTargets, LiveTargets, MirrorTargets,
                                   PlayerTargets, TargetSource)
from core.playback.watchdog import SourceOverrun


class PlaybackError(UPGError):
    """The engine could not start (a sink failed to open) or a command was invalid."""


class EngineCommands:
    """The command half of :class:`~core.playback.engine.PlaybackEngine` (a mixin).

    Uses the engine's ``_commands`` queue, ``_loop``, ``safety``, ``profile``,
    source/mode fields and ``_publish``.
    """

    def _submit(self, fn: Callable[[], Any], urgent: bool = False) -> Future:
        fut: Future = Future()
        self._commands.put((fn, fut))
        if urgent or self._loop.running:
            self._loop.wake()
        return fut

    def play(self, motion: Any, loop: bool = True, name: str | None = None) -> Future:
        """Play a learned motion (or a ready player) looping or once, handing over smoothly.

        A new player is built here, in the caller's thread (building a large
        motion must not stall the loop); the engine thread only switches to it.
        """
        player = None
        if not hasattr(motion, "step"):
            unknown = [j for j in getattr(motion, "joint_names", ()) if j not in self.profile.joint_names]
            if not unknown:
                try:
                    player = self._player_factory(motion, self.profile, loop)
                except Exception as exc:  # noqa: BLE001 - reported through the future, as before
                    fut: Future = Future()
                    fut.set_exception(exc if isinstance(exc, UPGError) else PlaybackError(
                        f"cannot play {getattr(motion, 'meta', {}).get('name', 'the motion')!r}: "
                        f"{type(exc).__name__}: {exc}"))
                    return fut
        return self._submit(lambda: self._do_play(motion, loop, name, player))

    def mirror(self, live: LiveTargets) -> Future:
        """Follow live targets from ``live`` (the watchdog guards their freshness)."""
        if live.n_joints != len(self.profile.joints):
            raise PlaybackError(f"live targets have {live.n_joints} joints, the robot has {len(self.profile.joints)}")
        return self._submit(lambda: self._do_mirror(live))

    def hold(self) -> Future:
        """Hold the pose commanded now."""
        return self._submit(self._do_hold)

    def stop(self) -> Future:
        """Ease to the rest pose, then hold it."""
        return self._submit(self._do_stop)

    def emergency_stop(self, reason: str = "user") -> Future:
        """Latch the emergency stop; the engine thread acts on it at once (wakes from its wait)."""
        called = time.perf_counter()
        # The watchdog reads this: a stop the engine thread has not carried out within two
        # ticks is carried out past it (EngineWatchdog.check).
        if getattr(self, "_estop_pending", None) is None:
            self._estop_pending = (called, reason)
        return self._submit(lambda: self._do_estop(reason, called), urgent=True)

    def rearm(self) -> Future:
        """Clear the e-stop if no fatal fault is active; the future raises RearmRefused otherwise."""
        return self._submit(self._do_rearm)

    def hold_loop(self, on: bool = True) -> Future:
        """Sustain: hold the playing motion's loop when it is reached (``on``), or let it finish.

        The player keeps the loop as a limit cycle (goals held, oscillators at
        the loop's amplitude) for as long as it is held (:class:`core.upg.player.MotionPlayer`).
        The setting carries over to motions played later.
        """
        return self._submit(lambda: self._do_hold_loop(bool(on)))

    def finish(self) -> Future:
        """Let the playing motion finish: end the loop at its demonstrated phase, play the outro, then hold."""
        return self._submit(self._do_finish)

    def rename_playing(self, old: str, new: str) -> Future:
        """The motion playing as ``old`` is called ``new`` from now on (a library rename); nothing moves.

        Allowed while the stop is latched: it is a label, not a command to the robot.
        """
        return self._submit(lambda: self._do_rename(str(old), str(new)))

    def _do_rename(self, old: str, new: str) -> None:
        if isinstance(self._source, PlayerTargets) and self._source.name == old:
            self._source.name = new

    def set_amplitude(self, k: float) -> Future:
        return self._submit(lambda: self._modulate("amplitude", float(k)))

    def set_tempo(self, k: float) -> Future:
        return self._submit(lambda: self._modulate("tempo", float(k)))

    def set_offset(self, deg: float | np.ndarray) -> Future:
        value = float(deg) if np.ndim(deg) == 0 else np.array(deg, dtype=np.float64)
        return self._submit(lambda: self._modulate("offset", value))

    # --- command bodies (engine thread) --------------------------------------------
    def _drain(self) -> None:
        while True:
            try:
                fn, fut = self._commands.get_nowait()
            except queue.Empty:
                break
            if not fut.set_running_or_notify_cancel():
                continue
            self._loop.beat()          # each command is a unit of work for the watchdog
            try:
                result = fn()
            except Exception as exc:  # noqa: BLE001 - the caller gets it through the future
                self._publish()
                fut.set_exception(exc)
            else:
                # Publish before resolving, so a caller that waited on the future reads its effect.
                self._publish()
                fut.set_result(result)

    def _check_armed(self, what: str) -> None:
        if self.safety.latched:
            raise EStopLatched(f"cannot {what}: emergency stop latched ({self.safety.reason}); re-arm first")

    def _switch(self, source: TargetSource, mode: str, blend: bool = True) -> None:
        self._retire(source)
        self._source = source
        self._mode = mode
        self._blend = CriticallyDampedBlend(self.safety.commanded, self.blend_s) if blend else None

    def _do_play(self, motion: Any, loop: bool, name: str | None, built: Any = None) -> None:
        self._check_armed("play")
        unknown = [j for j in getattr(motion, "joint_names", ()) if j not in self.profile.joint_names]
        if unknown and not hasattr(motion, "step"):
            raise PlaybackError(f"motion joints {', '.join(unknown)} are not joints of robot {self.profile.name!r}")
        label = name or (getattr(motion, "meta", {}) or {}).get("name") or type(motion).__name__
        current = self._source.player if isinstance(self._source, PlayerTargets) else None
        if current is not None and not hasattr(motion, "step") and hasattr(current, "set_motion") \
                and loop == self._loop_motion:
            # Same kind of source: the player's own transition (a goal change of the
            # discrete part, oscillators fading over) carries the pose on without a jump.
            # Bounded like a source step: a half-made switch is dropped for a hold.
            budget = self.watchdog_config.command_cpu_s if self.watchdog_config is not None else float("inf")
            try:
                self.guards.run(current.set_motion, budget, "motion switch", motion)
            except SourceOverrun:
                self._source_overrun("switching to the new motion", self._t)
                raise PlaybackError(f"switching to {label!r} took more than {budget * 1e3:.0f} ms of CPU in the "
                                    "engine thread (a motion with too many knots?); holding the pose") from None
            if getattr(self, "_hold_loop", False) and hasattr(current, "hold_loop"):
                current.hold_loop(True)
            self._source.name = label
            self._mode = Mode.PLAY
            return
        player = motion if hasattr(motion, "step") else (
            built if built is not None else self._player_factory(motion, self.profile, loop))
        self._apply_modulation(player)
        if getattr(self, "_hold_loop", False) and hasattr(player, "hold_loop"):
            player.hold_loop(True)
        self._loop_motion = loop
        self._switch(PlayerTargets(player, label), Mode.PLAY)

    def _do_hold_loop(self, on: bool) -> None:
        self._hold_loop = on
        player = self._source.player if isinstance(self._source, PlayerTargets) else None
        if player is not None and hasattr(player, "hold_loop"):
            player.hold_loop(on)

    def _do_finish(self) -> None:
        self._hold_loop = False
        player = self._source.player if isinstance(self._source, PlayerTargets) else None
        if player is not None and hasattr(player, "finish"):
            player.finish()

    def _do_mirror(self, live: LiveTargets) -> None:
        self._check_armed("mirror")
        self._mirror_since = self._clock()
        self._switch(MirrorTargets(live), Mode.MIRROR)

    def _do_hold(self) -> None:
        if self.safety.latched:
            return
        self._switch(HoldTargets(self.safety.commanded), Mode.HOLD, blend=False)

    def _do_stop(self) -> None:
        self._check_armed("stop")
        self._switch(HoldTargets(self.safety.rest), Mode.STOPPING)

    def _do_estop(self, reason: str, called: float) -> None:
        self._estop_pending = None
        self.safety.emergency_stop(reason, self._t)
        self._estop_latency_s = time.perf_counter() - called
        self._enter_estop()
        self._publish()

    def _do_rearm(self) -> None:
        self.safety.rearm()          # raises RearmRefused
        self._switch(HoldTargets(self.safety.commanded), Mode.HOLD, blend=False)
        self._publish()

    def _enter_estop(self) -> None:
        self._mode = Mode.ESTOP
        self._retire(None)
        self._source = HoldTargets(np.full(len(self.profile.joints), np.nan))
        self._blend = None

    def _retire(self, new: TargetSource | None) -> None:
        """The current source is being replaced by ``new``: a player with ``release()`` is told so
        (a soundtrack stops its sound). Must not block; an error is counted, never raised."""
        old = getattr(self._source, "player", None)
        release = getattr(old, "release", None)
        if release is None or old is getattr(new, "player", None):
            return
        try:
            release()
        except Exception:  # noqa: BLE001 - a player's cleanup must not stop a switch or an e-stop
            self._source_errors += 1

    def _modulate(self, what: str, value: Any) -> None:
        if not np.all(np.isfinite(value)) or (what == "tempo" and value <= 0) or (what == "amplitude" and value < 0):
            raise PlaybackError(f"invalid {what} {value!r}: tempo must be > 0, amplitude >= 0, all finite")
        if np.ndim(value) > 0 and np.shape(value) != (len(self.profile.joints),):
            raise PlaybackError(f"offset must be a scalar or one value per joint ({len(self.profile.joints)}), "
                                f"got shape {np.shape(value)}")
        if isinstance(self._source, PlayerTargets):
            self._apply_modulation(self._source.player, only=what, value=value)   # may raise: not stored
        setattr(self, f"_{what}", value)

    def _apply_modulation(self, player: Any, only: str | None = None, value: Any = None) -> None:
        for what in ("amplitude", "tempo", "offset"):
            setter = getattr(player, f"set_{what}", None)
            if setter is None or only not in (None, what):
                continue
            setter(getattr(self, f"_{what}") if only is None else value)

