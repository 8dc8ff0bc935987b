"""Straight lines around obstacles: the shortest visibility path between two points.

The planners' 2-D obstacles (``Circle``, ``Box``) are kept ``clearance_m`` away: each obstacle
contributes the corners of a polygon around its inflated set (a circle: the regular 12-gon
circumscribing the circle of radius r + clearance + ``PAD_M``; a box: its corners moved out by
clearance + ``PAD_M``), and a path is a shortest chain of mutually visible points
(``geometry.segment_hits_inflated`` is the visibility test; Dijkstra from scipy). Exact for
boxes up to the padding, within the 12-gon's ~3.4 % for circles; a pair that no chain joins
raises ``Unreachable``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from companion.planning.errors import Unreachable
from companion.planning.geometry import Box, Circle, point_inside_inflated, segment_hits_inflated

PAD_M = 0.5
CIRCLE_SIDES = 12


def corners(obstacles: tuple[Circle | Box, ...], clearance_m: float) -> np.ndarray:
    """(M, 2) corner points around every inflated obstacle, those inside another dropped."""
    pts = []
    for o in obstacles:
        if isinstance(o, Circle):
            r = (o.radius_m + clearance_m + PAD_M) / math.cos(math.pi / CIRCLE_SIDES)
            a = np.arange(CIRCLE_SIDES) * 2 * math.pi / CIRCLE_SIDES
            pts += list(np.column_stack([o.center_m[0] + r * np.cos(a),
                                         o.center_m[1] + r * np.sin(a)]))
        else:
            lo, hi = o.bounds(clearance_m + PAD_M)
            pts += [np.array(c) for c in ((lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]),
                                          (lo[0], hi[1]))]
    keep = [p for p in pts if not any(point_inside_inflated(o, p, clearance_m)
                                      for o in obstacles)]
    return np.array(keep).reshape(-1, 2)


def visible(obstacles: tuple[Circle | Box, ...], p: np.ndarray, q: np.ndarray,
            clearance_m: float) -> bool:
    return not any(segment_hits_inflated(o, p, q, clearance_m) for o in obstacles)


def shortest_path(obstacles: tuple[Circle | Box, ...], p: np.ndarray, q: np.ndarray,
                  clearance_m: float, corner_pts: np.ndarray | None = None) -> np.ndarray:
    """(K, 2) polyline p → q keeping ``clearance_m`` from every obstacle (K = 2 when the
    straight line is free)."""
    p, q = np.asarray(p, float)[:2], np.asarray(q, float)[:2]
    if visible(obstacles, p, q, clearance_m):
        return np.array([p, q])
    c = corners(obstacles, clearance_m) if corner_pts is None else corner_pts
    nodes = np.vstack([p, q, c])
    n = len(nodes)
    w = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            if (i, j) != (0, 1) and visible(obstacles, nodes[i], nodes[j], clearance_m):
                w[i, j] = w[j, i] = float(np.linalg.norm(nodes[i] - nodes[j]))
    dist, pred = dijkstra(csr_matrix(w), indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        raise Unreachable(f"no path from {p.round(1).tolist()} to {q.round(1).tolist()} "
                          "around the obstacles")
    chain, k = [1], 1
    while k != 0:
        k = int(pred[k])
        chain.append(k)
    return nodes[chain[::-1]]


def path_length_m(path: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
