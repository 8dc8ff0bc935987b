"""Half-spaces n·x ≥ h around an obstacle for the OPT* disjunctions, one set per use.

- ``sample_facets``: thesis eq. 7.8 — the faces of the box grown by the safety distance face by
  face (square corners); circles and cylinders as circumscribed polygons (``halfspaces``).
  A point in one of them satisfies ``clearance: "samples"``.
- ``outer_facets``: supporting half-spaces of the obstacle's true d-neighbourhood (the Minkowski
  sum, rounded corners): the box faces plus ``corner`` extra normals per corner (edge in 3D),
  circles and cylinders as circumscribed polygons. A point in one of them is ≥ d from the
  obstacle; a convex set inside one is too (``clearance: "continuous"``, upper bound model).
- ``inner_facets`` (2D only): the facets of a polygon inscribed in that neighbourhood (chords of
  each rounded corner, of the circle grown by d). Every point ≥ d from the obstacle lies in
  one of them, so constraining points to them is a relaxation: the lower-bound model.

Frame: the scenario's local frame, metres.
"""

from __future__ import annotations

import itertools

import numpy as np

from companion.planning.geometry import Box, Circle, Obstacle, halfspaces

Facets = list[tuple[np.ndarray, float]]


def sample_facets(obs: Obstacle, d: float, n_sides: int) -> Facets:
    return halfspaces(obs, d, n_sides)


def _box_support(obs: Box, n: np.ndarray) -> float:
    lo, hi = obs.bounds()
    return float(np.sum(np.maximum(n * lo, n * hi)))


def _corner_normals_2d(per_corner: int) -> list[np.ndarray]:
    """Unit normals at angles j·90°/(per_corner + 1) inside each quadrant (j = 1..per_corner)."""
    out = []
    for q in range(4):
        for j in range(1, per_corner + 1):
            a = np.pi / 2 * (q + j / (per_corner + 1))
            out.append(np.array([np.cos(a), np.sin(a)]))
    return out


def outer_facets(obs: Obstacle, d: float, n_sides: int, corner: int = 1) -> Facets:
    """Supporting half-spaces of the d-neighbourhood of ``obs`` (see the module docstring)."""
    if not isinstance(obs, Box):
        return halfspaces(obs, d, n_sides)
    faces = halfspaces(obs, d, n_sides)
    if obs.dim == 2:
        extra = _corner_normals_2d(corner)
    else:  # the 12 edge directions (±1, ±1, 0) and permutations
        extra = [np.array(v, float) / np.sqrt(2.0) for v in itertools.product((-1, 0, 1), repeat=3)
                 if sum(abs(c) for c in v) == 2]
    return faces + [(n, _box_support(obs, n) + d) for n in extra]


def inner_facets(obs: Obstacle, d: float, n_sides: int, corner: int = 3) -> Facets | None:
    """Facets of a polygon inscribed in the d-neighbourhood of a 2D box or circle: ``corner``
    chords per rounded box corner, an ``n_sides``-gon inscribed in the grown circle. None for
    3D obstacles (no relaxation offered: the lower bound is then not proven)."""
    if isinstance(obs, Circle):
        r = obs.radius_m + d
        th = 2.0 * np.pi * (np.arange(n_sides) + 0.5) / n_sides
        c = np.asarray(obs.center_m)
        return [(np.array([np.cos(a), np.sin(a)]),
                 float(np.array([np.cos(a), np.sin(a)]) @ c) + r * float(np.cos(np.pi / n_sides)))
                for a in th]
    if not isinstance(obs, Box) or obs.dim != 2:
        return None
    faces = halfspaces(obs, d, n_sides)  # the straight parts of the boundary: exact
    half = np.pi / 4 / corner  # half the angle spanned by one chord of a quarter arc
    chords = []
    for q in range(4):
        for j in range(corner):
            a = np.pi / 2 * q + (2 * j + 1) * half
            n = np.array([np.cos(a), np.sin(a)])
            chords.append((n, _box_support(obs, n) + d * float(np.cos(half))))
    return faces + chords
