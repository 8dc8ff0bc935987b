"""Eq. 7.8 made convex around a reference: one half-space per sample and nearby obstacle.

Under ``clearance: "samples"`` a δt sample must lie outside each obstacle grown by the safety
distance (``geometry.grown_obstacle``: boxes face by face, circles and cylinders by radius and
caps); the motion between samples is free. Fixing, per sample and obstacle, the face that the
reference sample is farthest outside of (for a box one of its 2·D faces, for a circle the
tangent at the reference's bearing, for a cylinder that tangent or a cap) turns the
disjunction into one linear constraint n·r_k ≥ c: a convex restriction of eq. 7.8, so any
point that keeps it keeps eq. 7.8. IRRTOPT* uses it in place of the balls around the
reference samples (``formation``): the samples slide along faces, and a reference whose
motion crosses an obstacle between samples is usable, as eq. 7.8 allows.

Frame: the scenario's local frame (m). Only obstacles within ``reach_m`` of the reference
sample get a row (the corridor ball keeps the sample within that distance anyway).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planning.geometry import Box, Circle, Obstacle, point_distances


@dataclass(frozen=True)
class SampleHalfspaces:
    """Rows n_i·r_{k_i} ≥ c_i: sample indices (m,), unit normals (m, D), offsets (m,) in m."""

    steps: np.ndarray
    normals_m: np.ndarray
    offsets_m: np.ndarray

    @property
    def count(self) -> int:
        return int(self.steps.size)


def _face(obs: Obstacle, p: np.ndarray, dim: int) -> tuple[np.ndarray, float]:
    """(n, c) of the face of ``obs`` (already grown) that ``p`` lies farthest outside of."""
    if isinstance(obs, Box):
        lo, hi = obs.bounds()
        vals = np.concatenate([lo - p, p - hi])  # min faces: n = −e_a; max faces: n = +e_a
        f = int(np.argmax(vals))
        n = np.zeros(dim)
        if f < dim:
            n[f] = -1.0
            return n, -float(lo[f])
        n[f - dim] = 1.0
        return n, float(hi[f - dim])
    c = np.asarray(obs.center_m, dtype=float)
    d = p[:2] - c
    norm = float(np.linalg.norm(d))
    radial = norm - obs.radius_m
    n = np.zeros(dim)
    if not isinstance(obs, Circle):  # a cylinder: the radial tangent or a cap
        below, above = obs.z_min_m - p[2], p[2] - obs.z_max_m
        if max(below, above) > radial:
            n[2] = -1.0 if below >= above else 1.0
            return n, (-obs.z_min_m if below >= above else obs.z_max_m)
    if norm < 1e-9:  # at the centre: any bearing is as good
        d, norm = np.array([1.0, 0.0]), 1.0
    n[:2] = d / norm
    return n, float(n[:2] @ c + obs.radius_m)


def sample_halfspaces(grown: tuple[Obstacle, ...], ref: np.ndarray,
                      reach_m: float) -> SampleHalfspaces:
    """The rows for the interior samples 1..n−1 of ``ref`` (n+1, D) against the ``grown``
    obstacles within ``reach_m`` of them (the ends are the fixed start and goal)."""
    dim = ref.shape[1]
    steps, normals, offsets = [], [], []
    for obs in grown:
        near = point_distances(obs, ref) <= reach_m
        for k in np.flatnonzero(near[1:-1]) + 1:
            n, c = _face(obs, ref[k], dim)
            steps.append(int(k))
            normals.append(n)
            offsets.append(c)
    if not steps:
        return SampleHalfspaces(np.zeros(0, int), np.zeros((0, dim)), np.zeros(0))
    return SampleHalfspaces(np.asarray(steps), np.asarray(normals), np.asarray(offsets))
