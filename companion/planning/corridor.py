"""Convex corridor problem of IRRTOPT* (thesis eq. 7.9) solved by Clarabel, built once per shape.

Per vehicle i and step k (frame: scenario local, m, s), with the δt double integrator of eq. 7.5,
rest to rest between the reference's ends, ‖v‖ ≤ v_max, ‖u‖ ≤ a_max, and the objective of the
variant (Σ‖u‖², or its first or second difference, u = 0 outside the horizon):

- corridor: ‖r_k − ref_k‖ ≤ ρ_k, and the middle Bézier control point of step k,
  r_k + v_k δt/2, lies within ρ_mid,k of the reference chord's midpoint. With ρ_k, ρ_k+1 and
  ρ_mid,k ≤ c_k − safety, c_k the exact clearance of the chord [ref_k, ref_k+1], the continuous
  motion over the step stays in the chord grown by ρ, so it keeps the safety distance
  (the printed eq. 7.9 bounds only the samples);
- samples (``clearance: "samples"``, optional): rows n·r_k ≥ c, one face of eq. 7.8 per sample
  and nearby obstacle (``halfspaces``), in place of capping the balls by the obstacles;
- formation (eq. 7.10 convexified): for each pair and step a separating half-plane with unit
  normal n_k taken from the references, n_k·(Δr) ≥ separation for the three relative control
  points.

The single-vehicle conic data (Clarabel's A x + s = b, s in zero and second-order cones, and
the objective's P) is assembled once per shape (steps, dimension, δt, objective) directly with
scipy.sparse: A and P do not depend on the scenario, only b does (references, radii, limits), so
a solve only fills b, stacks the vehicles block-diagonally, appends the pair half-planes as plain
rows and calls Clarabel (with a time limit). Going through cvxpy's parametrised problem instead
cost ~8 ms per vehicle per solve in ``get_problem_data`` alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse

from companion.planning.errors import Infeasible, SolverFailure, SolverTimeout
from companion.planning.objectives import objective_value


@dataclass(frozen=True)
class CorridorShape:
    """Constant conic data of the single-vehicle corridor problem of one shape.

    Variables x = [r (n+1, D), v (n+1, D), u (n, D)], each row-major (index k·D + d); rows: the
    ``n_eq`` equalities (ends, dynamics), then the SOC blocks of size D + 1 in this order:
    ‖v_k‖ ≤ v_max (n+1), ‖u_k‖ ≤ a_max (n), ‖r_k − ref_k‖ ≤ ρ_k (k = 1..n−1), and
    ‖r_k + v_k δt/2 − mid_k‖ ≤ ρ_mid,k (n)."""

    n: int
    dim: int
    a_mat: sparse.csc_matrix
    p_mat: sparse.csc_matrix  # upper triangle of P (½ xᵀPx is the objective)
    n_eq: int

    @property
    def n_cols(self) -> int:
        return (3 * self.n + 2) * self.dim

    def col_r(self, k: int, d: int) -> int:
        return k * self.dim + d

    def col_v(self, k: int, d: int) -> int:
        return (self.n + 1 + k) * self.dim + d

    def cones(self) -> list:
        n_soc = (self.n + 1) + self.n + (self.n - 1) + self.n
        return [clarabel.ZeroConeT(self.n_eq)] + \
            [clarabel.SecondOrderConeT(self.dim + 1)] * n_soc

    def rhs(self, ref: np.ndarray, rad_pts: np.ndarray, rad_mid: np.ndarray,
            v_max: float, a_max: float) -> np.ndarray:
        """b of one vehicle: references (n+1, D), radii (n+1,) and (n,), limits."""
        n, dim = self.n, self.dim
        zd = np.zeros(dim)
        eq = np.concatenate([ref[0], zd, ref[n], zd, np.zeros(2 * n * dim)])

        def soc(t: np.ndarray, z: np.ndarray) -> np.ndarray:
            return np.column_stack([t, z]).ravel()

        mid = 0.5 * (ref[:-1] + ref[1:])
        return np.concatenate([
            eq, soc(np.full(n + 1, v_max), np.zeros((n + 1, dim))),
            soc(np.full(n, a_max), np.zeros((n, dim))),
            soc(np.maximum(rad_pts[1:-1], 0.0), -ref[1:-1]),
            soc(np.maximum(rad_mid, 0.0), -mid)])


_CACHE: dict[tuple, CorridorShape] = {}


def _difference_operator(n: int, planner: str) -> np.ndarray:
    """W with the objective = Σ‖(W u)_j‖², u padded with zeros (``objectives``)."""
    order = 2 if planner.endswith("ddacc") else 1 if planner.endswith("dacc") else 0
    return np.diff(np.eye(n + 2), n=order, axis=0)[:, 1:-1] if order else np.eye(n)


def _build(n: int, dim: int, dt: float, planner: str) -> CorridorShape:
    nr = (n + 1) * dim
    cr = lambda k, d: k * dim + d  # noqa: E731
    cv = lambda k, d: nr + k * dim + d  # noqa: E731
    cu = lambda k, d: 2 * nr + k * dim + d  # noqa: E731
    rows, cols, vals = [], [], []
    row = 0

    def put(entries) -> None:
        nonlocal row
        for c, v in entries:
            rows.append(row)
            cols.append(c)
            vals.append(v)
        row += 1

    for col in (cr, cv):  # r_0 = ref_0, v_0 = 0
        for d in range(dim):
            put([(col(0, d), 1.0)])
    for col in (cr, cv):  # r_n = ref_n, v_n = 0
        for d in range(dim):
            put([(col(n, d), 1.0)])
    for k in range(n):  # r_k+1 − r_k − δt v_k − δt²/2 u_k = 0, v_k+1 − v_k − δt u_k = 0
        for d in range(dim):
            put([(cr(k + 1, d), 1.0), (cr(k, d), -1.0), (cv(k, d), -dt),
                 (cu(k, d), -dt * dt / 2)])
        for d in range(dim):
            put([(cv(k + 1, d), 1.0), (cv(k, d), -1.0), (cu(k, d), -dt)])
    n_eq = row
    for col, ks in ((cv, range(n + 1)), (cu, range(n)), (cr, range(1, n))):
        for k in ks:  # (t, z) with s = b − A x: t row empty, z rows −1 on the variable
            row += 1
            for d in range(dim):
                put([(col(k, d), -1.0)])
    for k in range(n):
        row += 1
        for d in range(dim):
            put([(cr(k, d), -1.0), (cv(k, d), -dt / 2)])
    a_mat = sparse.csc_matrix((vals, (rows, cols)), shape=(row, (3 * n + 2) * dim))
    w = _difference_operator(n, planner)
    pu = sparse.kron(sparse.csc_matrix(2.0 * w.T @ w), sparse.identity(dim))
    p_mat = sparse.block_diag([sparse.csc_matrix((2 * nr, 2 * nr)), pu])
    return CorridorShape(n, dim, a_mat, sparse.triu(p_mat).tocsc(), n_eq)


def get_problem(n: int, dim: int, dt: float, planner: str) -> CorridorShape:
    """The conic data of one shape, assembled on first use."""
    key = (n, dim, round(dt, 12), planner)
    if key not in _CACHE:
        _CACHE[key] = _build(n, dim, dt, planner)
    return _CACHE[key]


_STACKED: dict[tuple[int, int], tuple] = {}


def _stacked(shape: CorridorShape, nv: int) -> tuple:
    """A and P of ``nv`` vehicles of one shape, block-diagonal (cached)."""
    key = (id(shape), nv)
    if key not in _STACKED:
        _STACKED[key] = (shape.a_mat, shape.p_mat) if nv == 1 else (
            sparse.block_diag([shape.a_mat] * nv, format="csc"),
            sparse.block_diag([shape.p_mat] * nv, format="csc"))
    return _STACKED[key]


def clarabel_solve(p_mat, q_vec, a_mat, b_vec, cones, time_limit_s: float):
    """Clarabel on min ½xᵀPx + qᵀx, A x + s = b, s ∈ cones, with a wall time limit; returns
    (solution, status string)."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.time_limit = float(time_limit_s)
    sol = clarabel.DefaultSolver(p_mat, q_vec, a_mat, b_vec, cones, settings).solve()
    return sol, str(sol.status)


def pair_normals(pos_i: np.ndarray, pos_j: np.ndarray, separation_m: float = 0.0) -> np.ndarray:
    """Unit normals n_k (steps, D) of the separating half-planes of eq. 7.10 (i minus j).

    From the relative position Δ at each step's chord midpoint. If the pair comes closer than
    1.5 separations, Δ is offset by one separation along the horizontal perpendicular of the
    relative velocity at the closest approach (pass on the right), so the normal turns smoothly
    around instead of flipping when the references cross.
    """
    d = 0.5 * ((pos_i[:-1] - pos_j[:-1]) + (pos_i[1:] - pos_j[1:]))
    dist = np.linalg.norm(d, axis=1)
    k = int(np.argmin(dist))
    if separation_m > 0 and dist[k] < 1.5 * separation_m:
        rel = (pos_i[k + 1] - pos_j[k + 1]) - (pos_i[k] - pos_j[k])
        perp = np.zeros(d.shape[1])
        perp[0], perp[1] = rel[1], -rel[0]
        if np.linalg.norm(perp) < 1e-9:  # no relative motion: push apart along Δ or x
            perp = d[k] if dist[k] > 1e-9 else np.eye(d.shape[1])[0]
        d = d + separation_m * perp / np.linalg.norm(perp)
    return d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]


def solve_corridor(refs: list[np.ndarray], rad_pts: list[np.ndarray], rad_mid: list[np.ndarray],
                   dt_s: float, v_max_m_s: float, a_max_m_s2: float, planner: str,
                   pairs: tuple[tuple[int, int], ...] = (), normals: list[np.ndarray] = (),
                   separation_m: float = 0.0, time_limit_s: float = 5.0,
                   halfspaces: tuple = ()):
    """Solve the corridor SOCP for references (n+1, D), radii at the samples (n+1,) and at the
    step midpoints (n,) in metres, one normal array (n, D) per pair, and per vehicle optional
    sample half-spaces (``halfspaces.SampleHalfspaces``, None or none: no rows).

    Returns (r, v, u lists per vehicle, status, objective). Raises ``Infeasible`` if Clarabel
    proves the problem infeasible.
    """
    n, dim = refs[0].shape[0] - 1, refs[0].shape[1]
    shape = get_problem(n, dim, dt_s, planner)
    nv, nc = len(refs), shape.n_cols
    offsets = [i * nc for i in range(nv)]
    a_mat, p_mat = _stacked(shape, nv)
    b_vec = np.concatenate([shape.rhs(ref, rad_pts[i], rad_mid[i], v_max_m_s, a_max_m_s2)
                            for i, ref in enumerate(refs)])
    q_vec = np.zeros(nv * nc)
    cones = shape.cones() * nv
    if pairs:  # n·(Δ at the three control points) ≥ sep as  −n·Δ + s = −sep, s ≥ 0
        rows = _pair_rows(shape, offsets, pairs, normals, dt_s, nv * nc)
        a_mat = sparse.vstack([a_mat, rows]).tocsc()
        b_vec = np.concatenate([b_vec, np.full(rows.shape[0], -separation_m)])
        cones = cones + [clarabel.NonnegativeConeT(rows.shape[0])]
    rows, b_rows = _halfspace_rows(shape, offsets, halfspaces, nv * nc)
    if rows is not None:  # n·r_k ≥ c as  −n·r_k + s = −c, s ≥ 0
        a_mat = sparse.vstack([a_mat, rows]).tocsc()
        b_vec = np.concatenate([b_vec, b_rows])
        cones = cones + [clarabel.NonnegativeConeT(rows.shape[0])]
    sol, status = clarabel_solve(p_mat, q_vec, a_mat, b_vec, cones, time_limit_s)
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible", "DualInfeasible"):
        raise Infeasible("corridor problem infeasible: the reference leaves too little room "
                         "(raise options.corridor_m, horizon_s or dt resolution)",
                         field="options.corridor_m")
    if status == "MaxTime":
        raise SolverTimeout("Clarabel hit its time limit", field="options.time_limit_s")
    if status not in ("Solved", "AlmostSolved"):
        raise SolverFailure(f"Clarabel stopped with status {status!r}", field="planner")
    x = np.asarray(sol.x)
    nr = (n + 1) * dim

    def val(veh: int, start: int, rows: int) -> np.ndarray:
        c = offsets[veh] + start
        return x[c:c + rows * dim].reshape(rows, dim).copy()

    rng = range(nv)
    us = [val(i, 2 * nr, n) for i in rng]
    obj = float(sum(objective_value(u, planner) for u in us))
    return ([val(i, 0, n + 1) for i in rng], [val(i, nr, n + 1) for i in rng], us,
            "optimal" if status == "Solved" else "optimal_inaccurate", obj)


def _pair_rows(shape: CorridorShape, offsets, pairs, normals, dt: float, n_cols: int):
    """Rows of −n_k·(r_i − r_j) at the step start, middle control point and end, per pair."""
    n, dim = shape.n, shape.dim
    data, ri, ci = [], [], []
    row = 0
    for (i, j), nrm in zip(pairs, normals, strict=True):
        for which in ("start", "mid", "end"):
            for k in range(n):
                for d in range(dim):
                    for veh, sign in ((i, -1.0), (j, 1.0)):
                        kk = k + 1 if which == "end" else k
                        data.append(sign * nrm[k, d])
                        ri.append(row + k)
                        ci.append(offsets[veh] + shape.col_r(kk, d))
                        if which == "mid":
                            data.append(sign * nrm[k, d] * dt / 2)
                            ri.append(row + k)
                            ci.append(offsets[veh] + shape.col_v(k, d))
            row += n
    return sparse.csc_matrix((data, (ri, ci)), shape=(row, n_cols))


def _halfspace_rows(shape: CorridorShape, offsets, halfspaces, n_cols: int):
    """(rows, b) of −n·r_k ≤ −c for every vehicle's sample half-spaces; (None, None) if none."""
    data, ri, ci, b = [], [], [], []
    row = 0
    for veh, hs in enumerate(halfspaces):
        if hs is None:
            continue
        for k, nrm, c in zip(hs.steps, hs.normals_m, hs.offsets_m, strict=True):
            for d in range(shape.dim):
                if nrm[d] != 0.0:
                    data.append(-float(nrm[d]))
                    ri.append(row)
                    ci.append(offsets[veh] + shape.col_r(int(k), d))
            b.append(-float(c))
            row += 1
    if not row:
        return None, None
    return sparse.csc_matrix((data, (ri, ci)), shape=(row, n_cols)), np.asarray(b)
