"""``python -m core bench bus``: the product's servo path, timed against the emulator.

Everything measured runs through the objects ``play`` uses, with its settings:
the sink ``play --sink dynamixel:PTY`` builds (:func:`core.cli.play.build_sink`,
a :class:`DynamixelSink` with the default timeouts and tick budget), the
:class:`~core.playback.engine.PlaybackEngine` at 100 Hz with its safety layer
and watchdog, a learned motion stepped by the real player, and the servos'
factory return delay (500 us). The only addition is a wrapper that notes the
time each ``write`` starts (for tick-to-bus). The emulator runs in a separate
process, as real servos run on their own hardware, at ``SCHED_FIFO`` where
allowed (real servos are never late because a compiler ran); timestamps are
CLOCK_MONOTONIC in both processes.

Measured, once with real-time priority for the engine (``realtime=True``, as
``play`` asks) and once without (``--no-realtime``):

- loop jitter (``|period - 10 ms|`` between tick starts), lateness, overruns:
  the engine's own :class:`~core.playback.loop.TickStats` over the whole run;
- tick-to-bus: a ``write`` starts -> last byte of its goal Sync Write at the emulator;
- emergency stop: ``engine.emergency_stop()`` called from this thread (as the
  app and the CLI do) while the motion plays -> last byte of the torque-off
  broadcast at the emulator, category 0, over ``--estop-trials`` stops. Every
  trial counts: a stop whose broadcast never arrives is reported as missed and
  fails the target.

Then ``python -m core estop --no-verify`` as a fresh process: process start ->
broadcast at the emulator (median of ``--cli-trials``), and one verified run;
and the MuJoCo preview frame rate.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

JITTER_TARGET_MS = 1.0
ESTOP_TARGET_MS = 10.0
CLI_TARGET_MS = 300.0
REPO = Path(__file__).resolve().parents[3]


def add_bus_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--protocol", type=int, choices=(1, 2), default=1,
                        help="1: bioloid profile, 18 x AX-12A (default); 2: xm430_arm, 6 x XM430")
    parser.add_argument("--rate", type=float, default=100.0, help="engine rate in Hz (default 100, as play)")
    parser.add_argument("--seconds", type=float, default=10.0, help="length of the jitter run (default 10)")
    parser.add_argument("--estop-trials", type=int, default=100, help="emergency stops to time (default 100)")
    parser.add_argument("--cli-trials", type=int, default=20, help="`core estop` process starts to time (default 20)")
    parser.add_argument("--realtime", choices=("both", "on", "off"), default="both",
                        help="engine with real-time priority, without, or both (default)")
    parser.add_argument("--no-preview", action="store_true", help="skip the MuJoCo preview frame rate")
    parser.add_argument("--json", metavar="PATH", default=None, help="also write the figures as JSON")


# --- the emulator in its own process -------------------------------------------------
def _emulator_child(conn, protocol: int, ids: list[int]) -> None:
    from core.io.dynamixel.emulator import ServoEmulator

    emu = ServoEmulator(protocol, ids, log_size=200_000, realtime=True).start()
    conn.send(emu.device_path)
    try:
        while True:
            cmd = conn.recv()
            if cmd == "packets":
                conn.send(list(emu.received))
                emu.received.clear()
            elif cmd == "torque":
                conn.send(emu.torque_states())
            elif cmd == "realtime":
                conn.send(emu.realtime_granted)
            else:
                break
    finally:
        emu.stop()


class EmulatorProcess:
    """A :class:`ServoEmulator` (factory return delay) in a child process; ``packets()`` takes its log."""

    def __init__(self, protocol: int, ids: list[int]):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_emulator_child, args=(child, protocol, ids), daemon=True,
                                 name="servo-emulator")
        self._proc.start()
        deadline = time.monotonic() + 30.0
        while not self._conn.poll(0.2):
            if not self._proc.is_alive() or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"the servo emulator process did not start (exit code {self._proc.exitcode})")
        self.device_path: str = self._conn.recv()

    def _ask(self, what: str):
        self._conn.send(what)
        return self._conn.recv()

    def packets(self) -> list:
        """Packets received since the last call (the log is cleared)."""
        return self._ask("packets")

    def torque_states(self) -> dict[int, bool]:
        return self._ask("torque")

    def realtime_granted(self) -> bool:
        return self._ask("realtime")

    def close(self) -> None:
        try:
            self._conn.send("stop")
        except (OSError, BrokenPipeError):
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.terminate()


class _WriteStamps:
    """The product's sink, unchanged, plus the time each ``write`` starts (tick-to-bus)."""

    def __init__(self, sink):
        self._sink = sink
        self.name = sink.name
        self.stamps: list[float] = []

    def write(self, targets_deg, t) -> None:
        self.stamps.append(time.monotonic())
        self._sink.write(targets_deg, t)

    def __getattr__(self, name):           # open, status, torque_off, emergency path ... as they are
        return getattr(self._sink, name)


def bench_motion(profile):
    """A learned motion on both arms (raise, wave, lower), stepped by the real MotionPlayer."""
    from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

    joints = []
    for k, name in enumerate(n for n in profile.joint_names if "shoulder" in n or "elbow" in n):
        lo, hi = profile.min_deg[profile.joint_names.index(name)], profile.max_deg[profile.joint_names.index(name)]
        goal = float(np.clip(30.0 + 5 * k, lo + 5, hi - 5))
        joints.append(JointModel(name, DiscretePart(0.0, [0.0, 1.5], [goal, goal * 0.5]),
                                 RhythmicPart([1.0], [0.3 * k], [0.0], [[12.0]])))
    return LearnedMotion(tuple(joints), omega=2 * np.pi * 0.8, duration=3.0, meta={"name": "bench wave"})


# --- measurements ----------------------------------------------------------------------
def _pct(values, q) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else float("nan")


def _trio(values_s) -> dict:
    v = np.asarray(values_s, dtype=float) * 1e3
    return {"p50": _pct(v, 50), "p99": _pct(v, 99), "max": float(v.max()) if v.size else float("nan"), "n": int(v.size)}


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


def _first_after(times: np.ndarray, t: float, before: float = float("inf")) -> float | None:
    k = int(np.searchsorted(times, t))
    return float(times[k]) if k < len(times) and times[k] < before else None


def engine_run(emu, profile, args, realtime: bool) -> dict:
    """One engine (play's objects and settings), one motion: jitter, tick-to-bus, e-stops."""
    from core.cli.play import build_sink
    from core.playback.commands import PlaybackError
    from core.playback.engine import PlaybackEngine
    from core.playback.safety import EStopLatched

    sink = _WriteStamps(build_sink(f"dynamixel:{emu.device_path},protocol={args.protocol}", profile))
    table = sink.bus.table
    goal_addr, torque_addr = table.reg("goal_position").address, table.reg("torque_enable").address
    engine = PlaybackEngine(profile, [sink], rate_hz=args.rate, estop_category=0, realtime=realtime)
    motion = bench_motion(profile)
    out: dict = {}
    emu.packets()                                     # start with an empty log
    engine.start()
    try:
        out["realtime"] = engine.state.realtime
        engine.play(motion, loop=True).result(10)
        time.sleep(args.seconds)
        out["latched_during_jitter_run"] = engine.state.estop_reason if engine.state.estop_latched else None
        stats = engine.final_stats()
        packets = emu.packets()
        goals = np.array(sorted(p.time for p in packets if _is_goal_sync_write(p, args.protocol, goal_addr)))
        stamps = list(sink.stamps)
        to_bus = [g - s for s in stamps if (g := _first_after(goals, s)) is not None and g - s < 1.0]
        out.update({
            "ticks": stats.ticks, "mean_rate_hz": stats.mean_rate_hz, "overruns": stats.overruns,
            "skipped": stats.skipped,
            "jitter_ms": {"p50": stats.jitter_p50_ms, "p99": stats.jitter_p99_ms, "max": stats.jitter_max_ms},
            "lateness_ms": {"p50": stats.lateness_p50_ms, "p99": stats.lateness_p99_ms},
            "tick_cost_ms": {"p50": stats.cost_p50_ms, "p99": stats.cost_p99_ms},
            "tick_to_bus_ms": _trio(to_bus),
            "status_reads": sink.bus.reads, "status_read_misses": sink.bus.read_misses,
            "faults": [str(f) for f in engine.state.fault_log],
        })
        # Emergency stops while the motion plays, called from this thread; every trial counts.
        # A stop the product latched by itself (the engine watchdog's emergency path when the
        # loop thread is starved, a lost status read...) is not a trial: it is counted with its
        # reason, the engine is re-armed as an operator would, and the trial is tried again.
        rng = random.Random(15)
        requests, engine_side, own_stops = [], [], []
        while len(requests) < args.estop_trials and len(own_stops) < args.estop_trials:
            try:
                if engine.state.estop_latched:
                    engine.rearm().result(10)
                engine.play(motion, loop=True).result(10)
            except (EStopLatched, PlaybackError):
                own_stops.append(engine.state.estop_reason or "latched")
                continue
            time.sleep(0.15 + 0.2 * rng.random())
            if engine.state.estop_latched:
                own_stops.append(engine.state.estop_reason or "latched")
                continue
            t_req = time.monotonic()
            engine.emergency_stop("bench").result(10)
            requests.append(t_req)
            engine_side.append(engine.state.counters["estop_latency_s"])
        time.sleep(0.2)
        offs = np.array(sorted(p.time for p in emu.packets() if _is_torque_off_broadcast(p, args.protocol, torque_addr)))
        lat, missed = [], 0
        for i, r in enumerate(requests):
            nxt = requests[i + 1] if i + 1 < len(requests) else float("inf")
            t_off = _first_after(offs, r, nxt)
            if t_off is None:
                missed += 1
            else:
                lat.append(t_off - r)
        out["estop_ms"] = _trio(lat) | {"trials": len(requests), "missed": missed}
        out["stops_latched_by_the_product"] = len(own_stops)
        out["stop_reasons_by_the_product"] = sorted(set(own_stops))[:5]
        out["estop_engine_ms"] = _trio([x for x in engine_side if x is not None])
        out["faults_during_estops"] = sorted({f.kind for f in engine.state.fault_log})
    finally:
        engine.shutdown()
    out["servos_torque_off_after"] = sum(1 for on in emu.torque_states().values() if not on)
    return out


def estop_cli_trials(emu, args, profile) -> dict:
    """``python -m core estop`` as a fresh process: start -> broadcast at the emulator; one verified run."""
    from core.io.dynamixel.control_tables import table_for_protocol

    torque_addr = table_for_protocol(args.protocol).reg("torque_enable").address
    robot = "bioloid" if args.protocol == 1 else "xm430_arm"
    base = [sys.executable, "-m", "core", "estop", "--port", emu.device_path, "--robot", robot]
    emu.packets()
    starts = []
    for _ in range(args.cli_trials):
        t0 = time.monotonic()
        subprocess.run(base + ["--no-verify"], cwd=REPO, capture_output=True, timeout=60)
        starts.append(t0)
        time.sleep(0.05)
    offs = np.array(sorted(p.time for p in emu.packets() if _is_torque_off_broadcast(p, args.protocol, torque_addr)))
    lat = [t - s for s in starts if (t := _first_after(offs, s)) is not None]
    t0 = time.monotonic()
    verified = subprocess.run(base, cwd=REPO, capture_output=True, text=True, timeout=60)
    return {"start_to_broadcast_ms": _trio(lat) | {"trials": len(starts), "missed": len(starts) - len(lat)},
            "verified_run_s": time.monotonic() - t0, "verified_rc": verified.returncode,
            "verified_last_line": (verified.stdout.strip().splitlines() or [""])[-1]}


def _preview_fps() -> dict | str:
    try:
        from core.io import mujoco_preview
    except Exception as exc:  # a missing or broken preview must not hide the bus figures
        return f"skipped: core.io.mujoco_preview is not available ({exc!r})"
    try:
        return mujoco_preview.measure_preview_fps(width=320, height=240, seconds=3.0)
    except Exception as exc:
        return f"failed: {exc!r}"


def run_bus_bench(args: argparse.Namespace) -> int:
    from core.robot import load_profile

    profile = load_profile("bioloid" if args.protocol == 1 else "xm430_arm")
    modes = {"both": [True, False], "on": [True], "off": [False]}[args.realtime]
    emu = EmulatorProcess(args.protocol, list(profile.servo_ids))
    figures: dict = {"protocol": args.protocol, "robot": profile.name, "servos": len(profile.servo_ids),
                     "rate_hz": args.rate, "seconds": args.seconds,
                     "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                     "load_average": list(np_round(load_avg()))}
    try:
        figures["emulator_realtime"] = emu.realtime_granted()
        for rt in modes:
            figures["with_realtime" if rt else "without_realtime"] = engine_run(emu, profile, args, rt)
        figures["estop_cli"] = estop_cli_trials(emu, args, profile)
    finally:
        emu.close()
    if not args.no_preview:
        figures["preview"] = _preview_fps()
    figures["load_average_after"] = list(np_round(load_avg()))
    _print(figures)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(figures, f, indent=2, default=float)
    return 0


def load_avg() -> tuple[float, float, float]:
    import os

    try:
        return os.getloadavg()
    except OSError:
        return (float("nan"),) * 3


def np_round(values, digits: int = 2):
    return [round(float(v), digits) for v in values]


def _print(f: dict) -> None:
    def trio(d, unit="ms"):
        return " / ".join(f"{d[k]:.3f}" for k in ("p50", "p99", "max") if k in d) + f" {unit} (p50/p99/max)"

    ok = lambda cond: "PASS" if cond else "FAIL"  # noqa: E731
    print(f"bus bench ({f['date_utc']}, load average {f['load_average']}): protocol {f['protocol']}, "
          f"{f['robot']} ({f['servos']} servos), factory return delay, emulator in its own process "
          f"(SCHED_FIFO: {'yes' if f['emulator_realtime'] else 'no'}); play's sink and engine at {f['rate_hz']:g} Hz")
    for key, label in (("with_realtime", "engine WITH real-time priority"),
                       ("without_realtime", "engine WITHOUT real-time priority")):
        r = f.get(key)
        if r is None:
            continue
        e = r["estop_ms"]
        print(f"  {label} (scheduling: {r['realtime']}):")
        print(f"    {r['ticks']} ticks at {r['mean_rate_hz']:.2f} Hz, loop jitter {trio(r['jitter_ms'])}, "
              f"{r['overruns']} overruns ({r['skipped']} ticks skipped), tick cost {r['tick_cost_ms']['p50']:.2f} / "
              f"{r['tick_cost_ms']['p99']:.2f} ms (p50/p99)")
        print(f"    tick -> last goal Sync Write byte: {trio(r['tick_to_bus_ms'])}; status reads missed "
              f"{r['status_read_misses']} of {r['status_reads']}")
        print(f"    e-stop -> last torque-off byte (category 0), {e['trials']} trials, {e['missed']} missed: "
              f"{trio(e)}; call -> torque_off() returned: {trio(r['estop_engine_ms'])}")
        print(f"    servos torqued off at the end: {r['servos_torque_off_after']} of {f['servos']}")
        if r.get("latched_during_jitter_run") or r.get("stops_latched_by_the_product"):
            print(f"    stops the product latched by itself: {r.get('stops_latched_by_the_product', 0)} between "
                  f"trials (re-armed, not counted as trials), during the jitter run: "
                  f"{r.get('latched_during_jitter_run') or 'none'}; reasons: "
                  f"{'; '.join(r.get('stop_reasons_by_the_product', [])) or '-'}")
        if key == "with_realtime":
            print(f"    targets: jitter p99 <= {JITTER_TARGET_MS:g} ms: {ok(r['jitter_ms']['p99'] <= JITTER_TARGET_MS)}; "
                  f"e-stop max <= {ESTOP_TARGET_MS:g} ms over all trials: "
                  f"{ok(e['missed'] == 0 and e['max'] <= ESTOP_TARGET_MS)}")
    c = f.get("estop_cli")
    if c:
        s = c["start_to_broadcast_ms"]
        print(f"  `core estop` process start -> broadcast at the emulator, {s['trials']} runs ({s['missed']} missed): "
              f"{trio(s)}; median <= {CLI_TARGET_MS:g} ms: {ok(s['missed'] == 0 and s['p50'] <= CLI_TARGET_MS)}")
        print(f"  `core estop` with read-back: {c['verified_run_s'] * 1e3:.0f} ms to exit {c['verified_rc']} "
              f"({c['verified_last_line']})")
    prev = f.get("preview")
    if isinstance(prev, dict):
        print(f"  MuJoCo preview 320x240: {prev['fps']:.1f} fps"
              + (f" (render p50 {prev['render_ms_p50']:.1f} ms)" if "render_ms_p50" in prev else ""))
    elif prev is not None:
        print(f"  MuJoCo preview: {prev}")
    print(f"  load average after: {f['load_average_after']}")
