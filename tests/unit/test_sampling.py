"""IRRT* paths with exact segment checks, and the rest-to-rest time law."""

from __future__ import annotations

import numpy as np
import pytest

from companion.planning.errors import Infeasible, Unreachable
from companion.planning.geometry import Box, Circle, segment_distance
from companion.planning.sampling import irrt_star_path, path_free, shortcut, time_law

pytestmark = pytest.mark.unit

BOX = Box((2.0, 5.0), (3.0, 6.0))


def test_irrt_path_is_exactly_clear_and_near_shortest():
    start, goal = np.array([0.0, 0.0]), np.array([5.0, 10.0])
    path = irrt_star_path(start, goal, (BOX,), 0.55, np.array([-4, -1.0]), np.array([9, 11.0]),
                          0.05)
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    for k in range(len(path) - 1):
        assert segment_distance(BOX, path[k], path[k + 1]) >= 0.55 - 1e-9
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    # shortest path around the inflated box passes near its corner (3.55, 4.45), rounded
    lower = np.linalg.norm(goal - start)
    assert lower < length < 11.6


def test_straight_line_when_free():
    path = irrt_star_path(np.zeros(2), np.array([5.0, 0.0]), (BOX,), 0.2, np.full(2, -1.0),
                          np.full(2, 6.0), 0.05)
    assert path.shape == (2, 2)


def test_exact_check_catches_a_corner_cut_and_shortcut_never_lengthens():
    cut = np.array([[1.6, 4.0], [3.5, 6.6]])  # clips the corner region of the box by 0.3 m
    assert not path_free((BOX,), cut, 0.3)
    detour = np.array([[0.0, 0.0], [4.0, 0.5], [4.0, 4.0], [4.0, 8.0], [5.0, 10.0]])
    short = shortcut((BOX,), detour, 0.3)
    assert path_free((BOX,), short, 0.3)
    assert np.sum(np.linalg.norm(np.diff(short, axis=0), axis=1)) <= \
        np.sum(np.linalg.norm(np.diff(detour, axis=0), axis=1)) + 1e-12


def test_enclosed_goal_is_unreachable_within_the_time_limit():
    ring = tuple(Circle((5 + 1.5 * np.cos(a), 5 + 1.5 * np.sin(a)), 0.5)
                 for a in np.linspace(0, 2 * np.pi, 12, endpoint=False))
    with pytest.raises(Unreachable):
        irrt_star_path(np.zeros(2), np.array([5.0, 5.0]), ring, 0.2, np.full(2, -1.0),
                       np.full(2, 9.0), 0.05, max_time_s=0.3)


def test_time_law_respects_limits_and_ends_at_rest():
    path = np.array([[0.0, 0.0], [4.0, 4.0], [5.0, 10.0]])
    dt = 0.5
    ref, info = time_law(path, 8.0, dt, 2.0, 2.0)
    assert ref.shape == (17, 2)
    assert np.allclose(ref[0], path[0]) and np.allclose(ref[-1], path[-1])
    step = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    assert step.max() <= 2.0 * dt + 1e-6  # chord ≤ arc ≤ v_max·δt
    assert step[0] < step[len(step) // 2] and step[-1] < step[len(step) // 2]
    with pytest.raises(Infeasible):
        time_law(path, 4.0, dt, 2.0, 2.0)  # 11.8 m in 4 s at 2 m/s: impossible


def test_same_class_2d_tells_the_sides_of_an_obstacle_apart():
    from companion.planning.sampling import same_class_2d

    obstacles = (Box((4.0, -1.0), (6.0, 1.0)), Circle((10.0, 3.0), 0.5))
    left = np.array([[0.0, 0.0], [5.0, 2.0], [12.0, 0.0]])
    far_left = np.array([[0.0, 0.0], [3.0, 3.0], [7.0, 1.5], [12.0, 0.0]])
    right = np.array([[0.0, 0.0], [5.0, -2.0], [12.0, 0.0]])
    above_circle = np.array([[0.0, 0.0], [5.0, 2.0], [10.0, 4.0], [12.0, 0.0]])
    assert same_class_2d(left, far_left, obstacles)
    assert not same_class_2d(left, right, obstacles)
    assert not same_class_2d(left, above_circle, obstacles)  # the circle on the other side
    assert same_class_2d(right, right, obstacles)
