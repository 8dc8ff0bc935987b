"""IRRTOPT* for one to N vehicles (thesis eq. 7.9-7.12) and formation scenario generators.

Pipeline per call (frame: scenario local, m, s):
1. per vehicle, an IRRT* path on obstacles grown by safety + irrt_margin_m, checked exactly
   (``sampling.irrt_star_path``), plus paths around the blocking obstacles on their other
   sides (``sampling.side_candidates``): IRRT* returns one homotopy class, not always the
   cheapest in energy;
2. a rest-to-rest minimum-energy time law along each gives a reference r_irrt,k on the δt grid;
   the candidate whose single-vehicle corridor problem is cheapest is kept;
3. per step, the corridor radius is min(corridor_m, exact clearance of the reference chord −
   safety), so the corridor cannot reach into an obstacle's safety zone (widened where a pair
   must move apart, never beyond that clearance);
4. one convex problem for all vehicles with a separating half-plane per close pair and step
   (``corridor.solve_corridor``), re-linearised around the solution (``SCP_ROUNDS``); if the
   references leave no room, one vehicle of the closest pair re-plans around the meeting point
   (``DETOUR_ATTEMPTS``); then the common final checks.

The OPTACC formation (big-M per pair and step) lives in ``milp.build_optacc``.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from companion.planning.checks import check_scenario
from companion.planning.corridor import pair_normals, solve_corridor
from companion.planning.errors import Infeasible, Unreachable
from companion.planning.geometry import (
    Box,
    Circle,
    Cylinder,
    point_distances,
    point_inside_inflated,
    segment_distances,
)
from companion.planning.result import PlanResult, discrete_cost, held_trajectory
from companion.planning.sampling import (
    CHECK_STEP_M,
    TIGHTEN_BUDGET_S,
    irrt_star_path,
    side_candidates,
    time_law,
)
from companion.planning.scenario import (
    Limits,
    Options,
    Scenario,
    VehicleSpec,
    continuous_equivalent,
    rest_to_rest_reach_m,
)

MIN_RADIUS_M = 0.02  # a step whose corridor would be narrower than this is refused
SCP_ROUNDS = 3  # corridor solves at most, for formations (sequential convexification)
SCP_MIN_GAIN = 0.005  # stop re-linearising once a round improves the cost by less than this
RECENTER_ROUNDS = 10  # corridor solves at most, one vehicle: each re-centred on the last
DETOUR_ATTEMPTS = 3  # re-plans of a vehicle around a conflict zone when the corridor fails
ALTERNATIVE_SWAPS = 2  # before re-planning: other candidates of the conflicting pair tried


def _sampling_box(sc: Scenario, spec: VehicleSpec) -> tuple[np.ndarray, np.ndarray]:
    """Ball around the start-goal midpoint holding every path short enough to fly in T."""
    reach = rest_to_rest_reach_m(sc.horizon_s, sc.limits.v_max_m_s, sc.limits.a_max_m_s2)
    mid = 0.5 * (spec.start + spec.goal)
    return mid - reach / 2.0 - 0.1, mid + reach / 2.0 + 0.1


def plan_references(sc: Scenario, detours: dict[int, tuple] | None = None,
                    previous: list[np.ndarray] | None = None):
    """IRRT* paths + time law per vehicle; returns references, obstacle radius caps per step
    (exact chord clearance − safety, m), info, and per vehicle the other usable candidates
    (reference, caps, length), cheapest first (empty for reused vehicles). ``detours[i]`` are
    extra obstacles that only vehicle i's path avoids (conflict zones); vehicles without new
    detours keep ``previous``."""
    base, safety = continuous_equivalent(sc)
    clearance = safety + sc.options.irrt_margin_m
    detours = detours or {}
    refs, caps, lengths, alts = [], [], [], []
    for i, spec in enumerate(sc.vehicles):
        lo, hi = _sampling_box(sc, spec)
        if previous is not None and i not in detours:
            ref = previous[i]
            refs.append(ref)
            caps.append(obstacle_caps(sc, ref))
            lengths.append(float(np.sum(np.linalg.norm(np.diff(ref, axis=0), axis=1))))
            alts.append([])
            continue
        obstacles = base + detours.get(i, ())
        clearance = _irrt_clearance(base, safety, sc.options.irrt_margin_m, spec)
        path = irrt_star_path(spec.start, spec.goal, obstacles, clearance, lo, hi,
                              sc.options.irrt_time_s, sc.options.seed,
                              min(sc.options.irrt_max_time_s, sc.options.time_limit_s),
                              sc.options.irrt_samples)
        paths = _distinct([path] + side_candidates(
            spec.start, spec.goal, obstacles, clearance,
            budget_s=math.inf if sc.options.irrt_samples else TIGHTEN_BUDGET_S))
        (ref, cap, length), *rest = _ranked_references(sc, spec, paths)
        refs.append(ref)
        caps.append(cap)
        lengths.append(length)
        alts.append(rest)
    return refs, caps, {"reference_length_m": lengths}, alts


def _irrt_clearance(obstacles, safety_m: float, margin_m: float, spec: VehicleSpec) -> float:
    """Clearance of the IRRT* path: safety + margin, the margin shrunk where the start or goal
    lies closer than that to an obstacle (OMPL refuses an invalid start state)."""
    if not obstacles:
        return safety_m + margin_m
    ends = np.vstack([spec.start, spec.goal])
    room = min(float(np.min(point_distances(o, ends))) for o in obstacles)
    return safety_m + max(0.0, min(margin_m, room - safety_m - CHECK_STEP_M / 2 - 1e-3))


def _resample(path: np.ndarray, n: int = 24) -> np.ndarray:
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    s = np.linspace(0.0, arc[-1], n)
    return np.column_stack([np.interp(s, arc, path[:, i]) for i in range(path.shape[1])])


def _distinct(paths: list[np.ndarray], tol_m: float = 0.25) -> list[np.ndarray]:
    """Drop candidate paths that run within ``tol_m`` of an earlier one all along (same
    homotopy class, already tightened): they would give the same reference."""
    kept, samples = [], []
    for p in paths:
        q = _resample(p)
        if all(np.max(np.linalg.norm(q - k, axis=1)) > tol_m for k in samples):
            kept.append(p)
            samples.append(q)
    return kept


def _ranked_references(sc: Scenario, spec: VehicleSpec, paths: list[np.ndarray]):
    """Time-law references (reference, caps, length) of the usable candidate paths, cheapest
    single-vehicle corridor problem (a few ms each) first. Raises the first candidate's error
    if none is usable."""
    ranked, first_error = [], None
    for path in paths:
        try:
            ref, law = time_law(path, sc.horizon_s, sc.dt_s, sc.limits.v_max_m_s,
                                sc.limits.a_max_m_s2, sc.options.time_limit_s)
            cap = obstacle_caps(sc, ref)
            if np.min(cap) < MIN_RADIUS_M:
                k = int(np.argmin(cap))
                raise Infeasible(f"vehicle {spec.id}: reference chord at t={k * sc.dt_s:.2f} s"
                                 " leaves no corridor (use a smaller dt_s)", field="dt_s")
            if len(paths) == 1:
                return [(ref, cap, law["path_length_m"])]
            rad = np.minimum(sc.options.corridor_m, cap)
            *_, obj = solve_corridor([ref], [_point_radii(rad)], [_mid_radii(sc, rad)], sc.dt_s,
                                     sc.limits.v_max_m_s, sc.limits.a_max_m_s2,
                                     sc.planner.removeprefix("irrt"),
                                     time_limit_s=sc.options.time_limit_s)
        except (Infeasible, Unreachable) as exc:
            first_error = first_error or exc
            continue
        ranked.append((obj, len(ranked), (ref, cap, law["path_length_m"])))
    if not ranked:
        raise first_error
    return [x[2] for x in sorted(ranked)]


def obstacle_caps(sc: Scenario, ref: np.ndarray) -> np.ndarray:
    """Largest corridor radius (m) per step of the reference ``ref`` (n+1, D) that keeps the
    scenario's clearance semantics. ``continuous``: the exact distance of the chord
    [ref_k, ref_k+1] to the obstacles minus the safety distance (the motion stays within the
    radius of the chord, ``corridor``); ``samples``: the distance of its two end samples to
    the obstacles grown as eq. 7.8 grows them (the thesis's eq. 7.9 bounds samples only)."""
    obstacles, safety = continuous_equivalent(sc)
    if not obstacles:
        return np.full(len(ref) - 1, np.inf)
    if sc.clearance == "samples":
        at = np.min([point_distances(o, ref) for o in obstacles], axis=0)
        return np.minimum(at[:-1], at[1:])
    return np.min([segment_distances(o, ref[:-1], ref[1:], iterations=36)
                   for o in obstacles], axis=0) - safety


def _mid_radii(sc: Scenario, rad: np.ndarray) -> np.ndarray:
    """Radius of the middle control point of each step: the step's radius when the whole
    motion must keep the clearance, free (a loose 1 km) when only the samples must."""
    return np.full_like(rad, 1e3) if sc.clearance == "samples" else rad


def _point_radii(seg: np.ndarray) -> np.ndarray:
    """Radius at each sample: the smaller of its two adjacent steps' radii."""
    return np.minimum(np.append(seg, np.inf), np.insert(seg, 0, np.inf))


def _corridor_radii(sc: Scenario, refs, caps, pairs, normals) -> list[np.ndarray]:
    """Per-step radius: corridor_m, widened where a pair must move apart, capped by obstacles."""
    rad = [np.minimum(sc.options.corridor_m, c) for c in caps]
    sep = float(sc.separation_m or 0.0)
    for (i, j), nrm in zip(pairs, normals, strict=True):
        mid = 0.5 * ((refs[i][:-1] - refs[j][:-1]) + (refs[i][1:] - refs[j][1:]))
        need = 0.5 * (sep - np.sum(nrm * mid, axis=1)) + 0.1
        for v in (i, j):
            rad[v] = np.maximum(rad[v], np.minimum(need, caps[v]))
    return rad


def plan_irrtopt(sc: Scenario) -> PlanResult:
    """IRRTOPTACC / IRRTOPTDACC / IRRTOPTDDACC for all vehicles of ``sc``; checked result.

    With several vehicles the separating half-planes come first from the references, then
    (sequential convexification, ``SCP_ROUNDS``) from the previous solution; the best checked
    iterate is returned.
    """
    t0 = time.perf_counter()
    n = len(sc.vehicles)
    pairs = tuple((i, j) for i in range(n) for j in range(i + 1, n))
    detours: dict[int, tuple] = {}
    refs, caps, info, alts = plan_references(sc)
    first_error, swaps = None, 0
    for attempt in range(DETOUR_ATTEMPTS + 1):
        while True:  # the other candidates of the conflicting pair first: no re-planning
            try:
                result = _solve_formation(sc, refs, caps, pairs, info, t0)
                break
            except Infeasible as exc:
                first_error = first_error or exc
                if not pairs or swaps == ALTERNATIVE_SWAPS or \
                        not _swap_alternative(sc, refs, caps, info, alts):
                    result = None
                    break
                swaps += 1
        if result is None:
            if not pairs or attempt == DETOUR_ATTEMPTS:
                raise first_error from None
            for veh, obs in _detour_options(sc, refs):  # try the later vehicle, then the other
                trial = {**detours, veh: detours.get(veh, ()) + (obs,)}
                try:
                    refs, caps, info, alts = plan_references(sc, {veh: trial[veh]}, refs)
                except (Infeasible, Unreachable):
                    continue
                detours = trial
                break
            else:
                raise first_error from None  # no usable detour: report the conflict
            continue
        result.info["detours"] = sum(len(x) for x in detours.values())
        result.info["candidate_swaps"] = swaps
        return result
    raise AssertionError("unreachable")


def _closest_pair(refs: list[np.ndarray]) -> tuple[float, int, int, int]:
    """(distance m, i, j, step) of the closest approach of two references, i < j."""
    best = None
    for i in range(len(refs)):
        for j in range(i + 1, len(refs)):
            d = np.linalg.norm(refs[i] - refs[j], axis=1)
            k = int(np.argmin(d))
            if best is None or d[k] < best[0]:
                best = (float(d[k]), i, j, k)
    return best


def _swap_alternative(sc: Scenario, refs, caps, info, alts) -> bool:
    """Replace, in place, the reference of one vehicle of the closest pair (the later index
    first) by its next cheapest candidate (another homotopy class); False if neither has one."""
    _, i, j, _ = _closest_pair(refs)
    for v in (j, i):
        if alts[v]:
            refs[v], caps[v], info["reference_length_m"][v] = alts[v].pop(0)
            return True
    return False


def _detour_options(sc: Scenario, refs: list[np.ndarray]) -> list[tuple[int, object]]:
    """Prioritised repair: a zone one separation wide around the closest reference approach,
    to be avoided by one vehicle of that pair (the later index first). A disc in 2D, a vertical
    cylinder of ± 2 separations in 3D; options whose start or goal lies inside are dropped."""
    sep = float(sc.separation_m or 0.0)
    _, i, j, k = _closest_pair(refs)
    c = 0.5 * (refs[i][k] + refs[j][k])
    obs = Circle((float(c[0]), float(c[1])), sep) if sc.dim == 2 else \
        Cylinder((float(c[0]), float(c[1])), sep, float(c[2]) - 2 * sep, float(c[2]) + 2 * sep)
    clearance = continuous_equivalent(sc)[1] + sc.options.irrt_margin_m
    return [(v, obs) for v in (j, i)
            if not any(point_inside_inflated(obs, p, clearance)
                       for p in (sc.vehicles[v].start, sc.vehicles[v].goal))]


def _pair_may_conflict(ref_i, ref_j, rad_i, rad_j, sep: float) -> bool:
    """False when the corridors alone keep the pair apart: every step's relative control
    points lie within rad_i + rad_j of the relative reference chord [Δref_k, Δref_k+1] (its
    midpoint is the middle one), so a chord at distance ≥ sep + rad_i + rad_j from the origin
    keeps the continuous relative motion outside the separation ball."""
    d0 = (ref_i - ref_j)[:-1]
    e = (ref_i - ref_j)[1:] - d0
    ee = np.maximum(np.sum(e * e, axis=1), 1e-15)
    tau = np.clip(-np.sum(d0 * e, axis=1) / ee, 0.0, 1.0)
    dist = np.linalg.norm(d0 + tau[:, None] * e, axis=1)
    return bool(np.any(dist < sep + rad_i + rad_j + 1e-6))


def _solve_formation(sc: Scenario, refs, caps, pairs, info: dict, t0: float) -> PlanResult:
    """Corridor solve(s) for fixed references: SCP rounds on the pair half-planes."""
    t1 = time.perf_counter()
    normals = [pair_normals(refs[i], refs[j], float(sc.separation_m or 0.0)) for i, j in pairs]
    rad = _corridor_radii(sc, refs, caps, pairs, normals)
    keep = [p for p, (i, j) in enumerate(pairs)
            if _pair_may_conflict(refs[i], refs[j], rad[i], rad[j], float(sc.separation_m or 0))]
    pairs = tuple(pairs[p] for p in keep)
    normals = [normals[p] for p in keep]
    info["pairs_constrained"] = len(pairs)
    best, rounds = None, 0
    for _ in range(SCP_ROUNDS if pairs else RECENTER_ROUNDS):
        rounds += 1
        try:
            r, v, u, status, obj = solve_corridor(
                refs, [_point_radii(x) for x in rad], [_mid_radii(sc, x) for x in rad], sc.dt_s,
                sc.limits.v_max_m_s,
                sc.limits.a_max_m_s2, sc.planner.removeprefix("irrt"), pairs, normals,
                float(sc.separation_m or 0.0), sc.options.time_limit_s)
        except Infeasible:
            if best is None:
                raise
            break
        trs = tuple(held_trajectory(spec.id, sc.dt_s, r[i], v[i], u[i])
                    for i, spec in enumerate(sc.vehicles))
        gain = np.inf if best is None else (best[2] - obj) / max(best[2], 1e-12)
        if gain > 0:
            best = (trs, status, obj, u)
        if gain < SCP_MIN_GAIN:
            break
        if not pairs:  # slide the corridor: centre it on the solution (safe by construction)
            new_caps = [obstacle_caps(sc, x) for x in r]
            if min(float(np.min(c)) for c in new_caps) < MIN_RADIUS_M:
                break
            refs, rad = list(r), [np.minimum(sc.options.corridor_m, c) for c in new_caps]
            continue
        normals = [pair_normals(r[i], r[j]) for i, j in pairs]
    trs, status, obj, u = best
    elapsed = time.perf_counter() - t0
    checked = check_scenario(trs, sc)
    info.update({"reference_time_s": t1 - t0, "corridor_time_s": time.perf_counter() - t1,
                 "clarabel_status": status, "objective": obj, "scp_rounds": rounds,
                 "min_corridor_m": float(min(np.min(x) for x in rad))})
    return PlanResult("optimal" if status == "optimal" else "optimal_inaccurate", sc.planner,
                      discrete_cost(u), elapsed, trs, gap=None, info=info,
                      **checked.result_fields())


def formation_scenario(n: int, planner: str, *, obstacles: bool = True, dt_s: float = 0.5,
                       horizon_s: float = 10.0, spacing_m: float = 2.0,
                       separation_m: float = 1.0) -> Scenario:
    """Benchmark scene: n vehicles on a line y = 0 (spacing_m apart) fly to the same line shifted
    to y = 12, x + 3; optional obstacles, a box and a circle in the middle of the field, push
    neighbours together. 2D, v_max = 2 m/s, a_max = 2 m/s², safety 0.25 m."""
    width = spacing_m * (n - 1)
    vehicles = tuple(VehicleSpec(f"uav{i + 1}", np.array([[i * spacing_m, 0.0],
                                                          [i * spacing_m + 3.0, 12.0]]))
                     for i in range(n))
    obs = (Box((width / 2 - 0.5, 5.0), (width / 2 + 0.5, 6.0)),
           Circle((width / 2 + 3.0, 8.0), 0.5)) if obstacles else ()
    return Scenario(planner, dt_s, horizon_s, Limits(2.0, 2.0), 0.25, obs, vehicles,
                    separation_m if n > 1 else None, Options(), f"formation n={n}")


def with_options(sc: Scenario, **kw) -> Scenario:
    """Copy of ``sc`` with some ``Options`` fields replaced."""
    return replace(sc, options=replace(sc.options, **kw))

