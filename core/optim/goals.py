"""Where the goals change: a few change points shared by the joints, chosen by an information criterion.

The discrete part's goal changes only where the posture changes. Candidate
changes (a start time and a ramp length each) are columns of step responses
(:func:`core.optim.structure.goal_step_basis`); the joints of a motion share
the times. The chosen set minimises a Bayesian information criterion in which
each joint has its own error level and each change costs its goals, its time
and its ramp length:

* :func:`select_goal_times` walks the forward path of orthogonal matching
  pursuit (each round the candidate that lowers the criterion most) to the
  end (``max_goals``, or no candidate left that lowers the error), keeps its
  best prefix (so a dip and its return, which pay only together, are found;
  stopping after 4 additions without a new best missed sets that pay only
  after more),
  then refines the set stepwise: a member is swapped for a better candidate or
  dropped while that lowers the criterion (forward selection alone keeps the
  staircases it built before it found the one change that does their job).

Two choices make the count principled rather than tuned: the criterion counts
*effective* samples (:data:`EFFECTIVE_SAMPLES_PER_S`, so 15 and 120 fps give the
same structure), and an error below the robot's resolution is worth nothing
(:func:`floor_squared`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Effective independent samples per second of a joint's residual (a signal band-limited
#: to 5 Hz, the band human motion capture keeps, has 10 per second): the information
#: criterion counts these, not frames, so the same motion gives the same structure at
#: 15, 30 or 120 fps.
EFFECTIVE_SAMPLES_PER_S = 10.0
#: A fit closer than this share of a joint's range is worth nothing: the best grade of the
#: reproduction benchmark starts there ...
RESOLUTION_SHARE = 0.015
#: ... and so is one closer than this many degrees RMS: an AX-12A resolves 0.29 degrees.
RESOLUTION_DEG = 0.5


def floor_squared(range_deg: float) -> float:
    """Squared range-scaled error below which a better fit is worth nothing (see the constants above)."""
    return max(RESOLUTION_DEG / range_deg, RESOLUTION_SHARE) ** 2


def information_criterion(sse: float, n_samples: int, n_eff: float, params: int, floor2: float = 0.0) -> float:
    """Bayesian information criterion of one least-squares fit, counting effective samples.

    ``n_eff log(sse / n_samples + floor2) + params log(n_eff)`` for ``sse`` over
    ``n_samples`` range-scaled samples that hold ``n_eff`` independent ones.
    """
    return float(n_eff * np.log(max(sse, 0.0) / max(n_samples, 1) + max(floor2, 1e-300))
                 + params * np.log(max(n_eff, 2.0)))


@dataclass
class JointData:
    """One joint as the structure search sees it.

    Attributes
    ----------
    values, valid : ndarray, shape (n,)
        Degrees; which samples count.
    scale : float
        The joint's range (deg).
    scored : bool
        Counted in the criterion (range >= the learner's ``min_range_deg``).
    """

    values: np.ndarray
    valid: np.ndarray
    scale: float
    scored: bool


@dataclass
class GoalSearch:
    """The scored joints of a goal search, grouped by valid mask (a group shares every design column).

    Attributes
    ----------
    groups : list of (ndarray of bool (n,), ndarray (n_valid, G))
        Valid mask and the range-scaled samples of the G joints that have it.
    n_joints : int
    seen : ndarray of bool, shape (n,)
        Samples where some scored joint is valid.
    n_joint, n_eff_joint, floor2_joint : ndarray, shape (n_joints,)
        Per joint, in the groups' column order: samples, effective samples, :func:`floor_squared`.
    """

    groups: list
    n_joints: int
    seen: np.ndarray
    n_joint: np.ndarray
    n_eff_joint: np.ndarray
    floor2_joint: np.ndarray

    @classmethod
    def of(cls, joints: list[JointData], duration: float) -> "GoalSearch":
        scored = [j for j in joints if j.scored] or joints
        by_mask: dict[bytes, list[JointData]] = {}
        for j in scored:
            by_mask.setdefault(j.valid.tobytes(), []).append(j)
        groups = [(g[0].valid, np.column_stack([j.values[g[0].valid] / j.scale for j in g])) for g in by_mask.values()]
        ordered = [j for g in by_mask.values() for j in g]
        n_joint = np.array([float(j.valid.sum()) for j in ordered])
        n_eff = np.minimum(n_joint, EFFECTIVE_SAMPLES_PER_S * duration)
        seen = np.any(np.column_stack([j.valid for j in scored]), axis=1)
        return cls(groups, len(scored), seen, n_joint, n_eff, np.array([floor_squared(j.scale) for j in ordered]))

    @property
    def n_eff(self) -> float:
        return float(self.n_eff_joint.sum())

    def criterion(self, sse: np.ndarray, params: int) -> float:
        """``sum_j n_eff_j log(sse_j / n_j + floor_j) + params log(sum_j n_eff_j)``, ``sse`` per joint."""
        fit = np.sum(self.n_eff_joint * np.log(np.maximum(sse, 0.0) / self.n_joint + self.floor2_joint))
        return float(fit + params * np.log(max(self.n_eff, 2.0)))

    def criterion_with_participation(self, sse_with: np.ndarray, sse_without: np.ndarray, rhythm_params: int,
                                     params: int) -> float:
        """The criterion when each joint takes part in the loop only if that pays.

        Per joint the better of its fit with the rhythm columns (paying their
        ``rhythm_params`` numbers) and its fit without them; ``params``: the
        numbers every model pays (goals, their times and ramps, the clock, the edges).
        """
        log_n = np.log(max(self.n_eff, 2.0))

        def fit(sse):
            return self.n_eff_joint * np.log(np.maximum(sse, 0.0) / self.n_joint + self.floor2_joint)

        per_joint = np.minimum(fit(sse_without), fit(sse_with) + rhythm_params * log_n)
        return float(per_joint.sum() + params * log_n)

    def weights(self, sse: np.ndarray) -> np.ndarray:
        """d criterion / d sse_j (with the sign flipped): what a unit of each joint's error is worth now."""
        return self.n_eff_joint / (sse / self.n_joint + self.floor2_joint) / self.n_joint


class _Design:
    """Residuals and the candidates' projections, orthogonal to a set of columns, per valid-mask group.

    Per group it keeps the orthonormal basis ``q`` of the columns in, the
    residuals ``r``, and per candidate the squared norm of its part
    orthogonal to ``q`` and that part's products with the residuals. Adding a
    column updates them by one rank-one step: the candidates' orthogonal parts
    themselves are never formed (``u . perp_c = u . basis_c`` as ``u`` is
    orthogonal to ``q``).
    """

    def __init__(self, search: GoalSearch, design: np.ndarray, basis: np.ndarray) -> None:
        self.search = search
        self.items = []
        for valid, y in search.groups:
            q, _ = np.linalg.qr(design[valid])
            # all samples valid (a BVH take, the demo): the basis itself, read only; a copy per design
            # held a 2-minute take's 240 MB basis three and four times over
            bas = basis if valid.all() and basis.flags.c_contiguous else np.ascontiguousarray(basis[valid])
            r = y - q @ (q.T @ y)
            qb = q.T @ bas
            norm = np.einsum("ij,ij->j", bas, bas) - np.einsum("ij,ij->j", qb, qb)
            self.items.append([r, q, np.maximum(norm, 0.0), bas.T @ r, bas])

    def sse(self) -> np.ndarray:
        return np.concatenate([np.sum(it[0] * it[0], axis=0) for it in self.items])

    def gains(self, weight: np.ndarray) -> np.ndarray:
        """First-order criterion gain of adding each candidate, shape (C,)."""
        gain = None
        col = 0
        for _, _, norm, proj, _ in self.items:
            g = (proj * proj) @ weight[col:col + proj.shape[1]] / np.maximum(norm, 1e-300)
            g[norm <= 1e-12] = 0.0
            gain = g if gain is None else gain + g
            col += proj.shape[1]
        return gain

    def add(self, c: int) -> None:
        for it in self.items:
            r, q, norm, proj, bas = it
            if norm[c] <= 1e-12:
                continue
            v = bas[:, c] - q @ (q.T @ bas[:, c])
            v -= q @ (q.T @ v)                   # once more: keeps q orthonormal in floating point
            u = v / np.linalg.norm(v)
            ur, up = u @ r, u @ bas              # (G,), (C,)
            it[0] = r - np.outer(u, ur)
            it[1] = np.column_stack([q, u])
            it[2] = np.maximum(norm - up * up, 0.0)
            it[3] = proj - np.outer(up, ur)


def _overlaps(c: int, starts: np.ndarray | None, ends: np.ndarray | None) -> np.ndarray | None:
    if starts is None:
        return None
    return ((starts < ends[c]) & (ends > starts[c])) | (starts == starts[c])


def select_goal_times(search: GoalSearch, fixed: np.ndarray, basis: np.ndarray, allowed: np.ndarray,
                      max_goals: int, extra_params: int = 0, starts: np.ndarray | None = None,
                      ends: np.ndarray | None = None, refine: bool = False,
                      first_minimum: bool = False) -> tuple[list[int], float, float]:
    """Goal changes shared by the joints: forward path, best prefix, then (``refine``) stepwise swaps and drops.

    Parameters
    ----------
    search : GoalSearch
    fixed : ndarray, shape (n, p)
        Columns every model has (y0 response, first goal, rhythm).
    basis : ndarray, shape (n, C)
        Responses to the candidate changes; column 0 is the first goal (part of ``fixed``).
    allowed : ndarray of bool, shape (C,)
        Candidates that may be chosen.
    max_goals : int
    extra_params : int
        Numbers of the model besides the goals (rhythm), for the criterion.
    starts, ends : ndarray, shape (C,), optional
        Each candidate's ramp interval: chosen changes never overlap (nor share a start);
        a change with a ramp costs one number more (its length).

    Returns
    -------
    chosen : list of int
        Candidate indices sorted by index, starting with 0.
    criterion : float
    sse : float
        Total range-scaled squared error of the chosen set.
    """
    ramp_cost = np.zeros(basis.shape[1], dtype=int) if starts is None else (ends > starts).astype(int)

    def params_of(members) -> int:
        return search.n_joints * len(members) + extra_params + sum(1 + ramp_cost[c] for c in members if c != 0)

    # --- the forward path and its best prefix
    design = _Design(search, fixed, basis)
    sse = design.sse()
    order = [0]
    path = [(search.criterion(sse, params_of(order)), 1)]
    free = allowed.copy()
    free[0] = False
    while len(order) < max_goals and free.any():
        gain = design.gains(search.weights(sse))
        gain[~free] = -np.inf
        c = int(np.argmax(gain))
        if not np.isfinite(gain[c]) or gain[c] <= 0.0:
            break
        design.add(c)
        sse = design.sse()
        order.append(c)
        free[c] = False
        over = _overlaps(c, starts, ends)
        if over is not None:
            free &= ~over
        path.append((search.criterion(sse, params_of(order)), len(order)))
        if first_minimum and path[-1][0] >= path[-2][0]:
            break
    best_crit, n_goals = min(path)
    members = order[:n_goals]
    # --- stepwise refinement: swap a member for the best candidate given the others, or drop it
    for _ in range(3 if refine else 0):
        changed = False
        for k in list(members[1:]):
            rest = [c for c in members if c != k]
            trial = _Design(search, np.column_stack([fixed, basis[:, rest[1:]]]), basis)
            ok = allowed.copy()
            ok[rest] = False
            for c in rest[1:]:
                over = _overlaps(c, starts, ends)
                if over is not None:
                    ok &= ~over
            rest_sse = trial.sse()
            options = [(search.criterion(rest_sse, params_of(rest)), None)]
            if ok.any():
                gain = trial.gains(search.weights(rest_sse))
                gain[~ok] = -np.inf
                c = int(np.argmax(gain))
                if np.isfinite(gain[c]):
                    trial.add(c)
                    options.append((search.criterion(trial.sse(), params_of(rest + [c])), c))
            crit, c = min(options, key=lambda o: o[0])
            if crit < best_crit - 1e-9:
                members = rest + ([c] if c is not None else [])
                best_crit, changed = crit, True
        if not changed:
            break
    members = sorted(members)
    final = _Design(search, np.column_stack([fixed, basis[:, members[1:]]]), basis)
    return members, best_crit, float(final.sse().sum())
