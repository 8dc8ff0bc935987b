"""OPTACC family (thesis eq. 7.7-7.8, 7.10-7.12): mixed-integer planning solved by SCIP via cvxpy.

Model, per vehicle i, steps k = 0..N-1 of δt (frame: scenario local x east, y north, z up, m):

- discrete double integrator (eq. 7.5): r_{k+1} = r_k + δt v_k + δt²/2 u_k, v_{k+1} = v_k + δt u_k,
  at rest at start and goal (fixed final state);
- ‖v_k‖ ≤ v_max, ‖u_k‖ ≤ a_max as exact second-order cones;
- objective Σ‖u_k‖² (OPTACC), Σ‖u_k − u_{k−1}‖² (OPTDACC) or Σ‖u_{k+1} − 2u_k + u_{k−1}‖²
  (OPTDDACC), with u = 0 before the start and after the goal (the vehicle hovers there).

Obstacle and pair avoidance differ from the printed eq. 7.7 on purpose. The thesis constrains the
sample points only and inflates the box by v_max·δt·sin(π/4)/2 so that chords between samples do
not cut a corner. Here, per step k, the three Bézier control points of the exact quadratic motion
over [t_k, t_{k+1}] — r_k, r_k + v_k δt/2 and r_{k+1} — must lie in one common half-space outside
the obstacle grown by the safety distance; the curve lies in their convex hull, so the continuous
motion is safe and no δt-dependent margin is needed. The same holds for the relative motion of a
pair, with the four half-planes of eq. 7.10 at the scenario's separation distance. For δt > 0.5 s
each step is split into pieces (de Casteljau) that each choose their half-space, which removes
most of the conservatism of one half-space per long step (``options.optacc_substeps``).

Binaries only exist where they can matter: a step's reachable set (the lens of points reachable
from the start and able to reach the goal in time under v_max, a_max, rest to rest) is compared
with each obstacle's and pair's half-spaces; big-M of each is its largest violation inside that
set (arena-sized, never 1e6), and half-spaces that cannot hold there are dropped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np

from companion.planning.checks import check_scenario
from companion.planning.errors import Infeasible, PlanningError, SolverFailure, SolverTimeout
from companion.planning.facets import inner_facets, outer_facets, sample_facets
from companion.planning.formation import plan_irrtopt
from companion.planning.objectives import epigraph_objective, objective_value
from companion.planning.result import PlanResult, discrete_cost, held_trajectory
from companion.planning.scenario import Scenario
from companion.planning.scip import quiet_stderr, solve_scip

# Measured on the thesis scene at δt = 0.2 s (medians over constraint orderings): SCIP's MPEC
# heuristic took half the solve time and never found the incumbent (subnlp does); capping root
# separation rounds at 3 halves the rest (the outer-approximation cuts stall early anyway).
SCIP_TUNING = {"heuristics/mpec/freq": -1, "separating/maxroundsroot": 3}


def reach_from_rest_m(t_s: float, v_max: float, a_max: float) -> float:
    """Farthest distance (m) from a rest point after t_s under |v| ≤ v_max, |a| ≤ a_max."""
    t_s = max(0.0, t_s)
    if t_s <= v_max / a_max:
        return 0.5 * a_max * t_s * t_s
    return v_max * t_s - v_max * v_max / (2.0 * a_max)


@dataclass(frozen=True)
class StepRegion:
    """Two balls (centre, radius m) whose intersection contains all control points of one
    vehicle's step: reachable from the start and able to reach the goal in time."""

    balls: tuple[tuple[np.ndarray, float], ...]

    def max_dot(self, n: np.ndarray) -> float:
        """Exact support function max n·x over the intersection of the two balls (a lens)."""
        (c1, r1), (c2, r2) = self.balls
        x1, x2 = c1 + r1 * n, c2 + r2 * n
        cands = []
        if np.linalg.norm(x1 - c2) <= r2:
            cands.append(float(n @ x1))
        if np.linalg.norm(x2 - c1) <= r1:
            cands.append(float(n @ x2))
        if cands:
            return max(cands)
        d = float(np.linalg.norm(c2 - c1))
        if d < 1e-12:
            return float(n @ c1) + min(r1, r2)
        e = (c2 - c1) / d
        a = (d * d + r1 * r1 - r2 * r2) / (2 * d)
        rho = np.sqrt(max(r1 * r1 - a * a, 0.0))  # the spheres' intersection circle
        return float(n @ (c1 + a * e)) + rho * float(np.linalg.norm(n - (n @ e) * e))

    def min_dot(self, n: np.ndarray) -> float:
        return -self.max_dot(-n)


def step_regions(sc: Scenario, start: np.ndarray, goal: np.ndarray) -> list[StepRegion]:
    """Reachability regions of each step k (from the start after t_{k+1}, to the goal from t_k)."""
    v, a, dt, n = sc.limits.v_max_m_s, sc.limits.a_max_m_s2, sc.dt_s, sc.n_steps
    pad = v * dt / 2.0  # the middle control point is up to |v|δt/2 off the curve
    out = []
    for k in range(n):
        ra = reach_from_rest_m((k + 1) * dt, v, a) + pad
        rb = reach_from_rest_m(sc.horizon_s - k * dt, v, a) + pad
        out.append(StepRegion(((start, ra), (goal, rb))))
    return out


def _pair_bounds(ri: StepRegion, rj: StepRegion, n: np.ndarray) -> tuple[float, float]:
    """Bounds on n·(r_i − r_j) over the two regions."""
    return ri.max_dot(n) - rj.min_dot(n), ri.min_dot(n) - rj.max_dot(n)


def _bezier_coefficients(dt: float, substeps: int) -> list[list[tuple[float, float]]]:
    """(c_v, c_u) of the 3 Bézier control points r_k + c_v v_k + c_u u_k of each of ``substeps``
    equal pieces of r(τ) = r_k + v_k τ + u_k τ²/2 over one step: P0 = r(a),
    P1 = r(a) + v(a)(b−a)/2, P2 = r(b)."""
    h = dt / substeps
    out = []
    for s in range(substeps):
        a = s * h
        out.append([(a, a * a / 2), (a + h / 2, a * a / 2 + a * h / 2),
                    (a + h, (a + h) ** 2 / 2)])
    return out


class _Rows:
    """Disjunction rows n·q − M z ≥ h − M collected as sparse triplets, so the whole model has
    a handful of cvxpy constraints (cvxpy compiles 100s of small ones ~10× slower)."""

    def __init__(self, n: int, dim: int):
        self.n, self.dim = n, dim
        self.trip: dict[tuple[int, int], list[list]] = {}
        self.rhs: list[float] = []
        self.z_rows: list[int] = []
        self.z_cols: list[int] = []
        self.z_vals: list[float] = []
        self.groups: list[list[int]] = []
        self.n_z = 0

    def _coef(self, veh: int, kind: int, k: int, d: int, val: float, row: int) -> None:
        if val != 0.0:
            rows = self.n + (0 if kind == 2 else 1)
            self.trip.setdefault((veh, kind), [[], [], []])
            t = self.trip[(veh, kind)]
            t[0].append(row)
            t[1].append(d * rows + k)
            t[2].append(val)

    def disjunction(self, signs: list[tuple[int, float]], k: int, pieces, cands) -> int:
        """For every piece, some candidate half-space holds at all its 3 control points."""
        used = 0
        for piece in pieces:
            zs = list(range(self.n_z, self.n_z + len(cands))) if len(cands) > 1 else [None]
            for zi, (nv, h, m) in zip(zs * (1 if zs[0] is not None else len(cands)), cands,
                                      strict=False):
                for cv, cu in piece:
                    row = len(self.rhs)
                    for veh, sg in signs:
                        for d in range(self.dim):
                            self._coef(veh, 0, k, d, sg * nv[d], row)
                            self._coef(veh, 1, k, d, sg * cv * nv[d], row)
                            self._coef(veh, 2, k, d, sg * cu * nv[d], row)
                    if zi is None:
                        self.rhs.append(h)
                    else:
                        self.rhs.append(h - m)
                        self.z_rows.append(row)
                        self.z_cols.append(zi)
                        self.z_vals.append(-m)
            if zs[0] is not None:
                self.groups.append(zs)
                self.n_z += len(cands)
                used += len(cands)
        return used

    def constraints(self, rs, vs, us, z_fixed: np.ndarray | None = None) -> list:
        """The rows as cvxpy constraints; with ``z_fixed`` the binaries are constants (a convex
        problem: one face per piece)."""
        if not self.rhs:
            return []
        from scipy import sparse

        m = len(self.rhs)
        expr = 0
        self.mats = []
        for (veh, kind), (ri, ci, val) in self.trip.items():
            var = (rs, vs, us)[kind][veh]
            mat = sparse.csr_matrix((val, (ri, ci)), shape=(m, var.size))
            self.mats.append((mat, var))
            expr = expr + mat @ cp.vec(var, order="F")
        cons = []
        if self.n_z:
            zmat = sparse.csr_matrix((self.z_vals, (self.z_rows, self.z_cols)),
                                     shape=(m, self.n_z))
            if z_fixed is not None:
                expr = expr + zmat @ z_fixed
            else:
                self.z = cp.Variable(self.n_z, boolean=True)
                expr = expr + zmat @ self.z
                g_rows = [g for g, grp in enumerate(self.groups) for _ in grp]
                g_cols = [c for grp in self.groups for c in grp]
                cons.append(sparse.csr_matrix((np.ones(len(g_cols)), (g_rows, g_cols)),
                                              shape=(len(self.groups), self.n_z)) @ self.z >= 1)
        cons.append(expr >= np.asarray(self.rhs))
        return cons

    def choose(self, values: dict) -> np.ndarray:
        """One face per disjunction for given trajectories (cvxpy variable -> value): the one
        whose rows have the largest smallest slack."""
        lhs = sum(mat @ np.asarray(values[var]).ravel(order="F") for mat, var in self.mats)
        h = np.asarray(self.rhs).copy()
        h[self.z_rows] -= np.asarray(self.z_vals)  # binary rows: h − M + M
        slack = lhs - h
        by_col: dict[int, float] = {}
        for row, col in zip(self.z_rows, self.z_cols, strict=True):
            by_col[col] = min(by_col.get(col, np.inf), slack[row])
        z0 = np.zeros(self.n_z)
        for grp in self.groups:
            z0[max(grp, key=lambda c: by_col.get(c, -np.inf))] = 1.0
        return z0


def _reach_box(regions, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per step (m): the axis-aligned box around each step's reachable set, the
    tightest of its balls; implied by the limits, it tightens the relaxation."""
    lo = np.array([[max(c[d] - rad for c, rad in g.balls) for d in range(dim)] for g in regions])
    hi = np.array([[min(c[d] + rad for c, rad in g.balls) for d in range(dim)] for g in regions])
    return lo, hi


def _reachable_faces(region, faces, vehicle_id: object, t_s: float) -> list | None:
    """The obstacle faces a step's reachable set can lie outside of, with their big-M (None:
    the whole set is outside one of them, nothing to decide); Infeasible naming the time when
    it can be outside of none."""
    cands = _candidates(region.max_dot, region.min_dot, faces)
    if cands is not None and not cands:
        raise Infeasible(f"vehicle {vehicle_id}: obstacle blocks the reachable set at "
                         f"t={t_s:.2f} s", field="obstacles")
    return cands


def _candidates(region_max, region_min, faces):
    """Half-spaces that can hold somewhere in the region, with their big-M; None if one holds
    everywhere (nothing to decide)."""
    cands = [(nv, h, h - region_min(nv)) for nv, h in faces if region_max(nv) >= h]
    if any(m <= 0 for _, _, m in cands):
        return None
    return cands


# Thesis scene, δt 0.5, continuous: pieces 0.5 s / 1 corner facet 11.112; 0.25 s / 1: 11.112;
# 0.125 s / 1: 10.942; 0.25 s / 3: 10.932 (138 binaries); 0.125 s / 3: 10.929 (276 binaries);
# lower bound with 8 checks per step: 10.879.
CONTINUOUS_PIECE_S = 0.25  # continuous: longest piece whose 3 control points share a facet
CORNER_FACETS = 3  # continuous: extra supporting facets per rounded box corner (22.5° apart)
# Formations (binaries grow with vehicles × pieces × facets): half-step pieces, one 45° facet
# per corner; their reported bound and gap say how far from the continuous optimum they are.
FORMATION_PIECE_S, FORMATION_CORNER_FACETS = 0.5, 1
BOUND_CHECK_S = 0.125  # lower-bound model: clearance checks at most this far apart (s) ...
BOUND_CHECKS = 4  # ... and at least this many per step
BOUND_CORNER_CHORDS = 2  # lower-bound model: chords per rounded box corner
BOUND_SIDES = 16  # lower-bound model: sides of the polygon inscribed in a grown circle


def sample_regions(sc: Scenario, start: np.ndarray, goal: np.ndarray) -> list[StepRegion]:
    """Reachability region of sample k = 0..N (from the start in t_k, to the goal in T − t_k)."""
    v, a, dt, n = sc.limits.v_max_m_s, sc.limits.a_max_m_s2, sc.dt_s, sc.n_steps
    return [StepRegion(((start, reach_from_rest_m(k * dt, v, a)),
                        (goal, reach_from_rest_m(sc.horizon_s - k * dt, v, a))))
            for k in range(n + 1)]


def _obstacle_plan(sc: Scenario, mode: str):
    """(facets per obstacle, pieces of a step, whether the pieces are samples) of ``mode``:
    ``samples`` (eq. 7.8 at r_k), ``continuous`` (Bézier pieces in supporting facets, an upper
    bound), ``bound`` (BOUND_CHECKS points per step in inscribed facets, a relaxation)."""
    d, sides, dt = sc.safety_distance_m, sc.options.polygon_sides, sc.dt_s
    if mode == "samples":
        return [sample_facets(o, d, sides) for o in sc.obstacles], [[(0.0, 0.0)]], True
    if mode == "bound":
        m = max(BOUND_CHECKS, int(np.ceil(dt / BOUND_CHECK_S - 1e-9)))
        taus = [dt * j / m for j in range(m)]
        return ([inner_facets(o, d, BOUND_SIDES, BOUND_CORNER_CHORDS) for o in sc.obstacles],
                [[(t, t * t / 2)] for t in taus], False)
    piece_s, corner = (CONTINUOUS_PIECE_S, CORNER_FACETS) if len(sc.vehicles) == 1 else \
        (FORMATION_PIECE_S, FORMATION_CORNER_FACETS)
    substeps = sc.options.optacc_substeps or max(1, int(np.ceil(dt / piece_s - 1e-9)))
    return ([outer_facets(o, d, sides if len(sc.vehicles) > 1 else max(sides, 16), corner)
             for o in sc.obstacles], _bezier_coefficients(dt, substeps), False)


def build_optacc(sc: Scenario, mode: str | None = None) -> OptaccModel:
    """Build the cvxpy problem of OPTACC / OPTDACC / OPTDDACC for every vehicle of ``sc``;
    ``mode`` (default: ``sc.clearance``) as in ``_obstacle_plan``."""
    mode = mode or sc.clearance
    dim, n, dt = sc.dim, sc.n_steps, sc.dt_s
    vmax, amax = sc.limits.v_max_m_s, sc.limits.a_max_m_s2
    rs, vs, us, cons, objective = [], [], [], [], 0
    regions = []
    n_bin = n_pruned = 0
    obstacle_faces, pieces, at_samples = _obstacle_plan(sc, mode)
    rows = _Rows(n, dim)
    for i, spec in enumerate(sc.vehicles):
        r, v, u = cp.Variable((n + 1, dim)), cp.Variable((n + 1, dim)), cp.Variable((n, dim))
        rs.append(r)
        vs.append(v)
        us.append(u)
        cons += [r[0] == spec.start, v[0] == 0, r[n] == spec.goal, v[n] == 0,
                 r[1:] == r[:-1] + dt * v[:-1] + (dt * dt / 2) * u, v[1:] == v[:-1] + dt * u,
                 cp.norm(v, 2, axis=1) <= vmax, cp.norm(u, 2, axis=1) <= amax]
        objective = objective + epigraph_objective(u, sc.planner, cons)
        reg = step_regions(sc, spec.start, spec.goal)
        regions.append(reg)
        lo, hi = _reach_box(reg, dim)
        cons += [r[1:] >= lo, r[1:] <= hi]  # implied by the limits; tightens the relaxation
        where = sample_regions(sc, spec.start, spec.goal) if at_samples else reg
        for k in range(1, n) if at_samples else range(n):
            for faces in obstacle_faces:
                if faces is None:  # bound model, no inscribed polygon (3D): dropped, still a
                    continue  # relaxation
                cands = _reachable_faces(where[k], faces, spec.id, k * dt)
                if cands is None:
                    continue
                n_bin += rows.disjunction([(i, 1.0)], k, pieces, cands)
                n_pruned += len(faces) - len(cands)
    if len(sc.vehicles) > 1:  # axis half-spaces have no corners to round: half steps do
        pair_pieces = _bezier_coefficients(dt, sc.options.optacc_substeps
                                           or max(1, int(np.ceil(dt / 0.5 - 1e-9))))
        sep = float(sc.separation_m or 0.0)
        axes = [(np.eye(dim)[d] * s, sep) for d in range(dim) for s in (1.0, -1.0)]
        for i in range(len(sc.vehicles)):
            for j in range(i + 1, len(sc.vehicles)):
                for k in range(n):
                    ri, rj = regions[i][k], regions[j][k]
                    cands = _candidates(lambda nv, ri=ri, rj=rj: _pair_bounds(ri, rj, nv)[0],
                                        lambda nv, ri=ri, rj=rj: _pair_bounds(ri, rj, nv)[1],
                                        axes)
                    if cands is None:
                        continue
                    if not cands:
                        raise Infeasible(f"vehicles {sc.vehicles[i].id}, {sc.vehicles[j].id} "
                                         "cannot keep separation", field="separation_m")
                    n_bin += rows.disjunction([(i, 1.0), (j, -1.0)], k, pair_pieces, cands)
    prob = cp.Problem(cp.Minimize(objective), cons + rows.constraints(rs, vs, us))
    return OptaccModel(prob, rs, vs, us, {"binaries": n_bin, "half_spaces_pruned": n_pruned,
                                          "model": mode}, rows, cons, objective)


@dataclass
class OptaccModel:
    """The OPTACC problem and what the warm start needs to rebuild it with fixed binaries."""

    problem: cp.Problem
    r: list
    v: list
    u: list
    info: dict
    rows: _Rows
    base_constraints: list
    objective: cp.Expression


def warm_start(sc: Scenario, m: OptaccModel, deadline: float | None = None) -> dict | None:
    """A feasible OPTACC point for SCIP from IRRTOPTACC: its trajectories pick one face per
    disjunction, the convex problem with those faces fixed is solved by Clarabel. None when
    any step fails (it is only a hint). Used for formations, where SCIP's own heuristics find
    poor incumbents late."""
    try:
        res = plan_irrtopt(replace(sc, planner="irrtoptacc"))
    except PlanningError:
        return None
    guess = {}
    for tr, r, v, u in zip(res.vehicles, m.r, m.v, m.u, strict=True):
        guess.update({r: tr.position_m, v: tr.velocity_m_s, u: tr.acceleration_m_s2[:-1]})
    if not m.rows.n_z:
        return guess
    left = float(sc.options.time_limit_s) if deadline is None else deadline - time.perf_counter()
    if left < 0.1 * float(sc.options.time_limit_s):
        return None  # no time for the fixed-face problem: SCIP gets what is left
    z0 = m.rows.choose(guess)
    fixed = cp.Problem(cp.Minimize(m.objective),
                       m.base_constraints + m.rows.constraints(m.r, m.v, m.u, z_fixed=z0))
    try:
        fixed.solve(solver=cp.CLARABEL, time_limit=left)
    except cp.error.SolverError:
        return None
    if fixed.status != cp.OPTIMAL:
        return None
    warm = {var: var.value for var in (*m.r, *m.v, *m.u)}
    warm[m.rows.z] = z0
    return warm


def _dual_bound(model) -> float | None:
    b = float(model.getDualbound())
    return None if abs(b) >= 1e19 else b


def continuous_bound(sc: Scenario, deadline: float) -> tuple[float | None, dict]:
    """A proven lower bound on the continuous-clearance optimum: SCIP's dual bound of the
    relaxation that only asks ``BOUND_CHECKS`` points per step to lie in facets of polygons
    inscribed in each obstacle's d-neighbourhood (pairs dropped). None if SCIP found none."""
    try:
        m = build_optacc(replace(sc, separation_m=None) if len(sc.vehicles) > 1 else sc, "bound")
    except Infeasible:
        return None, {}
    params = {"limits/gap": float(sc.options.mip_gap), **SCIP_TUNING}
    with quiet_stderr():
        model = solve_scip(m.problem, params, None, deadline=deadline)
    return _dual_bound(model), {"bound_model_status": model.getStatus(),
                                "bound_model_binaries": m.info["binaries"],
                                "bound_model_time_s": float(model.getSolvingTime())}


def _plan_samples_bnb(sc: Scenario, t0: float) -> PlanResult | None:
    """One vehicle, ``clearance: "samples"``: eq. 7.8 by ``bnb.solve_samples_bnb``; None when it
    found nothing in time (SCIP then gets the rest of the time limit)."""
    from companion.planning.bnb import solve_samples_bnb

    spec = sc.vehicles[0]
    reg = step_regions(sc, spec.start, spec.goal)
    lo, hi = _reach_box(reg, sc.dim)
    where = sample_regions(sc, spec.start, spec.goal)
    disj = {}
    for j, o in enumerate(sc.obstacles):
        faces = sample_facets(o, sc.safety_distance_m, sc.options.polygon_sides)
        for k in range(1, sc.n_steps):
            cands = _reachable_faces(where[k], faces, spec.id, k * sc.dt_s)
            if cands is not None:
                disj[(k, j)] = cands
    lim = sc.limits
    res = solve_samples_bnb(spec.start, spec.goal, sc.n_steps, sc.dt_s, lim.v_max_m_s,
                            lim.a_max_m_s2, sc.planner, disj, lo, hi, float(sc.options.mip_gap),
                            t0 + 0.5 * float(sc.options.time_limit_s))
    if res is None or not res.proven:
        return None
    trs = (held_trajectory(spec.id, sc.dt_s, res.r, res.v, res.u),)
    checked = check_scenario(trs, sc)
    obj = objective_value(res.u, sc.planner)
    info = {"model": "samples", "solver": "branch and bound (Clarabel nodes)",
            "disjunctions": len(disj), "nodes": res.nodes, "objective": obj, "warm_start": False}
    return PlanResult("optimal", sc.planner, discrete_cost([res.u]), time.perf_counter() - t0,
                      trs, gap=max(0.0, (obj - res.bound) / obj) if obj > 0 else 0.0, info=info,
                      bound=res.bound, **checked.result_fields())


def plan_optacc(sc: Scenario) -> PlanResult:
    """Solve OPTACC / OPTDACC / OPTDDACC for every vehicle jointly; checked ``PlanResult``.

    ``clearance: "samples"``: the model is eq. 7.8 itself, SCIP's proof is the proof.
    ``"continuous"``: the Bézier-piece model is a restriction (its optimum is an upper bound);
    a relaxation (``continuous_bound``) gets the last 40 % of ``time_limit_s`` (if at least a
    quarter is left) and gives the reported ``bound``; ``optimal`` only when the two meet within
    ``mip_gap``, which dense relaxations rarely allow: expect ``feasible`` with a gap ≈ 1 %.
    """
    t0 = time.perf_counter()
    if sc.clearance == "samples" and len(sc.vehicles) == 1 and sc.obstacles:
        done = _plan_samples_bnb(sc, t0)
        if done is not None:
            return done
    limit = float(sc.options.time_limit_s)
    relax = sc.clearance == "continuous" and bool(sc.obstacles)
    m = build_optacc(sc)
    prob, rs, vs, us, info = m.problem, m.r, m.v, m.u, m.info
    # IRRTOPT* warm start: formations, and continuous mode (SCIP alone often finds nothing in
    # time); one vehicle in samples mode solves faster without it (thesis δt 0.2: 1.6 vs 3.7 s)
    warm = warm_start(sc, m, t0 + limit) if len(sc.vehicles) > 1 or (
        m.rows.n_z and sc.clearance == "continuous") else None
    info["warm_start"] = warm is not None
    params = {"limits/gap": float(sc.options.mip_gap), **SCIP_TUNING}
    with quiet_stderr():  # SCIP gets what is left of time_limit_s after building and warm start
        model = solve_scip(prob, params, warm, deadline=t0 + (0.6 if relax else 1.0) * limit)
    scip_status = model.getStatus()
    if scip_status == "infeasible":
        raise Infeasible("SCIP proved the OPTACC problem infeasible (horizon, limits, obstacles "
                         "or separation)", field="horizon_s")
    bound = _dual_bound(model)
    if model.getNSols() > 0:
        solved = scip_status in ("optimal", "gaplimit")
    elif warm is not None and scip_status == "timelimit":
        for var, value in warm.items():  # the warm start is OPTACC-feasible: return it
            var.value = value
        solved = False
        info["from_warm_start"] = True
    elif scip_status == "timelimit":
        raise SolverTimeout(f"SCIP found no solution within {limit} s",
                            field="options.time_limit_s")
    else:
        raise SolverFailure(f"SCIP stopped with status {scip_status!r}", field="planner")
    obj = float(sum(objective_value(u.value, sc.planner) for u in us))
    info.update({"scip_status": scip_status, "objective": obj,
                 "scip_solve_time_s": float(model.getSolvingTime()),
                 "nodes": int(model.getNNodes())})
    if relax:  # the model's own dual bound holds for the restriction only
        info["restricted_model_bound"] = bound
        bound = None
        if t0 + limit - time.perf_counter() > 0.25 * limit:  # else no time left to prove one
            bound, more = continuous_bound(sc, t0 + limit)
            info.update(more)
    gap = None if bound is None or obj <= 0 else max(0.0, (obj - bound) / obj)
    if bound is None and obj <= 1e-12:
        gap = 0.0
    status = "optimal" if solved and gap is not None and gap <= sc.options.mip_gap + 1e-9 \
        else "feasible"
    trs = tuple(held_trajectory(spec.id, sc.dt_s, r.value, v.value, u.value)
                for spec, r, v, u in zip(sc.vehicles, rs, vs, us, strict=True))
    checked = check_scenario(trs, sc)
    return PlanResult(status, sc.planner, discrete_cost([u.value for u in us]),
                      time.perf_counter() - t0, trs, gap=gap, info=info, bound=bound,
                      **checked.result_fields())
