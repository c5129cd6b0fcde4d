"""One frame of the arm-chain solver: the analytic starts and the best local minimum.

See :mod:`core.capture.chain_kernel` for the chain, the cost and the descent.
"""

from __future__ import annotations

import math

import numpy as np

from core.capture.chain_kernel import _MAX_ITER, _TWO_PI, _compile, _descend, _pose, make_scratch

#: Iterations each analytic start gets before only the best two are descended to the end: most
#: starts lead to a worse minimum, and descending every one of them to the end made the frames
#: that restart the slowest 1 % of the live path.
PROBE_ITER = 6


def _two_axis_starts(k1, k2, p, target, out):  # pragma: no cover - compiled
    """Paden-Kahan subproblem 2: angles (t1, t2) with R(k1, t1) R(k2, t2) p ~ target; 0-2 rows into ``out``."""
    d = k1[0] * k2[0] + k1[1] * k2[1] + k1[2] * k2[2]
    den = d * d - 1.0
    if abs(den) < 1e-12:
        return 0
    k2p = k2[0] * p[0] + k2[1] * p[1] + k2[2] * p[2]
    k1q = k1[0] * target[0] + k1[1] * target[1] + k1[2] * target[2]
    alpha = (d * k2p - k1q) / den
    beta = (d * k1q - k2p) / den
    cx = k1[1] * k2[2] - k1[2] * k2[1]
    cy = k1[2] * k2[0] - k1[0] * k2[2]
    cz = k1[0] * k2[1] - k1[1] * k2[0]
    c2 = cx * cx + cy * cy + cz * cz
    pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
    g2 = (pp - alpha * alpha - beta * beta - 2.0 * alpha * beta * d) / c2
    gamma = math.sqrt(g2) if g2 > 0.0 else 0.0
    count = 0
    for sign in (1.0, -1.0):
        zx = alpha * k1[0] + beta * k2[0] + sign * gamma * cx
        zy = alpha * k1[1] + beta * k2[1] + sign * gamma * cy
        zz = alpha * k1[2] + beta * k2[2] + sign * gamma * cz
        # t2 turns p to z about k2; t1 turns z to the target about k1 (subproblem 1 twice).
        out[count, 1] = _one_axis(k2, p[0], p[1], p[2], zx, zy, zz)
        out[count, 0] = _one_axis(k1, zx, zy, zz, target[0], target[1], target[2])
        count += 1
        if gamma == 0.0:
            break
    return count


def _one_axis(k, px, py, pz, qx, qy, qz):  # pragma: no cover - compiled
    """Angle about unit ``k`` that best turns p onto q (Paden-Kahan subproblem 1)."""
    kp = k[0] * px + k[1] * py + k[2] * pz
    kq = k[0] * qx + k[1] * qy + k[2] * qz
    ux, uy, uz = px - kp * k[0], py - kp * k[1], pz - kp * k[2]
    vx, vy, vz = qx - kq * k[0], qy - kq * k[1], qz - kq * k[2]
    cross = k[0] * (uy * vz - uz * vy) + k[1] * (uz * vx - ux * vz) + k[2] * (ux * vy - uy * vx)
    dot = ux * vx + uy * vy + uz * vz
    return math.atan2(cross, dot)


def solve_frame(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, seed, has_seed, lam, refit, wa, q_out, rots, vec,
                mat, row, posed):
    """Solve one frame into ``q_out``; returns the direction cost ``wa |a - a*|^2 + (2 - wa) |f - f*|^2``.

    (Without the forearm, ``|a - a*|^2``.)

    Parameters
    ----------
    axes : ndarray, shape (m, 3)
        Unit joint axes at the zero pose, torso frame.
    upper0, fore0 : ndarray, shape (3,)
        Unit upper-arm and forearm directions at the zero pose.
    n_upper : int
        Joints that turn the upper arm (the first ``n_upper``).
    lo, hi : ndarray, shape (m,)
        Joint limits in radians; ``lo = -inf`` marks a joint without limits.
    a, f : ndarray, shape (3,)
        The person's unit upper-arm and forearm directions (torso frame).
    use_f : bool
        False where the forearm is unknown (the joints after the shoulder then keep the seed).
    seed : ndarray, shape (m,)
        Previous frame's joints (radians), used when ``has_seed``.
    has_seed : bool
    lam : float
        Stiffness per rad^2 of joint step from the seed (0: none).
    refit : float
        Direction cost of the seeded solution above which the analytic starts are tried as well.
    wa : float
        The upper arm's share of the direction cost (0 .. 2; 1: the two segments count alike).
    q_out : ndarray, shape (m,)
    rots, vec, mat, row : ndarray
        Scratch from :func:`make_scratch`; ``vec[9 + 3m, 0]`` counts solver iterations (diagnostics).
        On return it holds the pose at ``q_out``.
    posed : bool
        The scratch already holds the pose at ``seed`` (the previous frame's solution).
    """  # pragma: no cover - compiled
    m = axes.shape[0]
    t, up, fo = vec[2], vec[0], vec[1]
    kw = vec[3:3 + m]
    starts = vec[3 + 3 * m:9 + 3 * m]
    cum = vec[10 + 3 * m:13 + 3 * m]
    cand, best, prior = row[5], row[6], row[7]
    lam_used = lam if has_seed else 0.0
    best_total = 1e300
    for i in range(m):
        prior[i] = seed[i] if has_seed else 0.0
    if has_seed:
        for i in range(m):
            cand[i] = seed[i]
        best_total = _descend(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, prior, lam_used, wa, cand, posed, rots,
                              vec, mat, row, _MAX_ITER)
        direction = best_total
        for i in range(m):
            best[i] = cand[i]
            direction -= lam_used * (cand[i] - prior[i]) ** 2
        if direction <= refit:
            for i in range(m):
                q_out[i] = best[i]
            return direction
    # Analytic starts: the zero pose, the upper-arm solutions, the elbow-axis solutions.
    n_starts = 1
    for i in range(3):
        starts[0, i] = 0.0
    if n_upper >= 2:
        n_starts += _two_axis_starts(axes[0], axes[1], upper0, a, starts[n_starts:])
        if use_f and m > n_upper:
            nx = a[1] * f[2] - a[2] * f[1]
            ny = a[2] * f[0] - a[0] * f[2]
            nz = a[0] * f[1] - a[1] * f[0]
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            if nn > 0.05:
                t[0], t[1], t[2] = nx / nn, ny / nn, nz / nn
                n_starts += _two_axis_starts(axes[0], axes[1], axes[n_upper], t, starts[n_starts:])
    elif n_upper == 1:
        starts[1, 0] = _one_axis(axes[0], upper0[0], upper0[1], upper0[2], a[0], a[1], a[2])
        starts[1, 1] = 0.0
        n_starts = 2
    # Every start a few iterations (probe), then the best two to the end.
    first, second = row[9], row[10]
    c_first, c_second = 1e300, 1e300
    for k in range(n_starts):
        for i in range(m):
            cand[i] = starts[k, i] if i < 2 else 0.0
        if m > n_upper and use_f:
            # The elbow start bends the forearm toward the person's (subproblem 1 about its world axis).
            _pose(axes, upper0, fore0, n_upper, cand, rots, kw, up, fo, cum)
            cand[n_upper] = _one_axis(kw[n_upper], fo[0], fo[1], fo[2], f[0], f[1], f[2])
        for i in range(m):
            if lo[i] > -1e300:  # into range; an angle beyond it starts at the nearer end
                v = lo[i] + (cand[i] - lo[i]) % _TWO_PI
                if v > hi[i]:
                    v = hi[i] if v - hi[i] < lo[i] + _TWO_PI - v else lo[i]
                cand[i] = v
            elif has_seed:  # a joint without limits starts on the seed's turn
                cand[i] += _TWO_PI * math.floor((seed[i] - cand[i]) / _TWO_PI + 0.5)
        probe = _descend(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, prior, lam_used, wa, cand, False, rots, vec,
                         mat, row, PROBE_ITER)
        if probe < c_first:
            c_second = c_first
            c_first = probe
            for i in range(m):
                second[i] = first[i]
                first[i] = cand[i]
        elif probe < c_second:
            c_second = probe
            for i in range(m):
                second[i] = cand[i]
    last_is_best = False
    for pick in range(2):
        if (c_first if pick == 0 else c_second) >= 1e300:
            break
        src = first if pick == 0 else second
        for i in range(m):
            cand[i] = src[i]
        total = _descend(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, prior, lam_used, wa, cand, False, rots, vec,
                         mat, row, _MAX_ITER)
        last_is_best = total < best_total - 1e-12
        if last_is_best:
            best_total = total
            for i in range(m):
                best[i] = cand[i]
    if not last_is_best:
        _pose(axes, upper0, fore0, n_upper, best, rots, kw, up, fo, cum)
    direction = best_total
    for i in range(m):
        q_out[i] = best[i]
        direction -= lam_used * (best[i] - prior[i]) ** 2
    return direction


def solve_independent(axes, upper0, fore0, n_upper, lo, hi, ups, fores, seeds, refit, margin, wa, q_out, cost_out):
    """Solve frames on their own, each from its ``seeds`` row (no stiffness); NaN rows stay NaN.

    A fresh analytic start replaces the seeded solution only when it fits
    better by more than ``margin`` (direction cost), so equally good
    solutions keep the seed's.
    """  # pragma: no cover - compiled
    n = ups.shape[0]
    m = axes.shape[0]
    rots, vec, mat, row = make_scratch(m)
    out = np.empty(m)
    fresh = np.empty(m)
    for r in range(n):
        a = ups[r]
        f = fores[r]
        seed = seeds[r]
        ok = math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])
        for i in range(m):
            ok = ok and math.isfinite(seed[i])
        if not ok:
            for i in range(m):
                q_out[r, i] = math.nan
            cost_out[r] = math.nan
            continue
        use_f = math.isfinite(f[0]) and math.isfinite(f[1]) and math.isfinite(f[2])
        cost = solve_frame(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, seed, True, 0.0, 1e300, wa, out, rots, vec,
                           mat, row, False)
        if cost > refit:
            other = solve_frame(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, seed, False, 0.0, 0.0, wa, fresh,
                                rots, vec, mat, row, False)
            if other < cost - margin:
                cost = other
                for i in range(m):
                    out[i] = fresh[i]
        for i in range(m):
            q_out[r, i] = out[i]
        cost_out[r] = cost


_one_axis = _compile(_one_axis, inline=True)
_two_axis_starts = _compile(_two_axis_starts)
solve_frame = _compile(solve_frame)
solve_independent = _compile(solve_independent)
