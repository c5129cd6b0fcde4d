"""Retargeting by the robot's arm chain: the solver, continuity at the singular pose, batch = live."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest
from scipy.optimize import least_squares

from core.capture.chain import HUMAN_CHAINS, arm_directions, direction_error_deg
from core.capture.live_robot import LiveRetargeter
from core.capture.pipeline import clip_to_angles
from core.capture.retarget import clip_to_robot, clips_to_robot
from core.demo import DemoPerformer
from core.errors import ProfileError
from core.io.formats import load_skeleton
from core.robot import ROBOTS_DIR, load_profile, profile_from_dict

ARM_JOINTS = ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow", "l_shoulder_pitch", "l_shoulder_roll", "l_elbow")


@pytest.fixture(scope="module")
def profile():
    return load_profile("bioloid")


@pytest.fixture(scope="module")
def right_arm(profile):
    return next(a for a in profile.arm_chains() if a.chain.name == "right")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_the_chain_is_read_from_the_model_and_the_profile(profile, right_arm) -> None:
    chain = right_arm.chain
    assert chain.joints == ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow")
    spec = [profile.joint(j) for j in chain.joints]
    np.testing.assert_allclose(chain.min_deg, [s.min_deg for s in spec])
    np.testing.assert_allclose(chain.max_deg, [s.max_deg for s in spec])
    # The model's zero pose: the arm hangs, the elbow bends it forward.
    up, fore = chain.forward(np.zeros((1, 3)))
    assert up[0, 2] < -0.99 and fore[0, 2] < -0.99
    up, fore = chain.forward(np.array([[0.0, 0.0, 90.0]]))
    assert fore[0, 0] > 0.99
    # The torso axes come from the profile: naming the model's -x as forward turns the chain.
    data = tomllib.loads((ROBOTS_DIR / "bioloid.toml").read_text())
    data["retarget"]["forward"], data["retarget"]["left"] = "-x", "-y"
    turned = profile_from_dict(data, str(ROBOTS_DIR / "bioloid.toml"))
    chain_t = next(a for a in turned.arm_chains() if a.chain.name == "right").chain
    _, fore_t = chain_t.forward(np.array([[0.0, 0.0, 90.0]]))
    assert fore_t[0, 0] < -0.99


def test_profile_retarget_table_errors_name_the_field() -> None:
    data = tomllib.loads((ROBOTS_DIR / "bioloid.toml").read_text())
    for edit, match in ((lambda d: d["retarget"].update(method="ik"), "method"),
                        (lambda d: d["retarget"].update(up="+q"), "'up'"),
                        (lambda d: d["retarget"]["arms"][0].update(joints=["r_shoulder_pitch", "nope"]), "nope"),
                        (lambda d: d["retarget"]["arms"][1].update(side="right"), "side")):
        bad = copy.deepcopy(data)
        edit(bad)
        with pytest.raises(ProfileError, match=match):
            profile_from_dict(bad, "bioloid.toml")


@pytest.mark.parametrize("upper_weight", [1.0, 2.0])
def test_solver_finds_the_least_squares_optimum_within_the_limits(right_arm, upper_weight) -> None:
    chain = right_arm.chain
    rng = np.random.default_rng(3)
    ups, fores = _unit(rng.normal(size=(20, 3))), _unit(rng.normal(size=(20, 3)))
    q, cost = chain.solve_frames(ups, fores, np.zeros((20, 3)), refit=0.0, margin=0.0, upper_weight=upper_weight)
    lo, hi = np.radians(chain.min_deg), np.radians(chain.max_deg)
    assert np.all(q >= chain.min_deg - 1e-6) and np.all(q <= chain.max_deg + 1e-6)
    from core.capture.chain import upper_share

    share = upper_share(upper_weight)                     # the kernels' normalised weights: share, 2 - share

    def residual(x, a, f):
        u, w = chain.forward(np.degrees(x)[None])
        return np.concatenate([np.sqrt(share) * (u[0] - a), np.sqrt(2.0 - share) * (w[0] - f)])

    worse = 0
    for k in range(len(ups)):
        best = np.inf
        for start in rng.uniform(lo, hi, size=(6, 3)):
            r = least_squares(residual, start, bounds=(lo, hi), args=(ups[k], fores[k]))
            best = min(best, 2 * r.cost)
        worse += cost[k] > best + 1e-4
    assert worse <= 1, f"{worse} of {len(ups)} frames end above scipy's best of 6 starts"


def _pose_sequence(chain, q_deg: np.ndarray, noise_deg: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    up, fore = chain.forward(q_deg)
    jitter = np.radians(noise_deg)
    return _unit(up + rng.normal(scale=jitter, size=up.shape)), _unit(fore + rng.normal(scale=jitter, size=fore.shape))


def test_straight_arm_at_the_singular_pose_holds_the_pitch(right_arm) -> None:
    # Upper arm straight out sideways (along the pitch axis), elbow straight: the pitch turns
    # nothing the person shows, so tracker noise must not swing it.
    chain = right_arm.chain
    n = 150
    q_true = np.column_stack([np.full(n, 40.0), np.full(n, 90.0), np.zeros(n)])
    up, fore = _pose_sequence(chain, q_true, noise_deg=1.5)
    times = np.arange(n) / 30.0
    q, _ = chain.solve_sequence(up, fore, times)
    err = direction_error_deg(chain.forward(q)[0], up)
    assert np.median(err) < 3.0
    # Each frame on its own, the noise picks the pitch anywhere; with continuity it drifts slowly.
    alone, _ = chain.solve_frames(up, fore, np.zeros((n, 3)), refit=0.0, margin=0.0)
    assert np.ptp(alone[:, 0]) > 90.0
    assert np.ptp(q[10:, 0]) < 30.0, "the pitch wandered with the noise"
    assert np.max(np.abs(np.diff(q, axis=0))) < 12.0


def test_bent_forearm_decides_the_pitch_near_the_singular_pose(right_arm) -> None:
    # Upper arm sideways, elbow bent: the forearm's plane shows the pitch; follow it through 0..120.
    chain = right_arm.chain
    n = 240
    pitch = 60.0 - 60.0 * np.cos(np.linspace(0, 2 * np.pi, n))
    q_true = np.column_stack([pitch, np.full(n, 88.0), np.full(n, 70.0)])
    up, fore = _pose_sequence(chain, q_true, noise_deg=0.5)
    q, _ = chain.solve_sequence(up, fore, np.arange(n) / 30.0)
    assert np.median(np.abs(q[:, 0] - pitch)) < 3.0
    assert np.max(np.abs(np.diff(q[:, 0]))) < 12.0


def test_continuity_picks_the_solution_nearest_the_last_frame(right_arm) -> None:
    # The arm sweeps up through the side (roll passes the pose where pitch and roll trade);
    # the chain stays on one branch: no one-frame jump, while a per-frame solve may flip.
    chain = right_arm.chain
    n = 200
    roll = np.linspace(20.0, 99.0, n)
    q_true = np.column_stack([np.full(n, 10.0), roll, np.full(n, 5.0)])
    up, fore = _pose_sequence(chain, q_true, noise_deg=1.0, seed=4)
    q, _ = chain.solve_sequence(up, fore, np.arange(n) / 30.0)
    assert np.max(np.abs(np.diff(q, axis=0))) < 12.0
    assert np.median(direction_error_deg(chain.forward(q)[0], up)) < 3.0


def _live(profile, clip, **options) -> np.ndarray:
    live = LiveRetargeter(profile, clip.joint_set, **options)
    return np.array([live.update_list(t, x) for t, x in zip(clip.times, clip.positions)])


def test_batch_and_live_give_the_same_angles(profile) -> None:
    clip = DemoPerformer(seed=1).clip()
    cols = [profile.joint_names.index(j) for j in ARM_JOINTS]
    batch = clip_to_robot(clip, profile, smooth=False, repair=False)
    live = _live(profile, clip, smooth=False)
    both = batch.valid[:, cols] & np.isfinite(live[:, cols])
    assert both.mean() > 0.9
    assert np.max(np.abs(batch.angles[:, cols] - live[:, cols])[both]) < 1.0
    # With the filters (zero-phase vs One Euro) they differ by the filters' lag only.
    smoothed = clip_to_robot(clip, profile)
    live_f = _live(profile, clip)
    ok = smoothed.valid[:, cols] & np.isfinite(live_f[:, cols])
    assert np.median(np.abs(smoothed.angles[:, cols] - live_f[:, cols])[ok]) < 3.0


def test_batch_and_live_agree_on_real_waves(profile, bandai_files) -> None:
    clip = load_skeleton(bandai_files[0], "auto")
    cols = [profile.joint_names.index(j) for j in ARM_JOINTS]
    batch = clip_to_robot(clip, profile, smooth=False, repair=False)
    live = _live(profile, clip, smooth=False)
    both = batch.valid[:, cols] & np.isfinite(live[:, cols])
    assert np.max(np.abs(batch.angles[:, cols] - live[:, cols])[both]) < 1.0


def test_chain_is_the_default_and_geometric_stays_available(profile) -> None:
    clip = DemoPerformer(seed=0).clip()
    chain = clip_to_robot(clip, profile)
    geometric = clip_to_robot(clip, profile, method="geometric")
    assert chain.meta["method"] == "chain" and geometric.meta["method"] == "geometric"
    expected = profile.retarget(clip_to_angles(clip, method="geometric"), method="geometric")
    np.testing.assert_allclose(geometric.angles, expected.angles)
    # The chain's arms point where the person's do: nearer than the angle-by-angle mapping.
    d = arm_directions(clip.positions, clip.joint_set)
    errors = {}
    for name, traj in (("chain", chain), ("geometric", geometric)):
        e = []
        for arm in profile.arm_chains():
            up, fore = arm.person_directions(d)
            ru, rf = arm.chain.forward(traj.angles[:, list(arm.columns)])
            e += [direction_error_deg(ru, up), direction_error_deg(rf, fore)]
        errors[name] = np.nanmedian(np.concatenate(e))
    assert errors["chain"] <= errors["geometric"] + 0.5


def test_human_reference_chain_reproduces_the_human_angles() -> None:
    # The human angles the docs define are this chain's joints: forward then solve gives them back.
    rng = np.random.default_rng(5)
    q = np.column_stack([rng.uniform(-40, 170, 50), rng.uniform(5, 85, 50), rng.uniform(10, 150, 50)])
    for side in ("left", "right"):
        chain = HUMAN_CHAINS[side]
        up, fore = chain.forward(q)
        back, _ = chain.solve_frames(up, fore, q + rng.normal(scale=5.0, size=q.shape))
        np.testing.assert_allclose(back, q, atol=0.5)


def test_unknown_method_is_refused(profile) -> None:
    with pytest.raises(ValueError, match="geometric"):
        clips_to_robot([DemoPerformer(seed=0).clip()], profile, method="ik")


def test_clips_of_equal_rigs_are_batched_together_with_the_same_result(monkeypatch):
    """Each file read has its own JointSet; equal rigs share one batch (and give what one by one gives)."""
    import dataclasses

    import core.capture.retarget as retarget

    a = DemoPerformer(seed=1, seconds=3.0).clip()
    b = DemoPerformer(seed=2, seconds=2.0).clip()
    b = dataclasses.replace(b, joint_set=dataclasses.replace(b.joint_set))     # another object, the same rig
    assert b.joint_set is not a.joint_set and b.joint_set.rig_key == a.joint_set.rig_key
    alone = [clips_to_robot([c])[0] for c in (a, b)]
    calls = []
    original = retarget._group_to_robot
    monkeypatch.setattr(retarget, "_group_to_robot", lambda group, *rest: calls.append(len(group)) or original(group, *rest))
    together = clips_to_robot([a, b])
    assert calls == [2]
    for x, y in zip(together, alone):
        np.testing.assert_array_equal(x.angles, y.angles)
        np.testing.assert_array_equal(x.valid, y.valid)
