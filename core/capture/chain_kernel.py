"""Least-squares arm-chain solver, compiled with numba (plain Python where numba is absent).

A chain is a serial arm of revolute joints: joints ``0 .. n_upper-1`` turn the
upper arm (the shoulder), every joint turns the forearm (the elbow is the
last joint). In the product-of-exponentials form, with every axis ``k_i``
given in the torso frame at the zero pose,

    a(q) = R(k_0, q_0) ... R(k_{n_upper-1}, q_{n_upper-1}) u0          (upper arm)
    f(q) = R(k_0, q_0) ... R(k_{m-1}, q_{m-1}) w0                        (forearm)

and a frame is solved by minimising

    wa |a(q) - a*|^2 + (2 - wa) |f(q) - f*|^2 + lam * sum_i (q_i - p_i)^2

(``a*``, ``f*`` the person's unit directions, ``p`` the previous frame's
joints, ``wa`` the upper arm's share, ``ChainSettings.upper_share``):
weighted least squares on the directions, plus a stiffness on each joint's
step. The stiffness is what makes the solution continuous: among equivalent
solutions the one nearest the previous frame wins, and a joint the
directions barely observe (the shoulder pitch when the upper arm lies along
its axis, arm straight out sideways) holds still unless the forearm, bent,
decides it.

Method: Newton's method with the exact Hessian (cheap here: every second
derivative of a direction is a double cross product of joint axes), damped
toward steepest descent where the Hessian is not positive definite or a step
does not lower the cost (Levenberg-Marquardt style), the joint limits kept by
an active set (a joint at a limit that the step would push further stays
there): each frame ends at a local minimum inside the limits, in two or
three steps from the previous frame's joints.
Started from the previous frame's joints; where that start fits badly
(direction cost above ``refit``) the analytic starts are tried too and the
lowest total cost kept: the zero pose, the two upper-arm solutions of the
first two joints (Paden-Kahan subproblem 2) and the two that put the elbow
axis on the person's (``a* x f*``, so the forearm's plane is right).

The analytic starts and the per-frame solve are in :mod:`core.capture.chain_solve`;
continuity over time (the tracker step both the batch and live paths call, the
speed bound, the live One Euro step) in :mod:`core.capture.chain_track`.

Why by hand: a 3-joint problem solved 100,000+ times per second with a
sequential dependency (each frame starts from the last); scipy's general
least-squares solver costs about 100 us a call. Tested against
``scipy.optimize.least_squares`` with many starts on random poses.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np

#: The kernel modules, which call each other's compiled functions.
KERNEL_MODULES = ("chain_kernel", "chain_solve", "chain_track")


def numba_cache_subpath(package_dir: Path) -> str:
    """The folder numba gives a source folder inside ``$NUMBA_CACHE_DIR``: its name, ``_``, sha1 of its path.

    Two checkouts sharing one ``NUMBA_CACHE_DIR`` get two folders, so each
    keeps its own stamp and drops only its own cache (a stamp at the root made
    them drop each other's on every alternate run).
    """
    folder = os.path.abspath(package_dir)
    try:
        from numba.core.caching import _CacheLocator

        return _CacheLocator.get_suitable_cache_subpath(os.path.join(folder, "chain_kernel.py"))
    except (ImportError, AttributeError):   # numba's layout (0.5x-0.6x), for a numba that moved it
        return f"{os.path.basename(folder)}_{hashlib.sha1(folder.encode()).hexdigest()}"


def drop_stale_cache(package_dir: Path | None = None, cache_dir: Path | None = None) -> bool:
    """Delete the kernels' numba cache when any kernel module's source changed; True if it did.

    numba checks a cached function against the source file it lives in only,
    and these kernels call each other across :data:`KERNEL_MODULES`: after a
    change to ``chain_kernel.py`` alone, ``chain_solve``'s cached code (with the
    old ``_descend`` compiled in) was loaded and run as if nothing had changed.
    So the three sources are hashed together and the cache is dropped when the
    hash differs from the one stamped beside it.

    Parameters
    ----------
    package_dir : Path, optional
        Where the kernel modules are (default: this file's folder).
    cache_dir : Path, optional
        Where numba caches them (default: this package's folder inside
        ``$NUMBA_CACHE_DIR`` if set, else the package's ``__pycache__``).
    """
    here = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parent
    if cache_dir is None:
        env = os.environ.get("NUMBA_CACHE_DIR")
        cache_dir = Path(env) / numba_cache_subpath(here) if env else here / "__pycache__"
    digest = hashlib.sha1()
    for name in KERNEL_MODULES:
        try:
            digest.update((here / f"{name}.py").read_bytes())
        except OSError:
            digest.update(name.encode())
    stamp = Path(cache_dir) / "chain_kernels.sha1"
    try:
        if stamp.read_text() == digest.hexdigest():
            return False
    except OSError:
        pass
    try:
        for name in KERNEL_MODULES:
            for f in Path(cache_dir).rglob(f"{name}.*.nb[ic]"):
                f.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(digest.hexdigest())
        os.replace(tmp, stamp)
    except OSError:  # a read-only install: numba falls back to its own cache rules
        return False
    return True


try:
    from numba import njit as _njit

    def _compile(func, inline: bool = False):
        return _njit(cache=True, nogil=True, inline="always" if inline else "never")(func)

    HAVE_NUMBA = True
    drop_stale_cache()
except ImportError:  # pragma: no cover - exercised where numba is absent
    def _compile(func, inline: bool = False):
        return func

    HAVE_NUMBA = False

_TWO_PI = 2.0 * math.pi
_TOL = 1e-4  # radians (0.006 degrees): a step this small ends the descent
_MAX_ITER = 40
_MAX_STEP = 0.7  # radians per iteration
_QUADRATIC = 0.05  # radians: after an undamped Newton step this small (error ~ step^2), stop


def _rotation(k, angle, out):  # pragma: no cover - compiled
    """Rodrigues: rotation by ``angle`` about unit axis ``k`` into ``out`` (3, 3)."""
    c = math.cos(angle)
    s = math.sin(angle)
    v = 1.0 - c
    x, y, z = k[0], k[1], k[2]
    out[0, 0] = c + x * x * v
    out[0, 1] = x * y * v - z * s
    out[0, 2] = x * z * v + y * s
    out[1, 0] = y * x * v + z * s
    out[1, 1] = c + y * y * v
    out[1, 2] = y * z * v - x * s
    out[2, 0] = z * x * v - y * s
    out[2, 1] = z * y * v + x * s
    out[2, 2] = c + z * z * v


def scratch_arrays(m):
    """Scratch arrays of the solver for an ``m``-joint chain: (rots, vec, mat, row).

    Python callers use this plain function; the kernels call its compiled twin
    :func:`make_scratch`. No compiled function hands arrays back to Python: after
    the module's source changed, numba's cache reloaded such a function without
    its arrays' dtypes ("'descr' is NULL"), and importing the live path failed
    until ``__pycache__`` was deleted.
    """
    return np.zeros((m, 3, 3)), np.zeros((13 + 3 * m, 3)), np.zeros((2 * m, m)), np.zeros((12, m))


def _pose(axes, upper0, fore0, n_upper, q, rots, kw, up, fo, cum):  # pragma: no cover - compiled
    """Rotations, world axes ``kw`` (m, 3), upper arm ``up`` and forearm ``fo`` at joints ``q``.

    ``cum`` (3, 3) is scratch for the running product R_0 ... R_i.
    """
    m = axes.shape[0]
    for r in range(3):
        for c in range(3):
            cum[r, c] = 1.0 if r == c else 0.0
    for i in range(m):
        k = axes[i]
        for r in range(3):  # world axis of joint i: (R_0 ... R_{i-1}) k_i
            kw[i, r] = cum[r, 0] * k[0] + cum[r, 1] * k[1] + cum[r, 2] * k[2]
        rot = rots[i]
        _rotation(k, q[i], rot)
        for r in range(3):
            x = cum[r, 0] * rot[0, 0] + cum[r, 1] * rot[1, 0] + cum[r, 2] * rot[2, 0]
            y = cum[r, 0] * rot[0, 1] + cum[r, 1] * rot[1, 1] + cum[r, 2] * rot[2, 1]
            z = cum[r, 0] * rot[0, 2] + cum[r, 1] * rot[1, 2] + cum[r, 2] * rot[2, 2]
            cum[r, 0], cum[r, 1], cum[r, 2] = x, y, z
        if i == n_upper - 1:
            for r in range(3):
                up[r] = cum[r, 0] * upper0[0] + cum[r, 1] * upper0[1] + cum[r, 2] * upper0[2]
    for r in range(3):
        fo[r] = cum[r, 0] * fore0[0] + cum[r, 1] * fore0[1] + cum[r, 2] * fore0[2]


def _cost(a, f, use_f, up, fo, q, prior, lam, wa):  # pragma: no cover - compiled
    # wa: the upper arm's share of 2 (the forearm has 2 - wa): equal errors cost what they did unweighted
    c = (up[0] - a[0]) ** 2 + (up[1] - a[1]) ** 2 + (up[2] - a[2]) ** 2
    if use_f:
        c = wa * c + (2.0 - wa) * ((fo[0] - f[0]) ** 2 + (fo[1] - f[1]) ** 2 + (fo[2] - f[2]) ** 2)
    if lam > 0.0:
        for i in range(q.shape[0]):
            c += lam * (q[i] - prior[i]) ** 2
    return c


def _solve_spd(h, g, free, mu, out, low, z, idx):  # pragma: no cover - compiled
    """out = -(H + mu I)^-1 g on the free joints, fixed joints 0; False if not positive definite.

    Closed forms for up to three free joints (the usual arm), Cholesky beyond.
    """
    m = g.shape[0]
    n = 0
    for i in range(m):
        out[i] = 0.0
        if free[i] > 0.5:
            idx[n] = i
            n += 1
    if n == 0:
        return True
    i0 = int(idx[0])
    if n == 1:
        d = h[i0, i0] + mu
        if d <= 1e-12:
            return False
        out[i0] = -g[i0] / d
        return True
    i1 = int(idx[1])
    if n == 2:
        a_, b_, d_ = h[i0, i0] + mu, h[i0, i1], h[i1, i1] + mu
        det = a_ * d_ - b_ * b_
        if a_ <= 1e-12 or det <= 1e-18:
            return False
        out[i0] = -(d_ * g[i0] - b_ * g[i1]) / det
        out[i1] = -(a_ * g[i1] - b_ * g[i0]) / det
        return True
    if n == 3:
        i2 = int(idx[2])
        a_, b_, c_ = h[i0, i0] + mu, h[i0, i1], h[i0, i2]
        d_, e_, f_ = h[i1, i1] + mu, h[i1, i2], h[i2, i2] + mu
        m1 = d_ * f_ - e_ * e_
        m2 = c_ * e_ - b_ * f_
        m3 = b_ * e_ - c_ * d_
        det = a_ * m1 + b_ * m2 + c_ * m3
        if a_ <= 1e-12 or a_ * d_ - b_ * b_ <= 1e-18 or det <= 1e-24:  # Sylvester's criterion
            return False
        g0, g1, g2 = g[i0], g[i1], g[i2]
        out[i0] = -(m1 * g0 + m2 * g1 + m3 * g2) / det
        out[i1] = -(m2 * g0 + (a_ * f_ - c_ * c_) * g1 + (b_ * c_ - a_ * e_) * g2) / det
        out[i2] = -(m3 * g0 + (b_ * c_ - a_ * e_) * g1 + (a_ * d_ - b_ * b_) * g2) / det
        return True
    for r in range(n):
        for c in range(r + 1):
            v = h[int(idx[r]), int(idx[c])]
            if r == c:
                v += mu
            for k in range(c):
                v -= low[r, k] * low[c, k]
            if r == c:
                if v <= 1e-12:
                    return False
                low[r, r] = math.sqrt(v)
            else:
                low[r, c] = v / low[c, c]
    for r in range(n):
        v = -g[int(idx[r])]
        for k in range(r):
            v -= low[r, k] * z[k]
        z[r] = v / low[r, r]
    for r in range(n - 1, -1, -1):
        v = z[r]
        for k in range(r + 1, n):
            v -= low[k, r] * z[k]
        z[r] = v / low[r, r]
    for r in range(n):
        out[int(idx[r])] = z[r]
    return True


def _descend(axes, upper0, fore0, n_upper, lo, hi, a, f, use_f, prior, lam, wa, q, posed, rots, vec, mat, row,
             max_iter):  # pragma: no cover
    """Damped Newton from ``q`` (in place) inside the limits; returns the total cost.

    ``wa``: the upper arm's share of the direction cost (see :func:`_cost`); at most ``max_iter`` iterations.

    Scratch (see :func:`make_scratch`): ``rots`` (m, 3, 3), ``vec`` (10 + 3m, 3), ``mat`` (2m, m), ``row`` (12, m);
    ``posed``: it already holds the pose at ``q`` (rotations, world axes, directions). On return it
    holds the pose at the returned ``q``.
    """
    m = axes.shape[0]
    up, fo = vec[0], vec[1]
    kw, ja, jf = vec[3:3 + m], vec[3 + m:3 + 2 * m], vec[3 + 2 * m:3 + 3 * m]
    stats = vec[9 + 3 * m]
    cum = vec[10 + 3 * m:13 + 3 * m]
    h, low = mat[0:m], mat[m:2 * m]
    g, step, trial, free, z, idx = row[0], row[1], row[2], row[3], row[4], row[8]
    for i in range(m):
        for c in range(3):
            ja[i, c] = 0.0
            jf[i, c] = 0.0
    if not posed:
        for i in range(m):
            if lo[i] > -1e300:
                q[i] = min(max(q[i], lo[i]), hi[i])
        _pose(axes, upper0, fore0, n_upper, q, rots, kw, up, fo, cum)
    wu, wf = (wa, 2.0 - wa) if use_f else (1.0, 0.0)
    cost = _cost(a, f, use_f, up, fo, q, prior, lam, wa)
    at_q = True
    mu = 0.0
    for _ in range(max_iter):
        stats[0] += 1.0
        for i in range(m):  # d(up)/dq_i = kw_i x up for shoulder joints, d(fo)/dq_i = kw_i x fo
            k = kw[i]
            if i < n_upper:
                ja[i, 0] = k[1] * up[2] - k[2] * up[1]
                ja[i, 1] = k[2] * up[0] - k[0] * up[2]
                ja[i, 2] = k[0] * up[1] - k[1] * up[0]
            if use_f:
                jf[i, 0] = k[1] * fo[2] - k[2] * fo[1]
                jf[i, 1] = k[2] * fo[0] - k[0] * fo[2]
                jf[i, 2] = k[0] * fo[1] - k[1] * fo[0]
        adot = a[0] * up[0] + a[1] * up[1] + a[2] * up[2]
        fdot = f[0] * fo[0] + f[1] * fo[1] + f[2] * fo[2]
        for i in range(m):
            gi = wu * (ja[i, 0] * (up[0] - a[0]) + ja[i, 1] * (up[1] - a[1]) + ja[i, 2] * (up[2] - a[2]))
            if use_f:
                gi += wf * (jf[i, 0] * (fo[0] - f[0]) + jf[i, 1] * (fo[1] - f[1]) + jf[i, 2] * (fo[2] - f[2]))
            g[i] = gi + lam * (q[i] - prior[i])
            # Exact Hessian: d2(a)/dq_j dq_i = kw_j x (kw_i x a) for j <= i, and
            # a*.(x (y x a)) = (a*.y)(x.a) - (a*.a)(x.y).
            for j in range(i + 1):
                kk = kw[j, 0] * kw[i, 0] + kw[j, 1] * kw[i, 1] + kw[j, 2] * kw[i, 2]
                hij = 0.0
                if i < n_upper:
                    hij -= wu * ((a[0] * kw[i, 0] + a[1] * kw[i, 1] + a[2] * kw[i, 2])
                                 * (kw[j, 0] * up[0] + kw[j, 1] * up[1] + kw[j, 2] * up[2]) - adot * kk)
                if use_f:
                    hij -= wf * ((f[0] * kw[i, 0] + f[1] * kw[i, 1] + f[2] * kw[i, 2])
                                 * (kw[j, 0] * fo[0] + kw[j, 1] * fo[1] + kw[j, 2] * fo[2]) - fdot * kk)
                h[i, j] = hij
                h[j, i] = hij
            h[i, i] += lam
            # A joint at a limit that the descent direction pushes outward stays there.
            pinned = lo[i] > -1e300 and ((q[i] <= lo[i] and g[i] > 0.0) or (q[i] >= hi[i] and g[i] < 0.0))
            free[i] = 0.0 if pinned else 1.0
        improved = False
        for _try in range(12):
            if not _solve_spd(h, g, free, mu, step, low, z, idx):
                mu = max(10.0 * mu, 1e-3)  # not a minimum's neighbourhood: damp toward steepest descent
                continue
            longest = 0.0
            for i in range(m):
                longest = max(longest, abs(step[i]))
            scale = _MAX_STEP / longest if longest > _MAX_STEP else 1.0  # a trust region near singular poses
            biggest = 0.0
            for i in range(m):
                v = q[i] + scale * step[i]
                if lo[i] > -1e300:
                    v = min(max(v, lo[i]), hi[i])
                trial[i] = v
                biggest = max(biggest, abs(v - q[i]))
            if biggest < _TOL:
                break
            _pose(axes, upper0, fore0, n_upper, trial, rots, kw, up, fo, cum)
            new = _cost(a, f, use_f, up, fo, trial, prior, lam, wa)
            if new <= cost:
                for i in range(m):
                    q[i] = trial[i]
                # A small undamped Newton step converges quadratically: the next would be ~step^2.
                improved = cost - new > 1e-16 and not (mu == 0.0 and biggest < _QUADRATIC)
                cost = new
                at_q = True
                mu *= 0.1
                break
            at_q = False
            mu = max(10.0 * mu, 1e-3)
        if not improved:
            break
    if not at_q:
        _pose(axes, upper0, fore0, n_upper, q, rots, kw, up, fo, cum)
    return cost


make_scratch = _compile(scratch_arrays)
_rotation = _compile(_rotation, inline=True)
_pose = _compile(_pose, inline=True)
_cost = _compile(_cost, inline=True)
_solve_spd = _compile(_solve_spd, inline=True)
_descend = _compile(_descend)


def forward(axes: np.ndarray, upper0: np.ndarray, fore0: np.ndarray, n_upper: int,
            q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Upper-arm and forearm unit directions of a chain, vectorised over frames.

    Parameters
    ----------
    axes : ndarray, shape (m, 3)
    upper0, fore0 : ndarray, shape (3,)
    n_upper : int
    q : ndarray, shape (n, m)
        Radians.

    Returns
    -------
    upper, fore : ndarray, shape (n, 3)
        NaN where a needed joint is NaN.
    """
    q = np.asarray(q, dtype=np.float64)
    n, m = q.shape
    if n == 1:
        return _forward_one(axes, upper0, fore0, n_upper, q[0])
    upper = np.broadcast_to(upper0, (n, 3)).copy()
    fore = np.broadcast_to(fore0, (n, 3)).copy()
    for j in range(m - 1, -1, -1):
        k = axes[j]
        c, s = np.cos(q[:, j])[:, None], np.sin(q[:, j])[:, None]
        fore = fore * c + np.cross(k, fore) * s + np.outer(fore @ k, k) * (1 - c)
        if j < n_upper:
            upper = upper * c + np.cross(k, upper) * s + np.outer(upper @ k, k) * (1 - c)
    return upper, fore


def _rotate(v: list, k, c: float, s: float) -> list:
    """Rodrigues' rotation of ``v`` about unit axis ``k`` (cos ``c``, sin ``s``), plain floats."""
    kx, ky, kz = float(k[0]), float(k[1]), float(k[2])
    vx, vy, vz = v
    d = (vx * kx + vy * ky + vz * kz) * (1.0 - c)
    return [vx * c + (ky * vz - kz * vy) * s + d * kx,
            vy * c + (kz * vx - kx * vz) * s + d * ky,
            vz * c + (kx * vy - ky * vx) * s + d * kz]


def _forward_one(axes: np.ndarray, upper0: np.ndarray, fore0: np.ndarray, n_upper: int,
                 q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`forward` for one frame in plain floats: the live path (one frame per tracker
    sample) paid ~1 ms a call in numpy's per-call overhead (np.cross, outer) for 3-vectors."""
    upper, fore = [float(x) for x in upper0], [float(x) for x in fore0]
    for j in range(q.shape[0] - 1, -1, -1):
        c, s = math.cos(q[j]), math.sin(q[j])
        fore = _rotate(fore, axes[j], c, s)
        if j < n_upper:
            upper = _rotate(upper, axes[j], c, s)
    return np.array([upper]), np.array([fore])
