"""``python -m core bench bus``: servo-bus timing against the emulator.

Measures, with the real ``dynamixel_sdk`` talking to :class:`ServoEmulator`
over a pty (the emulator runs in a separate process by default, like real
servos on their own hardware; timestamps are CLOCK_MONOTONIC in both):

- tick-to-bus latency: targets computed -> last byte of that tick's Sync
  Write received by the emulator;
- loop period jitter at 100 Hz with absolute deadlines (``t_next += period``),
  each tick doing a full :meth:`DynamixelSink.write` (Sync Write + status read);
- emergency-stop latency: a stop requested from another thread -> last byte
  of the torque-off broadcast on the wire (the loop waits on an Event, not a
  plain sleep, so a request wakes it at once);
- the MuJoCo preview frame rate at 320x240, if ``core.io.mujoco_preview`` exists.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import random
import sys
import threading
import time

import numpy as np

JITTER_TARGET_MS = 1.0
ESTOP_TARGET_MS = 10.0


def add_bus_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--protocol", type=int, choices=(1, 2), default=1,
                        help="1: bioloid profile, 18 x AX-12A (default); 2: xm430_arm, 6 x XM430")
    parser.add_argument("--rate", type=float, default=100.0, help="loop rate in Hz (default 100)")
    parser.add_argument("--seconds", type=float, default=10.0, help="length of the jitter run (default 10)")
    parser.add_argument("--estop-trials", type=int, default=40, help="emergency stops to time (default 40)")
    parser.add_argument("--return-delay-us", type=float, default=None,
                        help="servo return delay (default: factory 500 us)")
    parser.add_argument("--in-process", action="store_true",
                        help="run the emulator as a thread of this process (shares the GIL)")
    parser.add_argument("--no-realtime", action="store_true",
                        help="do not ask for SCHED_FIFO priority for the loop thread and the emulator")
    parser.add_argument("--no-preview", action="store_true", help="skip the MuJoCo preview frame rate")
    parser.add_argument("--json", metavar="PATH", default=None, help="also write the figures as JSON")


def request_realtime_priority(priority: int = 10) -> bool:
    """Put the calling thread in SCHED_FIFO at ``priority``; False where not permitted.

    A real-time loop thread (the playback engine's) keeps its deadlines on a
    loaded machine only with such a priority; Linux needs root or
    CAP_SYS_NICE (or an rtprio limit in /etc/security/limits.conf).
    """
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


# --- the emulator in its own process -------------------------------------------------
def _emulator_child(conn, protocol: int, ids: list[int], return_delay_us: float | None,
                    realtime: bool) -> None:
    from core.io.dynamixel.emulator import ServoEmulator

    emu = ServoEmulator(protocol, ids, return_delay_us=return_delay_us, log_size=100_000,
                        realtime=realtime).start()
    conn.send(emu.device_path)
    try:
        while True:
            cmd = conn.recv()
            if cmd == "packets":
                conn.send(list(emu.received))
            elif cmd == "torque":
                conn.send(emu.torque_states())
            elif cmd == "realtime":
                conn.send(emu.realtime_granted)
            else:
                break
    finally:
        emu.stop()


class EmulatorProcess:
    """A :class:`ServoEmulator` in a child process; ``packets()`` fetches its traffic log."""

    def __init__(self, protocol: int, ids: list[int], return_delay_us: float | None = None,
                 realtime: bool = False):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_emulator_child, args=(child, protocol, ids, return_delay_us, realtime),
                                 daemon=True, name="servo-emulator")
        self._proc.start()
        deadline = time.monotonic() + 30.0
        while not self._conn.poll(0.2):
            if not self._proc.is_alive() or time.monotonic() > deadline:
                self.close()
                raise RuntimeError("the servo emulator process did not start "
                                   f"(exit code {self._proc.exitcode})")
        self.device_path: str = self._conn.recv()

    def packets(self) -> list:
        self._conn.send("packets")
        return self._conn.recv()

    def torque_states(self) -> dict[int, bool]:
        self._conn.send("torque")
        return self._conn.recv()

    def realtime_granted(self) -> bool:
        self._conn.send("realtime")
        return self._conn.recv()

    def close(self) -> None:
        try:
            self._conn.send("stop")
        except (OSError, BrokenPipeError):
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.terminate()


class _InProcessEmulator:
    def __init__(self, protocol: int, ids: list[int], return_delay_us: float | None = None,
                 realtime: bool = False):
        from core.io.dynamixel.emulator import ServoEmulator

        self._emu = ServoEmulator(protocol, ids, return_delay_us=return_delay_us, log_size=100_000,
                                  realtime=realtime).start()
        self.device_path = self._emu.device_path

    def packets(self) -> list:
        return list(self._emu.received)

    def torque_states(self) -> dict[int, bool]:
        return self._emu.torque_states()

    def realtime_granted(self) -> bool:
        return self._emu.realtime_granted

    def close(self) -> None:
        self._emu.stop()


# --- measurements ----------------------------------------------------------------------
def _wave(profile, t: float) -> np.ndarray:
    """A smooth all-joint motion inside the limits, shape (n_joints,)."""
    lo, hi = profile.min_deg, profile.max_deg
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    phase = np.arange(len(lo)) * 0.7
    return mid + 0.4 * half * np.sin(2 * np.pi * 0.5 * t + phase)


def _pct(values, q) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else float("nan")


def _is_goal_sync_write(pkt, protocol: int, goal_address: int) -> bool:
    if pkt.instruction != 0x83 or not pkt.valid:
        return False
    addr = pkt.params[0] if protocol == 1 else pkt.params[0] | (pkt.params[1] << 8)
    return addr == goal_address


def _is_torque_off_broadcast(pkt, protocol: int, torque_address: int) -> bool:
    if pkt.servo_id != 0xFE or pkt.instruction != 0x03 or not pkt.valid:
        return False
    p = pkt.params
    if protocol == 1:
        return len(p) == 2 and p[0] == torque_address and p[1] == 0
    return len(p) == 3 and (p[0] | (p[1] << 8)) == torque_address and p[2] == 0


def _run_loop(sink, profile, rate: float, seconds: float, stop_request: threading.Event | None = None,
              on_stop=None, realtime: bool = False) -> dict:
    """The engine-like loop: absolute deadlines, one sink.write per tick."""
    granted = request_realtime_priority() if realtime else False
    period = 1.0 / rate
    wait = stop_request.wait if stop_request is not None else None
    lateness, wakes, target_times, write_s = [], [], [], []
    t_start = time.monotonic()
    t_next = t_start + period
    overruns = 0
    while True:
        remaining = t_next - time.monotonic()
        if remaining > 0:
            if wait is not None:
                if wait(remaining):
                    on_stop()
                    continue
            else:
                time.sleep(remaining)
        now = time.monotonic()
        if now - t_start >= seconds:
            break
        lateness.append(now - t_next)
        wakes.append(now)
        t = now - t_start
        targets = _wave(profile, t)
        t_targets = time.monotonic()
        target_times.append(t_targets)
        sink.write(targets, t)
        write_s.append(time.monotonic() - t_targets)
        t_next += period
        if time.monotonic() > t_next + period:      # more than a tick behind: resynchronise
            overruns += 1
            t_next = time.monotonic() + period
    periods = np.diff(wakes)
    return {"lateness_s": lateness, "period_error_s": np.abs(periods - period).tolist(),
            "mean_period_s": float(np.mean(periods)) if len(periods) else float("nan"),
            "target_times": target_times, "write_s": write_s, "overruns": overruns,
            "realtime": granted}


def _estop_trials(sink, profile, rate: float, trials: int, realtime: bool) -> tuple[list[float], list[float]]:
    """Stop requests from this thread while a loop thread plays; returns (request times, direct-call times)."""
    request = threading.Event()
    request_times: list[float] = []
    done = threading.Event()
    state = {"stops": 0}

    def on_stop():
        sink.torque_off()
        request.clear()
        state["stops"] += 1
        done.set()
        sink.re_enable_torque()

    result: dict = {}

    def loop():
        result.update(_run_loop(sink, profile, rate, trials * 0.25 + 1.0, request, on_stop, realtime))

    sink.bus.release()
    th = threading.Thread(target=loop, name="bench-engine")
    th.start()
    rng = random.Random(6)
    time.sleep(0.3)
    for _ in range(trials):
        time.sleep(0.12 + rng.random() * 0.1)
        done.clear()
        request_times.append(time.monotonic())
        request.set()
        if not done.wait(1.0):
            break
    th.join()
    sink.bus.release()
    return request_times, result.get("write_s", [])


def _preview_fps() -> dict | str:
    try:
        from core.io import mujoco_preview
    except ModuleNotFoundError as exc:
        return f"skipped: core.io.mujoco_preview is not available ({exc})"
    except Exception as exc:  # a broken preview must not hide the bus figures
        return f"skipped: core.io.mujoco_preview failed to import ({exc!r})"
    try:
        if hasattr(mujoco_preview, "measure_preview_fps"):
            return mujoco_preview.measure_preview_fps(width=320, height=240, seconds=3.0)
        preview = mujoco_preview.MujocoPreview()
        preview.render()
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < 3.0:
            preview.render()
            n += 1
        preview.close()
        return {"fps": n / (time.perf_counter() - start), "frames": n}
    except Exception as exc:
        return f"failed: {exc!r}"


def run_bus_bench(args: argparse.Namespace) -> int:
    from core.io.dynamixel.bus import ServoBus
    from core.io.dynamixel.sink import DynamixelSink
    from core.robot import load_profile

    sys.setswitchinterval(0.0005)     # platform-notes: a 5 ms GIL slice wrecks a 100 Hz loop
    profile = load_profile("bioloid" if args.protocol == 1 else "xm430_arm")
    ids = list(profile.servo_ids)
    emu_cls = _InProcessEmulator if args.in_process else EmulatorProcess
    realtime = not args.no_realtime
    emu = emu_cls(args.protocol, ids, args.return_delay_us, realtime)
    figures: dict = {"protocol": args.protocol, "robot": profile.name, "servos": len(ids),
                     "rate_hz": args.rate, "seconds": args.seconds,
                     "emulator": "thread of this process" if args.in_process else "separate process"}
    try:
        # A missed status read is counted, not fatal: on a loaded machine the
        # emulator may answer late, and the figures are what matters here.
        sink = DynamixelSink(emu.device_path, profile, silent_after=10**9)
        sink.open()
        table = sink.bus.table
        goal_addr, torque_addr = table.reg("goal_position").address, table.reg("torque_enable").address
        t_phase = time.monotonic()
        loop: dict = {}
        th = threading.Thread(target=lambda: loop.update(_run_loop(sink, profile, args.rate, args.seconds,
                                                                  realtime=realtime)), name="bench-engine")
        th.start()
        th.join()
        figures["realtime_priority"] = loop["realtime"]
        figures["emulator_realtime_priority"] = emu.realtime_granted()
        packets = [p for p in emu.packets() if p.time > t_phase]
        writes = [p.time for p in packets if _is_goal_sync_write(p, args.protocol, goal_addr)]
        n = min(len(writes), len(loop["target_times"]))
        tick_to_bus = [w - t for w, t in zip(writes[:n], loop["target_times"][:n])]
        reads = sum(1 for p in packets if p.instruction in (0x02, 0x82))
        figures.update({
            "ticks": len(loop["target_times"]), "sync_writes_seen": len(writes),
            "tick_to_bus_ms": {"p50": _pct(tick_to_bus, 50) * 1e3, "p99": _pct(tick_to_bus, 99) * 1e3,
                               "max": max(tick_to_bus, default=float("nan")) * 1e3},
            "period_ms_mean": loop["mean_period_s"] * 1e3,
            "period_jitter_ms": {"p50": _pct(loop["period_error_s"], 50) * 1e3,
                                 "p99": _pct(loop["period_error_s"], 99) * 1e3,
                                 "max": max(loop["period_error_s"], default=float("nan")) * 1e3},
            "wake_lateness_ms": {"p50": _pct(loop["lateness_s"], 50) * 1e3,
                                 "p99": _pct(loop["lateness_s"], 99) * 1e3},
            "write_ms": {"p50": _pct(loop["write_s"], 50) * 1e3, "p99": _pct(loop["write_s"], 99) * 1e3},
            "status_reads_per_s": reads / max(args.seconds, 1e-9), "overruns": loop["overruns"],
            "status_reads": sink.bus.reads, "status_read_misses": sink.bus.read_misses,
        })
        # Emergency stop during playback, requested from another thread.
        t_phase = time.monotonic()
        requests, _ = _estop_trials(sink, profile, args.rate, args.estop_trials, realtime)
        packets = [p for p in emu.packets() if p.time > t_phase]
        offs = [p.time for p in packets if _is_torque_off_broadcast(p, args.protocol, torque_addr)]
        estop = []
        for r in requests:
            later = [t for t in offs if t >= r]
            if later:
                estop.append(later[0] - r)
        figures["estop_ms"] = {"p50": _pct(estop, 50) * 1e3, "p99": _pct(estop, 99) * 1e3,
                               "max": max(estop, default=float("nan")) * 1e3, "trials": len(estop)}
        sink.close()
        # Broadcast plus read-back of every servo (what `python -m core estop` does).
        bus = ServoBus(emu.device_path, profile, latency_ms=20.0)    # as `estop` does
        bus.open()
        verify = []
        for _ in range(5):
            t0 = time.monotonic()
            report = bus.torque_off_all(verify=True)
            verify.append(time.monotonic() - t0)
        bus.close()
        figures["estop_verified_ms_p50"] = _pct(verify, 50) * 1e3
        figures["estop_verified_all_off"] = all(v == "off" for v in report.values())
        figures["servos_torque_off"] = sum(1 for on in emu.torque_states().values() if not on)
    finally:
        emu.close()
    if not args.no_preview:
        figures["preview"] = _preview_fps()
    _print(figures)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(figures, f, indent=2, default=float)
    return 0


def _print(f: dict) -> None:
    def trio(d, unit="ms"):
        return " ".join(f"{k} {v:.3f}" for k, v in d.items() if k in ("p50", "p99", "max")) + f" {unit}"

    ok = lambda cond: "PASS" if cond else "FAIL"  # noqa: E731
    print(f"bus bench: protocol {f['protocol']}, {f['robot']} ({f['servos']} servos), emulator in a "
          f"{f['emulator']}, {f['rate_hz']:g} Hz for {f['seconds']:g} s ({f['ticks']} ticks)")
    yes = lambda b: "yes" if b else "no (normal priority)"  # noqa: E731
    print(f"  SCHED_FIFO: loop thread {yes(f['realtime_priority'])}, "
          f"emulator thread {yes(f['emulator_realtime_priority'])}")
    print(f"  tick-to-bus latency (targets -> last Sync Write byte): {trio(f['tick_to_bus_ms'])}")
    print(f"  loop period: mean {f['period_ms_mean']:.4f} ms, jitter {trio(f['period_jitter_ms'])}, "
          f"wake-up lateness {trio(f['wake_lateness_ms'])}, overruns {f['overruns']}")
    print(f"  sink.write (Sync Write + status read): {trio(f['write_ms'])}; "
          f"status reads {f['status_reads_per_s']:.0f}/s "
          f"({f['status_read_misses']} of {f['status_reads']} unanswered within the timeout)")
    print(f"  emergency stop (request from another thread -> last torque-off byte): "
          f"{trio(f['estop_ms'])} over {f['estop_ms']['trials']} stops")
    print(f"  torque off + read-back of all {f['servos']} servos: {f['estop_verified_ms_p50']:.2f} ms "
          f"(all off: {f['estop_verified_all_off']}; emulator reports {f['servos_torque_off']} off)")
    prev = f.get("preview")
    if isinstance(prev, dict):
        print(f"  MuJoCo preview 320x240: {prev['fps']:.1f} fps"
              + (f" (render p50 {prev['render_ms_p50']:.1f} ms)" if "render_ms_p50" in prev else ""))
    elif prev is not None:
        print(f"  MuJoCo preview: {prev}")
    print(f"  targets: p99 jitter <= {JITTER_TARGET_MS:g} ms: {ok(f['period_jitter_ms']['p99'] <= JITTER_TARGET_MS)}; "
          f"e-stop <= {ESTOP_TARGET_MS:g} ms: {ok(f['estop_ms']['max'] <= ESTOP_TARGET_MS)}"
          + (f"; preview >= 30 fps: {ok(prev['fps'] >= 30)}" if isinstance(prev, dict) else ""))
