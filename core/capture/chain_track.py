"""Arm chains solved over time: continuity, the speed bound, and the live step (compiled with numba).

:func:`track_frame` is the one step both paths take: the batch loop
(:func:`solve_sequence`) and the live trackers (:func:`live_frame`), so their
joints agree frame for frame.
"""

from __future__ import annotations

import math

import numpy as np

from core.capture.chain_kernel import _compile, _cost, _pose, make_scratch
from core.capture.chain_solve import solve_frame


#: Layout of a tracker's state array (see :func:`track_frame`).
STATE_HAVE, STATE_T, STATE_UP, STATE_FORE, STATE_Q = 0, 1, 2, 5, 8
#: Layout of the settings array: stiffness (s), reference frame time (s), reset gap (s), refit cost,
#: speed ratio (robot joint / person's limb), catch-up speed (rad/s).
PARAM_STIFFNESS, PARAM_DT_REF, PARAM_RESET, PARAM_REFIT, PARAM_RATIO, PARAM_CATCH_UP, PARAM_UPPER_SHARE = 0, 1, 2, 3, 4, 5, 6


def _angle_between(u, v):  # pragma: no cover - compiled
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), u[0] * v[0] + u[1] * v[1] + u[2] * v[2])


def _step_scale(new, old, allowed, vmax, dt):  # pragma: no cover - compiled
    """Largest fraction of the step old -> new within ``allowed`` (every joint) and each joint's ``vmax * dt``."""
    scale = 1.0
    longest = 0.0
    for i in range(new.shape[0]):
        step = abs(new[i] - old[i])
        longest = max(longest, step)
        if step > vmax[i] * dt:
            scale = min(scale, vmax[i] * dt / step)
    if longest > allowed:
        scale = min(scale, allowed / longest)
    return scale


def track_frame(axes, upper0, fore0, n_upper, lo, hi, vmax, a, f, t, params, state, q_out, rots, vec, mat, row):
    """One frame of a continuous solution: the batch loop and the live tracker both call this.

    Solves from the previous frame's joints (``state``) with the stiffness
    ``params[PARAM_STIFFNESS] / dt``, then limits the step: no joint moves
    more than ``ratio`` times the angle the person's upper arm or forearm
    turned since the previous frame, or ``catch_up * dt`` if that is more.
    A least-squares solution can jump between two nearly equal fits while
    the arm barely moves (a pose the chain cannot reach exactly, or the
    singular pose with a straight arm): the robot then follows at the
    catch-up speed instead of lurching. No joint ever moves faster than its
    ``vmax`` (rad/s; the robot's servo limit), so a tracker glitch that
    throws the arm across in one frame is followed at the speed the robot has.

    Parameters
    ----------
    vmax : ndarray, shape (m,)
        Joint speed limits, rad/s (``inf``: none).
    a, f : ndarray, shape (3,)
        The person's directions (``a`` must be finite; ``f`` may hold NaN).
    t : float
        Seconds.
    params : ndarray, shape (6,)
        See ``PARAM_*``.
    state : ndarray, shape (8 + m,)
        See ``STATE_*``; ``state[STATE_HAVE] = 0`` restarts the chain.
    q_out : ndarray, shape (m,)
        Radians; the forearm joints are NaN where ``f`` is.

    Returns
    -------
    float
        Direction cost of the frame's solution.
    """  # pragma: no cover - compiled
    m = axes.shape[0]
    use_f = math.isfinite(f[0]) and math.isfinite(f[1]) and math.isfinite(f[2])
    prev = state[STATE_Q:STATE_Q + m]
    dt = t - state[STATE_T]
    seeded = state[STATE_HAVE] > 0.5 and dt <= params[PARAM_RESET] and dt > 0.0
    lam = params[PARAM_STIFFNESS] / max(dt, 0.25 * params[PARAM_DT_REF]) if seeded else 0.0
    wa = params[PARAM_UPPER_SHARE]
    cost = solve_frame(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, prev, seeded, lam, params[PARAM_REFIT], wa,
                       q_out, rots, vec, mat, row, seeded)
    if seeded:
        turned = _angle_between(a, state[STATE_UP:STATE_UP + 3])
        pf = state[STATE_FORE:STATE_FORE + 3]
        if use_f and math.isfinite(pf[0]):
            turned = max(turned, _angle_between(f, pf))
        scale = _step_scale(q_out, prev, max(params[PARAM_RATIO] * turned, params[PARAM_CATCH_UP] * dt), vmax, dt)
        if scale < 1.0:
            for i in range(m):
                q_out[i] = prev[i] + scale * (q_out[i] - prev[i])
            _pose(axes, upper0, fore0, n_upper, q_out, rots, vec[3:3 + m], vec[0], vec[1], vec[10 + 3 * m:13 + 3 * m])
            cost = _cost(a, f, use_f, vec[0], vec[1], q_out, prev, 0.0, wa)
    state[STATE_HAVE] = 1.0
    state[STATE_T] = t
    for i in range(3):
        state[STATE_UP + i] = a[i]
        state[STATE_FORE + i] = f[i]
    for i in range(m):
        prev[i] = q_out[i]
    if not use_f:
        for i in range(n_upper, m):
            q_out[i] = math.nan
    return cost


def solve_sequence(axes, upper0, fore0, n_upper, lo, hi, vmax, ups, fores, times, clip_start, params, q_out,
                   cost_out):
    """Solve a stack of clips frame after frame with :func:`track_frame` (continuity).

    ``ups``/``fores`` have shape (n, 3) (NaN rows where unknown);
    ``clip_start`` (n,) marks the first frame of each stacked clip. ``q_out``
    (n, m) gets radians (NaN where the upper arm is unknown).
    """  # pragma: no cover - compiled
    n = ups.shape[0]
    m = axes.shape[0]
    rots, vec, mat, row = make_scratch(m)
    state = np.zeros(8 + m)
    out = np.empty(m)
    for r in range(n):
        if clip_start[r]:
            state[STATE_HAVE] = 0.0
        a = ups[r]
        if not (math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])):
            for i in range(m):
                q_out[r, i] = math.nan
            cost_out[r] = math.nan
            continue
        cost_out[r] = track_frame(axes, upper0, fore0, n_upper, lo, hi, vmax, a, fores[r], times[r], params, state,
                                  out, rots, vec, mat, row)
        for i in range(m):
            q_out[r, i] = out[i]


def live_frame(positions, rows, geo, lim, n_upper, person, mirrored, params, t, state, q_out, rots, vec, mat, row,
               dirs):
    """One live frame for every arm at once (one call: per-call overhead is what costs live).

    ``positions`` (n_joints, 3); ``rows`` (8,) the storage rows of left
    shoulder, right shoulder, torso top, torso bottom, left elbow, left wrist,
    right elbow, right wrist. Per arm ``a``: ``geo[a]`` (m + 2, 3) = axes,
    upper rest, forearm rest; ``lim[a]`` (3, m) = lo, hi, vmax (radians);
    ``n_upper[a]``; ``person[a]`` 0 = driven by the person's left arm, 1 =
    right; ``mirrored[a]`` reflect left/right. Writes the person's directions
    into ``dirs`` (2 sides, 2 segments, 3) and each arm's joints into
    ``q_out[a]`` (NaN where unknown, as :func:`track_frame`). Returns False
    when the torso frame is lost.
    """  # pragma: no cover - compiled
    ls, rs, top, bottom = positions[rows[0]], positions[rows[1]], positions[rows[2]], positions[rows[3]]
    lx, ly, lz = ls[0] - rs[0], ls[1] - rs[1], ls[2] - rs[2]
    n = math.sqrt(lx * lx + ly * ly + lz * lz)
    ok = n > 0.0
    if ok:
        lx, ly, lz = lx / n, ly / n, lz / n
        ux, uy, uz = top[0] - bottom[0], top[1] - bottom[1], top[2] - bottom[2]
        d = ux * lx + uy * ly + uz * lz
        ux, uy, uz = ux - d * lx, uy - d * ly, uz - d * lz
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        ok = n > 0.0
    n_arms = geo.shape[0]
    m = lim.shape[2]
    if not ok:
        for side in range(2):
            for seg in range(2):
                for c in range(3):
                    dirs[side, seg, c] = math.nan
        for a in range(n_arms):
            for i in range(m):
                q_out[a, i] = math.nan
        return False
    ux, uy, uz = ux / n, uy / n, uz / n
    fx, fy, fz = ly * uz - lz * uy, lz * ux - lx * uz, lx * uy - ly * ux
    for side in range(2):
        joints = (rows[0], rows[4], rows[5]) if side == 0 else (rows[1], rows[6], rows[7])
        for seg in range(2):
            p0 = positions[joints[seg]]
            p1 = positions[joints[seg + 1]]
            vx, vy, vz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
            x, y, z = vx * fx + vy * fy + vz * fz, vx * lx + vy * ly + vz * lz, vx * ux + vy * uy + vz * uz
            r = math.sqrt(x * x + y * y + z * z)
            if r > 0.0:
                dirs[side, seg, 0], dirs[side, seg, 1], dirs[side, seg, 2] = x / r, y / r, z / r
            else:
                dirs[side, seg, 0] = dirs[side, seg, 1] = dirs[side, seg, 2] = math.nan
    a_vec = np.empty(3)
    f_vec = np.empty(3)
    for a in range(n_arms):
        side = person[a]
        sign = -1.0 if mirrored[a] else 1.0
        for c in range(3):
            a_vec[c] = dirs[side, 0, c]
            f_vec[c] = dirs[side, 1, c]
        a_vec[1] *= sign
        f_vec[1] *= sign
        if not math.isfinite(a_vec[0]):
            for i in range(m):
                q_out[a, i] = math.nan
            continue
        g = geo[a]
        track_frame(g[0:m], g[m], g[m + 1], n_upper[a], lim[a, 0], lim[a, 1], lim[a, 2], a_vec, f_vec, t, params,
                    state[a], q_out[a], rots[a], vec[a], mat[a], row[a])
    return True


def live_filter(q, t, restart, smooth, filt, prev_out, dirs, prev_dirs, person, vmax, one_euro, ratio, catch_up,
                out):
    """One Euro filter per joint, then the speed bound of :func:`limit_speed`, for one live frame.

    ``q`` (k, m) degrees (the solver's); ``filt`` (k, m, 3) per joint
    [last time (NaN: none), value, speed]; ``prev_out`` (k, m) the last
    output (degrees, NaN: none); ``dirs``/``prev_dirs`` (2, 2, 3) the
    person's directions now and at the last frame; ``person`` (k,) the side
    driving each arm; ``vmax`` (k, m) rad/s; ``one_euro`` = (min_cutoff,
    beta, d_cutoff). Writes ``out`` (k, m) degrees and updates ``filt``,
    ``prev_out`` and ``prev_dirs``. The same filter as
    :class:`core.capture.filters.OneEuroFilter`.
    """  # pragma: no cover - compiled
    k_arms, m = q.shape
    min_cutoff, beta, d_cutoff = one_euro[0], one_euro[1], one_euro[2]
    for a in range(k_arms):
        for i in range(m):
            x = q[a, i]
            st = filt[a, i]
            if not math.isfinite(x):
                out[a, i] = math.nan
                continue
            if not smooth:
                out[a, i] = x
                continue
            if restart or not math.isfinite(st[0]) or t <= st[0]:
                if restart or not math.isfinite(st[0]):
                    st[0], st[1], st[2] = t, x, 0.0
                out[a, i] = st[1]
                continue
            dt = t - st[0]
            w = 2.0 * math.pi * dt
            a_d = w * d_cutoff / (1.0 + w * d_cutoff)
            dx = st[2] + a_d * ((x - st[1]) / dt - st[2])
            cutoff = min_cutoff + beta * abs(dx)
            alpha = w * cutoff / (1.0 + w * cutoff)
            st[1] += alpha * (x - st[1])
            st[2] = dx
            st[0] = t
            out[a, i] = st[1]
        # The speed bound against the last output.
        side = person[a]
        ok = not restart and math.isfinite(prev_dirs[side, 0, 0]) and math.isfinite(dirs[side, 0, 0])
        longest = 0.0
        scale = 1.0
        gap = t - prev_out[a, m] if ok else 0.0
        if ok and gap > 0.0:
            turned = _angle_between(dirs[side, 0], prev_dirs[side, 0])
            if math.isfinite(dirs[side, 1, 0]) and math.isfinite(prev_dirs[side, 1, 0]):
                turned = max(turned, _angle_between(dirs[side, 1], prev_dirs[side, 1]))
            allowed = max(ratio * turned, catch_up * gap)
            for i in range(m):
                if not (math.isfinite(out[a, i]) and math.isfinite(prev_out[a, i])):
                    ok = False
                    break
                step = abs(out[a, i] - prev_out[a, i]) * math.pi / 180.0
                longest = max(longest, step)
                if step > vmax[a, i] * gap:
                    scale = min(scale, vmax[a, i] * gap / step)
            if ok:
                if longest > allowed:
                    scale = min(scale, allowed / longest)
                if scale < 1.0:
                    for i in range(m):
                        out[a, i] = prev_out[a, i] + scale * (out[a, i] - prev_out[a, i])
        for i in range(m):
            prev_out[a, i] = out[a, i]
        prev_out[a, m] = t
    for side in range(2):
        for seg in range(2):
            for c in range(3):
                prev_dirs[side, seg, c] = dirs[side, seg, c]


def limit_speed(q, turned, times, clip_start, ratio, catch_up, vmax, out):
    """Slew limit of a finished (smoothed) series: the same bound as :func:`track_frame`'s.

    ``q`` (n, m) radians, ``turned`` (n,) the angle the person's upper arm or
    forearm turned since the previous frame (NaN: unknown, no bound); each
    frame moves at most ``max(ratio * turned, catch_up * dt)`` from the last
    output frame. Zero-phase smoothing after the solver spreads a fast move
    over neighbouring frames, where the arm may be slower: this puts the bound
    back. NaN samples pass through and restart the bound.
    """  # pragma: no cover - compiled
    n, m = q.shape
    have = False
    for r in range(n):
        ok = True
        for i in range(m):
            ok = ok and math.isfinite(q[r, i])
        if clip_start[r] or not ok or not have or not math.isfinite(turned[r]):
            for i in range(m):
                out[r, i] = q[r, i]
            have = ok
            continue
        dt = times[r] - times[r - 1]
        scale = _step_scale(q[r], out[r - 1], max(ratio * turned[r], catch_up * dt), vmax, dt)
        for i in range(m):
            out[r, i] = out[r - 1, i] + scale * (q[r, i] - out[r - 1, i])


_angle_between = _compile(_angle_between, inline=True)
_step_scale = _compile(_step_scale, inline=True)
track_frame = _compile(track_frame)
solve_sequence = _compile(solve_sequence)
limit_speed = _compile(limit_speed)
live_frame = _compile(live_frame)
live_filter = _compile(live_filter)
