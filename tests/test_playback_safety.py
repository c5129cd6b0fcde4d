"""The safety layer, driven tick by tick (no thread): limits, velocity, NaN, latch, watchdog, faults."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.playback.safety import RearmRefused, SafetyConfig, SafetyLayer
from core.playback.sink import Alarm
from core.robot import load_profile
from tests.test_playback_sinks import RecordingSink

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
DT = 0.01
MAX_STEP = PROFILE.max_speed_dps * DT
EPS = 1e-9


def make(category: int = 1, measured: np.ndarray | None = None, n_sinks: int = 1, **cfg):
    sinks = [RecordingSink(f"s{i}", N, measured=measured) for i in range(n_sinks)]
    for s in sinks:
        s.open()
    layer = SafetyLayer(PROFILE, sinks, DT, SafetyConfig(estop_category=category, **cfg))
    layer.begin(0.0)
    return layer, sinks


values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-400, max_value=400),
)
commands = st.lists(st.lists(values, min_size=N, max_size=N), min_size=1, max_size=60)


@settings(max_examples=150, deadline=None)
@given(commands=commands, start=st.lists(st.floats(-300, 300), min_size=N, max_size=N))
def test_random_commands_stay_in_limits_and_velocity_and_never_nan(commands, start):
    layer, (sink,) = make(measured=np.array(start))
    prev = layer.commanded.copy()
    # Motion starts where the robot is, also outside its limits (never a jump onto a limit)...
    assert np.array_equal(prev, np.array(start))
    outside = lambda pose: np.maximum(PROFILE.min_deg - pose, pose - PROFILE.max_deg).clip(0)  # noqa: E731
    for k, cmd in enumerate(commands):
        out = layer.tick(np.array(cmd), k * DT)
        assert np.all(np.isfinite(out))
        # ... and never goes further out than it was: limits hold for every joint inside them.
        assert np.all(outside(out) <= outside(prev) + EPS)
        assert np.all(np.abs(out - prev) <= MAX_STEP + EPS)
        prev = out
    written = np.array(sink.writes())
    assert written.shape == (len(commands), N)
    assert np.all(np.isfinite(written))
    assert np.all(np.abs(np.diff(written, axis=0)) <= MAX_STEP + EPS)
    assert np.all(np.abs(written[0] - np.array(start)) <= MAX_STEP + EPS)


def test_begin_starts_from_the_measured_pose_and_eases_into_the_limits():
    measured = PROFILE.rest_deg.copy()
    measured[0] = 40.0
    measured[1] = PROFILE.max_deg[1] + 20.0     # pushed past its limit: start there, ease back in
    measured[2] = np.nan                        # unknown: rest
    measured[3] = 1000.0                        # no servo reports that: unknown, rest
    layer, (sink,) = make(measured=measured)
    assert layer.commanded[0] == 40.0
    assert layer.commanded[1] == PROFILE.max_deg[1] + 20.0
    assert layer.commanded[2] == PROFILE.rest_deg[2] and layer.commanded[3] == PROFILE.rest_deg[3]
    for k in range(200):
        layer.tick(measured, k * DT)            # the source wants it out there: the limit wins
    steps = np.abs(np.diff([measured] + sink.writes(), axis=0))[:, 1]
    assert np.all(steps <= MAX_STEP[1] + EPS) and sink.writes()[-1][1] == PROFILE.max_deg[1]


def test_nan_holds_the_joint_where_it_is():
    layer, (sink,) = make()
    goal = PROFILE.rest_deg + 1.0
    for k in range(5):
        layer.tick(goal, k * DT)
    held = layer.commanded.copy()
    cmd = goal + 5.0
    cmd[3] = np.nan
    out = layer.tick(cmd, 0.05)
    assert out[3] == held[3]
    assert out[0] != held[0]
    assert layer.nan_holds == 1


def test_category0_torques_off_at_once_and_nothing_moves_until_rearm():
    layer, (a, b) = make(category=0, n_sinks=2)
    for k in range(10):
        layer.tick(PROFILE.rest_deg + 10 * np.sin(k), k * DT)
    writes_before = len(a.writes())
    layer.emergency_stop("test", 0.1)
    # Torque off happened inside emergency_stop, before any further tick.
    assert a.count("torque_off") == 1 and b.count("torque_off") == 1
    frozen = layer.commanded.copy()
    for k in range(50):
        out = layer.tick(PROFILE.max_deg, 0.1 + k * DT)
        assert np.array_equal(out, frozen)
    assert len(a.writes()) == writes_before
    assert layer.latched and layer.reason == "test"
    layer.rearm()
    assert not layer.latched
    assert a.count("torque_on") == 1
    out = layer.tick(PROFILE.max_deg, 1.0)
    assert np.all(np.abs(out - frozen) <= MAX_STEP + EPS)


def test_category1_ramps_holds_then_torques_off_after_the_delay():
    layer, (sink,) = make(category=1, stop_ramp_s=0.1, torque_off_delay_s=0.5)
    t = 0.0
    # Move at full speed on joint 0 so the stop has velocity to ramp down.
    for k in range(5):
        t = k * DT
        layer.tick(PROFILE.max_deg, t)
    v0 = layer.commanded - layer._prev
    assert np.any(np.abs(v0) > 0)
    t_stop = t + DT
    layer.emergency_stop("cat1", t_stop)
    poses = []
    k = 1
    while sink.count("torque_off") == 0:
        poses.append(layer.tick(PROFILE.min_deg, t_stop + k * DT))
        k += 1
        assert k < 1000
    poses = np.array(poses[:-1])    # the last tick is the torque-off tick (no write)
    steps = np.abs(np.diff(poses, axis=0))
    # The speed only decreases during the ramp, then the pose is held exactly.
    speeds = np.abs(np.diff(poses, axis=0)).max(axis=1)
    assert np.all(np.diff(speeds) <= 1e-9)
    ramp_ticks = int(0.1 / DT)
    assert np.all(speeds[ramp_ticks:] == 0)
    assert np.all(steps <= MAX_STEP + EPS)
    assert np.all(poses <= PROFILE.max_deg) and np.all(poses >= PROFILE.min_deg)
    # Torque off came after the configured delay, not before.
    assert (k - 1) * DT >= 0.5 - 1e-9
    assert layer.stop_phase == "torque_off"


def test_watchdog_holds_then_eases_to_rest_without_a_jump():
    cfg = dict(watchdog_s=0.2, watchdog_ease_after_s=0.3, safe_speed_dps=30.0)
    layer, (sink,) = make(**cfg)
    live = np.clip(PROFILE.rest_deg + 40.0, PROFILE.min_deg, PROFILE.max_deg)
    t = 0.0
    for k in range(100):            # reach the live pose with fresh targets
        t = k * DT
        layer.tick(live, t, target_age_s=0.0)
    assert layer.watchdog == "ok"
    reached = layer.commanded.copy()
    states, poses = [], []
    for k in range(1, 400):         # the source goes silent
        out = layer.tick(live, t + k * DT, target_age_s=k * DT)  # the stale box
        states.append(layer.watchdog)
        poses.append(out)
    poses = np.array(poses)
    hold_idx = [i for i, s in enumerate(states) if s == "hold"]
    ease_idx = [i for i, s in enumerate(states) if s == "easing"]
    assert hold_idx and ease_idx and hold_idx[-1] < ease_idx[0]
    assert np.all(poses[hold_idx] == reached)
    steps = np.abs(np.diff(poses, axis=0))
    assert steps.max() <= 30.0 * DT + EPS        # easing is gentle
    assert np.allclose(poses[-1], PROFILE.rest_deg, atol=1e-6)
    assert layer.watchdog_trips == 1


def test_a_sink_that_raises_stops_safely_and_the_other_torques_off_category0():
    layer, (bad, good) = make(category=0, n_sinks=2)
    bad.fail_after = 5
    for k in range(20):
        layer.tick(PROFILE.rest_deg + 5.0, k * DT)
    assert layer.latched
    assert "s0" in layer.reason and "port lost" in layer.reason
    assert [f.kind for f in layer.active_faults] == ["write_error"]
    assert good.count("torque_off") == 1 and bad.count("torque_off") == 1
    assert len(bad.writes()) == 5 and len(good.writes()) == 6
    # Rearm is refused while the failed sink reports itself disconnected.
    with pytest.raises(RearmRefused, match="s0: not connected"):
        layer.rearm()
    bad.connected = True
    bad.fail_after = None
    layer.rearm()
    assert not layer.latched and not layer.active_faults


def test_category1_fault_holds_the_healthy_sink_then_torques_it_off():
    layer, (bad, good) = make(category=1, n_sinks=2, torque_off_delay_s=0.2)
    bad.fail_after = 3
    for k in range(10):
        layer.tick(PROFILE.rest_deg + 5.0, k * DT)
    assert layer.latched and good.count("torque_off") == 0
    n_good = len(good.writes())
    for k in range(10, 40):
        layer.tick(PROFILE.rest_deg + 5.0, k * DT)
    assert len(good.writes()) > n_good       # the healthy sink kept holding
    assert good.count("torque_off") == 1
    assert len(bad.writes()) == 3            # the failed one was never written again


def test_a_fatal_alarm_latches_the_stop_and_blocks_rearm_until_cleared():
    layer, (sink,) = make(category=0)
    layer.tick(PROFILE.rest_deg, 0.0)
    sink.alarms = [Alarm("servo 3", "overheat", "75 C", fatal=True)]
    layer.tick(PROFILE.rest_deg, DT)
    assert layer.latched and "overheat" in layer.reason
    with pytest.raises(RearmRefused, match="overheat"):
        layer.rearm()
    sink.alarms = []
    layer.rearm()
    assert not layer.latched


def test_a_non_fatal_alarm_is_reported_but_does_not_stop():
    layer, (sink,) = make()
    sink.alarms = [Alarm("servo 5", "voltage", "11.1 V", fatal=False)]
    layer.tick(PROFILE.rest_deg, 0.0)
    layer.tick(PROFILE.rest_deg, DT)
    assert not layer.latched
    assert len(layer.active_faults) == 1 and not layer.active_faults[0].fatal


def test_rearm_moves_on_from_the_measured_pose():
    measured = PROFILE.rest_deg.copy()
    layer, (sink,) = make(category=0, measured=measured)
    layer.tick(PROFILE.rest_deg, 0.0)
    layer.emergency_stop("test")
    # While limp the arm fell somewhere else.
    sink.measured = np.clip(PROFILE.rest_deg - 30.0, PROFILE.min_deg, PROFILE.max_deg)
    layer.rearm()
    assert np.array_equal(layer.commanded, sink.measured)
    out = layer.tick(PROFILE.max_deg, 0.5)
    assert np.all(np.abs(out - sink.measured) <= MAX_STEP + EPS)


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="estop_category"):
        SafetyConfig(estop_category=2)
    with pytest.raises(ValueError, match="safe_speed_dps"):
        SafetyConfig(safe_speed_dps=0)
