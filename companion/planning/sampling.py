"""IRRT* reference paths (thesis eq. 7.9, first stage): OMPL Informed RRT* + exact segment checks.

Frame: scenario local x east, y north, z up (m). OMPL only sees a point validity callback on the
obstacles grown by ``clearance_m + h/2``, h being the distance between the states its discrete
motion check tests: any point of a checked motion is within h/2 of a valid state, so OMPL's paths
keep ``clearance_m`` even between its checks. Every segment is then verified exactly anyway
(``geometry.segment_hits_inflated``), and the path is shortcut greedily with the same exact test.

The path is then pulled taut in its homotopy class (``tighten``); ``side_candidates`` offers the
other classes around the blocking obstacles. The rest-to-rest time law turns a path into
δt-spaced reference samples compatible with the limits: the minimum-energy arc-length profile of
the discrete double integrator under v_max and a_max.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from companion.planning.errors import Infeasible, InvalidInput, SolverTimeout, Unreachable
from companion.planning.geometry import (
    Box,
    Circle,
    Obstacle,
    box2_distance,
    point_segment_distance2,
    segment_hits_inflated,
)

_SEEDED: list[int] = []
CHECK_STEP_M = 0.1  # spacing of OMPL's discrete motion checks (m); paths keep h/2 extra
ITERATION_EXTENSIONS = 16  # iteration budgets: at most this many more while no path exists
TIGHTEN_CHECKS = 200  # exact segment tests of one elastic-band tightening, at most


def seed_once(seed: int) -> None:
    """Seed OMPL's RNG once per process (OMPL refuses to reseed after its first sampler)."""
    from ompl import util as ou

    if not _SEEDED:
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        ou.RNG.setSeed(int(seed))
        _SEEDED.append(int(seed))


def reseed(seed: int) -> None:
    """Reseed OMPL's seed generator now (iteration budgets): the RNGs a planner creates after
    this draw the same streams in any process, whatever ran before (OMPL logs an error that
    reseeding is late and does reseed; the log is silenced around it)."""
    from ompl import util as ou

    seed_once(seed)
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(max(1, int(seed)))
    finally:
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)


def _fast_point_test(obs: Obstacle, d: float):
    """Plain-float closure 'is p strictly within d of obs' (same sets as point_inside_inflated);
    OMPL calls it for every sample, so no numpy here."""
    d = max(float(d), 1e-9)
    d2 = d * d
    if isinstance(obs, Box):
        lo, hi = obs.min_m, obs.max_m

        def box(p) -> bool:
            acc = 0.0
            for x, a, b in zip(p, lo, hi, strict=False):
                e = a - x if x < a else x - b if x > b else 0.0
                acc += e * e
                if acc >= d2:
                    return False
            return True
        return box
    cx, cy = obs.center_m
    r2 = (obs.radius_m + d) ** 2
    if isinstance(obs, Circle):
        return lambda p: (p[0] - cx) ** 2 + (p[1] - cy) ** 2 < r2
    z0, z1 = obs.z_min_m - d, obs.z_max_m + d
    return lambda p: z0 < p[2] < z1 and (p[0] - cx) ** 2 + (p[1] - cy) ** 2 < r2


def _validity_checker(obstacles: tuple[Obstacle, ...], d: float, dim: int):
    """OMPL's state validity callback: no obstacle within ``d`` of the state. In 2D boxes and
    circles are flattened into float tuples tested inline (OMPL calls this tens of thousands of
    times per plan); otherwise the per-obstacle closures of ``_fast_point_test``."""
    if dim == 2 and all(isinstance(o, Box | Circle) for o in obstacles):
        d = max(float(d), 1e-9)
        d2 = d * d
        boxes = tuple((o.min_m[0], o.min_m[1], o.max_m[0], o.max_m[1]) for o in obstacles
                      if isinstance(o, Box))
        circles = tuple((o.center_m[0], o.center_m[1], (o.radius_m + d) ** 2)
                        for o in obstacles if isinstance(o, Circle))

        def valid2(s) -> bool:
            x, y = s[0], s[1]
            for x0, y0, x1, y1 in boxes:
                ex = x0 - x if x < x0 else x - x1 if x > x1 else 0.0
                ey = y0 - y if y < y0 else y - y1 if y > y1 else 0.0
                if ex * ex + ey * ey < d2:
                    return False
            return all((x - cx) ** 2 + (y - cy) ** 2 >= r2 for cx, cy, r2 in circles)
        return valid2
    tests = [_fast_point_test(o, d) for o in obstacles]

    def valid(s) -> bool:
        p = [s[i] for i in range(dim)]
        return not any(t(p) for t in tests)
    return valid


def _box2_segment_test(obs: Box, d: float):
    """'Segment (p, q) comes closer than d to the 2D box', unrolled floats: a slab test on the
    box grown by d (a superset), the exact distance only when that is hit."""
    x0, y0 = obs.min_m[0] - d, obs.min_m[1] - d
    x1, y1 = obs.max_m[0] + d, obs.max_m[1] + d
    lo, hi = obs.min_m, obs.max_m

    def box2(p, q) -> bool:
        px, py = p[0], p[1]
        ex, ey = q[0] - px, q[1] - py
        t0, t1 = 0.0, 1.0
        for a, b, x, e in ((x0, x1, px, ex), (y0, y1, py, ey)):
            if -1e-12 < e < 1e-12:
                if x < a or x > b:
                    return False
                continue
            u, w = (a - x) / e, (b - x) / e
            if u > w:
                u, w = w, u
            t0, t1 = max(t0, u), min(t1, w)
            if t0 > t1:
                return False
        return box2_distance(lo, hi, p, q) < d
    return box2


@functools.lru_cache(maxsize=64)
def _segment_tests(obstacles: tuple[Obstacle, ...], d: float):
    """Per-obstacle closures 'segment (p, q) comes closer than d', plain floats on the common
    path; exact (they defer to geometry's exact distance whenever the grown bounds are hit)."""
    d = max(float(d), 1e-9)
    tests = []
    for obs in obstacles:
        if isinstance(obs, Circle):
            cx, cy = obs.center_m
            rr = obs.radius_m + d

            def circle(p, q, cx=cx, cy=cy, rr=rr) -> bool:
                return point_segment_distance2(cx, cy, p, q) < rr
            tests.append(circle)
        elif isinstance(obs, Box) and obs.dim == 2:
            tests.append(_box2_segment_test(obs, d))
        elif isinstance(obs, Box):  # 3D (2D boxes take the unrolled test above)
            lo = [a - d for a in obs.min_m]
            hi = [b + d for b in obs.max_m]

            def box(p, q, lo=lo, hi=hi, obs=obs, d=d) -> bool:
                t0, t1 = 0.0, 1.0
                for a, b, x, y in zip(lo, hi, p, q, strict=False):
                    e = y - x
                    if abs(e) < 1e-12:
                        if x < a or x > b:
                            return False
                        continue
                    u, w = (a - x) / e, (b - x) / e
                    if u > w:
                        u, w = w, u
                    t0, t1 = max(t0, u), min(t1, w)
                    if t0 > t1:
                        return False
                return segment_hits_inflated(obs, np.asarray(p), np.asarray(q), d)
            tests.append(box)
        else:
            tests.append(lambda p, q, obs=obs, d=d: segment_hits_inflated(
                obs, np.asarray(p), np.asarray(q), d))
    return tuple(tests)


def segment_free(obstacles: tuple[Obstacle, ...], p: np.ndarray, q: np.ndarray,
                 clearance_m: float) -> bool:
    """Exact: the segment [p, q] keeps at least ``clearance_m`` from every obstacle."""
    pl, ql = [float(x) for x in p], [float(x) for x in q]
    return not any(t(pl, ql) for t in _segment_tests(tuple(obstacles), float(clearance_m)))


def path_free(obstacles: tuple[Obstacle, ...], path: np.ndarray, clearance_m: float) -> bool:
    return all(segment_free(obstacles, path[k], path[k + 1], clearance_m)
               for k in range(len(path) - 1))


def shortcut(obstacles: tuple[Obstacle, ...], path: np.ndarray, clearance_m: float) -> np.ndarray:
    """Greedy exact shortcutting: from each kept vertex jump to the farthest visible vertex."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not segment_free(obstacles, path[i], path[j], clearance_m):
            j -= 1
        out.append(path[j])
        i = j
    return np.asarray(out)


def irrt_star_path(start: np.ndarray, goal: np.ndarray, obstacles: tuple[Obstacle, ...],
                   clearance_m: float, lo: np.ndarray, hi: np.ndarray, time_s: float,
                   seed: int = 1, max_time_s: float = 1.0, iterations: int = 0,
                   taut: bool = True) -> np.ndarray:
    """Informed RRT* shortest path (K, D) from start to goal keeping ``clearance_m`` (exactly).

    ``lo``/``hi`` bound the sampling box (m); OMPL's budget is ``iterations`` planner
    iterations when > 0 (OMPL reseeded with ``seed`` first, extended at most
    ``ITERATION_EXTENSIONS`` times while no path exists: the same path, or the same
    ``Unreachable``, in any process whatever the load), else ``time_s`` of wall time,
    extended up to ``max_time_s`` while no solution exists. The path is then shortcut and, if
    ``taut``, pulled taut (``tighten``) with exact checks. Raises ``Unreachable`` when no
    solution is found within the budget.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    if path_free(obstacles, np.vstack([start, goal]), clearance_m):
        return np.vstack([start, goal])  # the straight line is free: it is the optimum
    from ompl import base as ob
    from ompl import geometric as og

    if iterations > 0:
        reseed(seed)  # the same stream in any process: an iteration budget is reproducible
    else:
        seed_once(seed)
    dim = len(start)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    grown = clearance_m + CHECK_STEP_M / 2.0

    valid = _validity_checker(obstacles, grown, dim)

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(CHECK_STEP_M / space.getMaximumExtent())
    si.setup()
    s0, s1 = space.allocState(), space.allocState()
    for i in range(dim):
        s0[i], s1[i] = float(start[i]), float(goal[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(s0, s1)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.InformedRRTstar(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    t_end = time.perf_counter() + float(max_time_s)
    if iterations > 0:  # a condition latches once true: a new one per extension
        def until(n: int):
            return ob.PlannerTerminationCondition(lambda: planner.numIterations() >= n)
        planner.solve(until(int(iterations)))
        for _ in range(ITERATION_EXTENSIONS):  # counted, not timed: the same in any process
            if pdef.hasExactSolution():
                break
            planner.solve(until(planner.numIterations() + int(iterations)))
        budget = f"{int(iterations) * (ITERATION_EXTENSIONS + 1)} iterations"
    else:
        planner.solve(float(time_s))
        while not pdef.hasExactSolution() and time.perf_counter() < t_end:
            planner.solve(float(min(time_s, max(1e-3, t_end - time.perf_counter()))))
        budget = f"{max_time_s:.3f} s"
    if not pdef.hasExactSolution():
        raise Unreachable(f"IRRT* found no collision-free path in {budget}", field="vehicles")
    sol = pdef.getSolutionPath()
    path = np.array([[sol.getState(k)[i] for i in range(dim)] for k in range(sol.getStateCount())])
    path[0], path[-1] = start, goal
    if not path_free(obstacles, path, clearance_m):
        raise Unreachable("IRRT* path failed the exact segment check", field="vehicles")
    path = shortcut(obstacles, path, clearance_m)
    return tighten(obstacles, path, clearance_m) if taut else path


def side_candidates(start: np.ndarray, goal: np.ndarray, obstacles: tuple[Obstacle, ...],
                    clearance_m: float, depth: int = 2, limit: int = 6,
                    known: tuple[np.ndarray, ...] = ()) -> list[np.ndarray]:
    """Paths around the obstacles that block the straight line, on each of their sides.

    IRRT* returns one homotopy class, the shortest it found, which is not always the cheapest
    in energy; these candidates let the caller compare classes. A blocked segment gets a
    waypoint beside its first blocking obstacle (left or right, and above it in 3D); up to
    ``depth`` levels, at most ``limit`` paths, each pulled taut. Only exactly free paths. In 2D
    a route in the class of a ``known`` path or of an earlier route is not tightened again
    (``same_class_2d``): it would be pulled to the same taut path.
    """
    routes = _routes(np.asarray(start, float), np.asarray(goal, float), obstacles,
                     clearance_m, depth)
    if len(routes) == 1 and len(routes[0]) == 2:
        return []  # the straight line is free
    out: list[np.ndarray] = []
    seen = list(known)
    for r in routes[:limit]:
        route = np.asarray(r)
        if route.shape[1] == 2 and any(same_class_2d(route, k, obstacles) for k in seen):
            continue
        seen.append(route)
        out.append(tighten(obstacles, route, clearance_m))
    return out


def same_class_2d(a: np.ndarray, b: np.ndarray, obstacles: tuple[Obstacle, ...]) -> bool:
    """Whether two 2D paths with the same ends are homotopic among the obstacles: the loop a
    then b reversed winds zero times around a point inside each obstacle (its centre). Exact
    for convex obstacles the paths keep clear of: a segment that does not pass through the
    centre subtends less than π there, so the wrapped angle steps add up to the winding."""
    loop = np.vstack([a, b[::-1]])
    for o in obstacles:
        c = np.mean(o.bounds(), axis=0)[:2]
        ang = np.arctan2(loop[:, 1] - c[1], loop[:, 0] - c[0])
        step = (np.diff(ang) + np.pi) % (2 * np.pi) - np.pi
        if abs(float(np.sum(step))) > np.pi:
            return False
    return True


def _routes(p: np.ndarray, q: np.ndarray, obstacles, clearance_m: float, depth: int) -> list:
    if segment_free(obstacles, p, q, clearance_m):
        return [[p, q]]
    if depth == 0:
        return []
    blocking = [o for o in obstacles if segment_hits_inflated(o, p, q, clearance_m)]
    first = min(blocking, key=lambda o: float(np.linalg.norm(np.mean(o.bounds(), axis=0) - p)))
    lo, hi = first.bounds(clearance_m)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm((hi - lo)[:2])) + 0.05
    axis = q - p
    perp = np.zeros_like(axis)
    perp[0], perp[1] = -axis[1], axis[0]
    perp /= max(float(np.linalg.norm(perp)), 1e-12)
    offsets = [perp * half, -perp * half]
    if len(p) == 3:
        offsets.append(np.array([0.0, 0.0, 0.5 * (hi[2] - lo[2]) + 0.05]))
    out = []
    for off in offsets:
        w = centre + off
        if any(segment_hits_inflated(o, w, w, clearance_m) for o in obstacles):
            continue
        for a in _routes(p, w, obstacles, clearance_m, depth - 1):
            for b in _routes(w, q, obstacles, clearance_m, depth - 1):
                out.append(a + b[1:])
    return out


def subdivide(path: np.ndarray, max_seg_m: float) -> np.ndarray:
    out = [path[0]]
    for k in range(len(path) - 1):
        m = max(1, int(np.ceil(np.linalg.norm(path[k + 1] - path[k]) / max_seg_m)))
        out += [path[k] + (path[k + 1] - path[k]) * (i / m) for i in range(1, m + 1)]
    return np.asarray(out)


def tighten(obstacles: tuple[Obstacle, ...], path: np.ndarray, clearance_m: float,
            rounds: int = 60, max_seg_m: float = 0.5,
            max_checks: int = TIGHTEN_CHECKS) -> np.ndarray:
    """Pull the path taut in its homotopy class (elastic band with exact segment checks).

    Each interior vertex moves toward its neighbours' midpoint as far as its two segments stay
    free (bisection); the result is shortcut again. Two levels: vertices every 2·``max_seg_m``
    first (few vertices: the band converges in a few rounds), then every ``max_seg_m`` from
    there. At most ``max_checks`` segment tests in all (a work budget, not a wall-clock one:
    the result does not depend on the machine's load). Only ever shortens the path. Plain
    floats inside: it is IRRTOPT*'s hot loop.
    """
    tests = _segment_tests(tuple(obstacles), float(clearance_m))

    def free(a: list[float], b: list[float]) -> bool:
        return not any(t(a, b) for t in tests)

    checks = 0
    for seg_m in (2.0 * max_seg_m, max_seg_m):
        p = [[float(x) for x in row] for row in subdivide(np.asarray(path), seg_m)]
        p, checks = _band(p, free, rounds, checks, max_checks)
        path = shortcut(obstacles, np.asarray(p), clearance_m)
    return path


def _band(p: list[list[float]], free, rounds: int, checks: int, max_checks: int):
    """The elastic band of ``tighten`` on the vertices ``p`` (changed in place); returns them
    and the segment tests used so far."""
    # a vertex that could not move stays put until a neighbour moves (its test would repeat)
    stuck = [False] * len(p)
    for _ in range(rounds):
        moved = 0.0
        for i in range(1, len(p) - 1):
            if checks >= max_checks:
                break
            if stuck[i]:
                continue
            a, b, c = p[i - 1], p[i], p[i + 1]
            delta = [0.5 * (x + z) - y for x, y, z in zip(a, b, c, strict=True)]
            if sum(d * d for d in delta) < 1e-10:  # already taut here: nothing to test
                continue
            lo_t, hi_t = 0.0, 1.0
            for _ in range(5):  # bisection on the largest free fraction of the move
                t = hi_t if hi_t == 1.0 and lo_t == 0.0 else 0.5 * (lo_t + hi_t)
                cand = [y + t * d for y, d in zip(b, delta, strict=True)]
                checks += 2
                if free(a, cand) and free(cand, c):
                    lo_t = t
                    if t == 1.0:
                        break
                else:
                    hi_t = t
            step = lo_t * math.sqrt(sum(d * d for d in delta))
            if step > 1e-5:
                moved = max(moved, step)
                p[i] = [y + lo_t * d for y, d in zip(b, delta, strict=True)]
                stuck[i - 1] = stuck[i + 1] = False
            else:
                stuck[i] = True
        if moved < 1e-3 or checks >= max_checks:
            break
    return p, checks


_LAW_CACHE: dict[tuple[int, float], tuple] = {}


def _law_problem(n: int, dt: float):
    """Constant Clarabel data (P, A, cones) of the 1-D min-energy rest-to-rest problem along the
    arc on the δt grid: x = [s (n+1), v (n+1), a (n)], min Σ a², then s_0 = v_0 = v_n = 0,
    s_n = L and the dynamics (zero cone), then v ≥ 0, v ≤ v_max, a ≤ a_max, −a ≤ a_max
    (nonnegative cone); only b depends on L and the limits (``_law_rhs``)."""
    import clarabel
    from scipy import sparse

    key = (n, round(dt, 12))
    if key not in _LAW_CACHE:
        m = n + 1
        eye_m, eye_n = sparse.identity(m, format="csr"), sparse.identity(n, format="csr")
        sel = lambda k, size: sparse.csr_matrix(([1.0], ([0], [k])), shape=(1, size))  # noqa: E731
        zero_m, zero_n = sparse.csr_matrix((1, m)), sparse.csr_matrix((1, n))
        shift = sparse.eye(n, m, k=1) - sparse.eye(n, m)  # x_k+1 − x_k
        first = sparse.eye(n, m)
        a_mat = sparse.vstack([
            sparse.hstack([sel(0, m), zero_m, zero_n]), sparse.hstack([zero_m, sel(0, m), zero_n]),
            sparse.hstack([zero_m, sel(n, m), zero_n]), sparse.hstack([sel(n, m), zero_m, zero_n]),
            sparse.hstack([shift, -dt * first, -(dt * dt / 2) * eye_n]),
            sparse.hstack([sparse.csr_matrix((n, m)), shift, -dt * eye_n]),
            sparse.hstack([sparse.csr_matrix((m, m)), -eye_m, sparse.csr_matrix((m, n))]),
            sparse.hstack([sparse.csr_matrix((m, m)), eye_m, sparse.csr_matrix((m, n))]),
            sparse.hstack([sparse.csr_matrix((n, 2 * m)), eye_n]),
            sparse.hstack([sparse.csr_matrix((n, 2 * m)), -eye_n])]).tocsc()
        p_mat = sparse.block_diag([sparse.csc_matrix((2 * m, 2 * m)), 2.0 * eye_n],
                                  format="csc")
        cones = [clarabel.ZeroConeT(4 + 2 * n), clarabel.NonnegativeConeT(2 * m + 2 * n)]
        _LAW_CACHE[key] = (p_mat, a_mat, cones)
    return _LAW_CACHE[key]


def _law_rhs(n: int, length: float, v_max: float, a_max: float) -> np.ndarray:
    m = n + 1
    return np.concatenate([[0.0, 0.0, 0.0, length], np.zeros(2 * n), np.zeros(m),
                           np.full(m, v_max), np.full(2 * n, a_max)])


def time_law(path: np.ndarray, horizon_s: float, dt_s: float, v_max_m_s: float,
             a_max_m_s2: float, time_limit_s: float = 1.0) -> tuple[np.ndarray, dict[str, float]]:
    """Rest-to-rest reference r_irrt,k at t_k = k·δt along ``path`` (eq. 7.9 reference).

    The arc length s_k follows the minimum-energy profile of the discrete double integrator
    along the path (min Σ a_k², 0 ≤ ṡ ≤ v_max, |s̈| ≤ a_max, at rest at both ends), one tiny
    Clarabel problem built once per grid. Curvature is ignored here; the corridor problem
    absorbs it. Raises ``Infeasible`` when the path is too long for the horizon and limits.
    """
    from companion.planning.corridor import clarabel_solve

    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if np.any(seg <= 0):
        raise InvalidInput("reference path has a zero-length segment", field="vehicles")
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(arc[-1])
    n = int(round(horizon_s / dt_s))
    p_mat, a_mat, cones = _law_problem(n, dt_s)
    sol, status = clarabel_solve(p_mat, np.zeros(p_mat.shape[0]), a_mat,
                                 _law_rhs(n, length, v_max_m_s, a_max_m_s2), cones,
                                 time_limit_s)
    if status == "MaxTime":
        raise SolverTimeout("Clarabel hit its time limit on the time law",
                            field="options.time_limit_s")
    if status not in ("Solved", "AlmostSolved"):
        raise Infeasible(f"path of {length:.2f} m cannot be flown rest-to-rest in {horizon_s} s "
                         "within v_max and a_max", field="horizon_s")
    s = np.clip(np.maximum.accumulate(np.asarray(sol.x)[:n + 1]), 0.0, length)
    ref = np.column_stack([np.interp(s, arc, path[:, i]) for i in range(path.shape[1])])
    ref[0], ref[-1] = path[0], path[-1]
    return ref, {"path_length_m": length}
