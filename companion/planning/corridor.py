"""Convex corridor problem of IRRTOPT* (thesis eq. 7.9) solved by Clarabel, built once per shape.

Per vehicle i and step k (frame: scenario local, m, s), with the δt double integrator of eq. 7.5,
rest to rest between the reference's ends, ‖v‖ ≤ v_max, ‖u‖ ≤ a_max, and the objective of the
variant (Σ‖u‖², or its first or second difference, u = 0 outside the horizon):

- corridor: ‖r_k − ref_k‖ ≤ ρ_k, and the middle Bézier control point of step k,
  r_k + v_k δt/2, lies within ρ_mid,k of the reference chord's midpoint. With ρ_k, ρ_k+1 and
  ρ_mid,k ≤ c_k − safety, c_k the exact clearance of the chord [ref_k, ref_k+1], the continuous
  motion over the step stays in the chord grown by ρ, so it keeps the safety distance
  (the printed eq. 7.9 bounds only the samples);
- formation (eq. 7.10 convexified): for each pair and step a separating half-plane with unit
  normal n_k taken from the references, n_k·(Δr) ≥ separation for the three relative control
  points.

The single-vehicle problem is built once per shape (steps, dimension, δt, objective) with cvxpy
Parameters for everything scenario-specific; a solve refills the parameters once per vehicle,
takes cvxpy's Clarabel data for each, stacks them block-diagonally and appends the pair
half-planes as plain rows, then calls Clarabel directly (same cones, with a time limit).
Half-planes as DPP parameters multiplying variables compiled far too slowly (7.8 s cold for 10
vehicles, 45 pairs); this way a formation costs one single-vehicle compilation per process.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import cvxpy as cp
import numpy as np
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones
from scipy import sparse

from companion.planning.errors import Infeasible, SolverFailure, SolverTimeout
from companion.planning.objectives import objective_expression, objective_value


@dataclass
class CorridorProblem:
    """A compiled corridor problem and its parameters (one shape)."""

    problem: cp.Problem
    r: list[cp.Variable]
    v: list[cp.Variable]
    u: list[cp.Variable]
    ref: list[cp.Parameter]
    ref_mid: list[cp.Parameter]
    rad: list[cp.Parameter]
    rad_mid: list[cp.Parameter]
    v_max: cp.Parameter
    a_max: cp.Parameter


_CACHE: dict[tuple, CorridorProblem] = {}


def _build(n_veh: int, n: int, dim: int, dt: float, planner: str) -> CorridorProblem:
    v_max, a_max = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
    rs, vs, us, refs, mids, rads, rmids, cons = [], [], [], [], [], [], [], []
    obj = 0
    for _ in range(n_veh):
        r, v, u = cp.Variable((n + 1, dim)), cp.Variable((n + 1, dim)), cp.Variable((n, dim))
        ref, mid = cp.Parameter((n + 1, dim)), cp.Parameter((n, dim))
        rad, rmid = cp.Parameter(n + 1, nonneg=True), cp.Parameter(n, nonneg=True)
        cons += [r[0] == ref[0], v[0] == 0, r[n] == ref[n], v[n] == 0,
                 r[1:] == r[:-1] + dt * v[:-1] + (dt * dt / 2) * u, v[1:] == v[:-1] + dt * u,
                 cp.norm(v, 2, axis=1) <= v_max, cp.norm(u, 2, axis=1) <= a_max,
                 cp.norm(r[1:-1] - ref[1:-1], 2, axis=1) <= rad[1:-1],
                 cp.norm(r[:-1] + (dt / 2) * v[:-1] - mid, 2, axis=1) <= rmid]
        obj = obj + objective_expression(u, planner)
        rs.append(r)
        vs.append(v)
        us.append(u)
        refs.append(ref)
        mids.append(mid)
        rads.append(rad)
        rmids.append(rmid)
    prob = cp.Problem(cp.Minimize(obj), cons)
    return CorridorProblem(prob, rs, vs, us, refs, mids, rads, rmids, v_max, a_max)


def get_problem(n_veh: int, n: int, dim: int, dt: float, planner: str) -> CorridorProblem:
    """The compiled problem of one shape, built on first use (cvxpy DPP: later calls only
    refill parameter values)."""
    key = (n_veh, n, dim, round(dt, 12), planner)
    if key not in _CACHE:
        _CACHE[key] = _build(n_veh, n, dim, dt, planner)
    return _CACHE[key]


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
                   separation_m: float = 0.0, time_limit_s: float = 5.0):
    """Solve the corridor SOCP for references (n+1, D), radii at the samples (n+1,) and at the
    step midpoints (n,) in metres, and one normal array (n, D) per pair.

    Returns (r, v, u lists per vehicle, status, objective). Raises ``Infeasible`` if Clarabel
    proves the problem infeasible.
    """
    n, dim = refs[0].shape[0] - 1, refs[0].shape[1]
    cp_ = get_problem(1, n, dim, dt_s, planner)
    blocks, offsets, off = [], [], 0
    for i, ref in enumerate(refs):  # one vehicle's data per parameter refill, block-stacked
        cp_.ref[0].value = ref
        cp_.ref_mid[0].value = 0.5 * (ref[:-1] + ref[1:])
        cp_.rad[0].value = np.maximum(rad_pts[i], 0.0)
        cp_.rad_mid[0].value = np.maximum(rad_mid[i], 0.0)
        cp_.v_max.value, cp_.a_max.value = v_max_m_s, a_max_m_s2
        data, _, _ = cp_.problem.get_problem_data(cp.CLARABEL)
        blocks.append((data["A"].copy(), np.array(data["b"]), np.array(data["c"]),
                       data["P"].copy(), dims_to_solver_cones(data["dims"])))
        offsets.append(off)
        off += data["A"].shape[1]
    cols = data["param_prob"].var_id_to_col  # the same columns for every vehicle's block
    a_mat = sparse.block_diag([b[0] for b in blocks], format="csc")
    p_mat = sparse.triu(sparse.block_diag([b[3] for b in blocks])).tocsc()
    b_vec = np.concatenate([b[1] for b in blocks])
    q_vec = np.concatenate([b[2] for b in blocks])
    cones = [c for b in blocks for c in b[4]]
    if pairs:  # n·(Δ at the three control points) ≥ sep as  −n·Δ + s = −sep, s ≥ 0
        rows = _pair_rows(cp_, cols, offsets, pairs, normals, n, dim, dt_s, off)
        a_mat = sparse.vstack([a_mat, rows]).tocsc()
        b_vec = np.concatenate([b_vec, np.full(rows.shape[0], -separation_m)])
        cones = cones + [clarabel.NonnegativeConeT(rows.shape[0])]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.time_limit = float(time_limit_s)
    sol = clarabel.DefaultSolver(p_mat, q_vec, a_mat, b_vec, cones, settings).solve()
    status = str(sol.status)
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible", "DualInfeasible"):
        raise Infeasible("corridor problem infeasible: the reference leaves too little room "
                         "(raise options.corridor_m, horizon_s or dt resolution)",
                         field="options.corridor_m")
    if status == "MaxTime":
        raise SolverTimeout("Clarabel hit its time limit", field="options.time_limit_s")
    if status not in ("Solved", "AlmostSolved"):
        raise SolverFailure(f"Clarabel stopped with status {status!r}", field="planner")
    x = np.asarray(sol.x)

    def val(var: cp.Variable, veh: int) -> np.ndarray:
        c = offsets[veh] + cols[var.id]
        return x[c:c + var.size].reshape(var.shape, order="F").copy()

    rng = range(len(refs))
    us = [val(cp_.u[0], i) for i in rng]
    obj = float(sum(objective_value(u, planner) for u in us))
    return ([val(cp_.r[0], i) for i in rng], [val(cp_.v[0], i) for i in rng], us,
            "optimal" if status == "Solved" else "optimal_inaccurate", obj)


def _pair_rows(cp_: CorridorProblem, cols, offsets, pairs, normals, n: int, dim: int,
               dt: float, n_cols: int):
    """Rows of −n_k·(r_i − r_j) at the step start, middle control point and end, per pair."""
    data, ri, ci = [], [], []
    row = 0
    for (i, j), nrm in zip(pairs, normals, strict=True):
        for which in ("start", "mid", "end"):
            for k in range(n):
                for d in range(dim):
                    for veh, sign in ((i, -1.0), (j, 1.0)):
                        kk = k + 1 if which == "end" else k
                        base_r = offsets[veh] + cols[cp_.r[0].id] + d * (n + 1) + kk
                        data.append(sign * nrm[k, d])
                        ri.append(row + k)
                        ci.append(base_r)
                        if which == "mid":
                            data.append(sign * nrm[k, d] * dt / 2)
                            ri.append(row + k)
                            ci.append(offsets[veh] + cols[cp_.v[0].id] + d * (n + 1) + k)
            row += n
    return sparse.csc_matrix((data, (ri, ci)), shape=(row, n_cols))
