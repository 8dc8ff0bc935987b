"""Seeded random planning scenes (2D, boxes and circles, 1–6 obstacles) for the cross-planner
benchmark (``ecoswarm bench plan``) and the fine-grid clearance tests.

One vehicle flies from the origin to a goal 8–11 m away (local frame, x east, y north, m) under
v_max = a_max = 2 (m/s, m/s²); the obstacles are scattered around the straight line between
them, so most of them matter. Points that the safety distance blocks are re-drawn.
"""

from __future__ import annotations

import numpy as np

from companion.planning.geometry import Box, Circle, Obstacle, face_clearance
from companion.planning.scenario import Limits, Options, Scenario, VehicleSpec

SAFETY_M = 0.35
# IRRT* budget of the random-scene runs: iterations, not wall time, so that a run's costs do
# not depend on the machine's load (OMPL seeded once per process: same order, same paths)
IRRT_ITERATIONS = 20


def random_scene(seed: int, *, dt_s: float = 0.5, clearance: str = "continuous",
                 planner: str = "optacc", safety_m: float = SAFETY_M,
                 options: Options | None = None) -> Scenario:
    """Scene number ``seed`` (the same for every ``dt_s``, ``clearance`` and ``planner``):
    1–6 obstacles, boxes (0.4–1.6 m sides) or circles (0.25–0.7 m radius), horizon 9 s."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.6, 1.2)
    length = rng.uniform(8.0, 11.0)
    goal = np.round(length * np.array([np.cos(angle), np.sin(angle)]), 3)
    n_obs = int(rng.integers(1, 7))
    obstacles: list[Obstacle] = []
    while len(obstacles) < n_obs:
        s = rng.uniform(0.2, 0.8)
        centre = s * goal + rng.normal(0.0, 0.8, 2)
        if rng.random() < 0.5:
            half = rng.uniform(0.2, 0.8, 2)
            o: Obstacle = Box(tuple(np.round(centre - half, 3).tolist()),
                              tuple(np.round(centre + half, 3).tolist()))
        else:
            o = Circle(tuple(np.round(centre, 3).tolist()), float(round(rng.uniform(0.25, 0.7), 3)))
        if all(_clear(o, p, safety_m) for p in (np.zeros(2), goal)):
            obstacles.append(o)
    horizon = 9.0
    return Scenario(planner, dt_s, horizon, Limits(2.0, 2.0), safety_m, tuple(obstacles),
                  (VehicleSpec("uav1", np.vstack([np.zeros(2), goal])),), None,
                  options or Options(), f"random scene {seed}", clearance=clearance)


def _clear(o: Obstacle, p: np.ndarray, safety_m: float) -> bool:
    return bool(face_clearance(o, p)[0] >= safety_m + 0.05)
