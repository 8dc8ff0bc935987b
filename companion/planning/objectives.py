"""The objectives of the discrete planners, by variant suffix: Σ‖u_k‖² (``…acc``),
Σ‖u_k − u_{k−1}‖² (``…dacc``), Σ‖u_{k+1} − 2u_k + u_{k−1}‖² (``…ddacc``), with u = 0 before the
start and after the goal. Shared by OPTACC (``milp``) and the IRRTOPT* corridor (``corridor``).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np


def objective_value(u: np.ndarray, planner: str) -> float:
    """Numeric value of the variant's objective for inputs u (n, D), u = 0 outside."""
    order = 2 if planner.endswith("ddacc") else 1 if planner.endswith("dacc") else 0
    up = np.vstack([np.zeros((1, u.shape[1])), u, np.zeros((1, u.shape[1]))])
    w = np.diff(up, n=order, axis=0) if order else u
    return float(np.sum(w * w))


def objective_expression(u: cp.Variable, planner: str) -> cp.Expression:
    if planner.endswith("ddacc"):
        z = cp.Constant(np.zeros((1, u.shape[1])))
        up = cp.vstack([z, u, z])
        return cp.sum_squares(up[2:] - 2 * up[1:-1] + up[:-2])
    if planner.endswith("dacc"):
        z = cp.Constant(np.zeros((1, u.shape[1])))
        up = cp.vstack([z, u, z])
        return cp.sum_squares(up[1:] - up[:-1])
    return cp.sum_squares(u)


def epigraph_objective(u: cp.Variable, planner: str, cons: list) -> cp.Expression:
    """The objective as Σ_k t_k with one small cone t_k ≥ ‖w_k‖² per term w_k (u_k, or its
    differences) instead of one big cone: SCIP separates the small ones per step (measured a
    little faster). Same optimum as ``objective_expression``."""
    z = cp.Constant(np.zeros((1, u.shape[1])))
    if planner.endswith("ddacc"):
        up = cp.vstack([z, u, z])
        w = up[2:] - 2 * up[1:-1] + up[:-2]
    elif planner.endswith("dacc"):
        up = cp.vstack([z, u, z])
        w = up[1:] - up[:-1]
    else:
        w = u
    t = cp.Variable(w.shape[0], nonneg=True)
    cons.append(cp.sum(cp.square(w), axis=1) <= t)
    return cp.sum(t)
