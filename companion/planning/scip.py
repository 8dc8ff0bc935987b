"""SCIP behind cvxpy: fill a PySCIPOpt model from cvxpy's canonical data, quietly."""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections.abc import Iterator

import cvxpy as cp
import numpy as np


@contextlib.contextmanager
def quiet_stderr() -> Iterator[None]:
    """Silence SCIP's C-level tolerance chatter on fd 2 during a solve."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def solve_scip(prob: cp.Problem, params: dict, warm: dict | None = None,
               deadline: float | None = None):
    """Solve a cvxpy problem with SCIP; returns the PySCIPOpt model, values unpacked into prob.

    cvxpy canonicalises the problem (``get_problem_data``); the SCIP model is then filled row by
    row from the sparse data, with the cone conventions of cvxpy's own SCIP interface (zero and
    linear rows data_A x = / ≤ b, SOC rows through auxiliary variables t = b − data_A x with
    ‖t[1:]‖ ≤ t[0]). cvxpy 1.9's interface scans the whole matrix once per cone, which cost
    4.3 s of model building for a 4-vehicle formation and ran outside SCIP's time limit.

    ``warm`` (cvxpy variable -> value) is handed to SCIP as a partial solution, which SCIP
    completes (auxiliary variables) or discards if infeasible. ``deadline`` (time.perf_counter
    value) sets SCIP's ``limits/time`` to what is left of it, at least 0.1 s.
    """
    from cvxpy.reductions.solvers.conic_solvers.scip_conif import STATUS_MAP
    from pyscipopt import Model, quicksum
    from scipy import sparse

    data, chain, inv = prob.get_problem_data(cp.SCIP)
    a_mat = sparse.csr_matrix(data["A"])
    b_vec, c_vec = np.asarray(data["b"]), np.asarray(data["c"])
    dims = data["dims"]
    model = Model()
    model.hideOutput()
    bools, ints = data["bool_vars_idx"], data["int_vars_idx"]
    lb, ub = data.get("lower_bounds"), data.get("upper_bounds")
    xs = []
    for j, cj in enumerate(c_vec):
        vtype = "B" if j in bools else "I" if j in ints else "C"
        lo = None if lb is None or not np.isfinite(lb[j]) else float(lb[j])
        hi = None if ub is None or not np.isfinite(ub[j]) else float(ub[j])
        if vtype == "B":
            lo, hi = 0, 1
        xs.append(model.addVar(obj=float(cj), vtype=vtype, lb=lo, ub=hi))

    def row_expr(i: int):
        lo_i, hi_i = a_mat.indptr[i], a_mat.indptr[i + 1]
        return quicksum(float(v) * xs[j] for j, v in zip(a_mat.indices[lo_i:hi_i],
                                                         a_mat.data[lo_i:hi_i], strict=True))

    n_eq, n_le = int(dims.zero), int(dims.nonneg)
    for i in range(n_eq + n_le):
        if a_mat.indptr[i + 1] > a_mat.indptr[i]:
            e = row_expr(i)
            model.addCons(e == float(b_vec[i]) if i < n_eq else e <= float(b_vec[i]))
    start = n_eq + n_le
    for size in dims.soc:
        t = [model.addVar(lb=0.0 if k == 0 else None, ub=None) for k in range(size)]
        for k in range(size):
            model.addCons(t[k] == float(b_vec[start + k]) - row_expr(start + k))
        model.addCons(quicksum(x * x for x in t[1:]) <= t[0] * t[0])
        start += size
    if deadline is not None:
        params = {**params, "limits/time": max(0.1, deadline - time.perf_counter())}
    model.setParams(params)
    if warm:
        cols = data["param_prob"].var_id_to_col
        part = model.createPartialSol()
        for var, value in warm.items():
            for k, x in enumerate(np.asarray(value, dtype=float).ravel(order="F")):
                model.setSolVal(part, xs[cols[var.id] + k], float(x))
        model.addSol(part)
    model.optimize()
    solution = {"status": STATUS_MAP[model.getStatus()], "model": model,
                "solve_time": model.getSolvingTime(), "num_iters": model.getNLPIterations(),
                "scip_status": model.getStatus()}
    if model.getNSols() > 0:
        sol = model.getBestSol()
        solution["primal"] = np.array([sol[x] for x in xs])
        solution["value"] = float(model.getSolObjVal(sol))
        solution["status"] = cp.OPTIMAL if model.getStatus() in ("optimal", "gaplimit") \
            else cp.OPTIMAL_INACCURATE
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "inaccurate" after a time limit
            prob.unpack_results(solution, chain, inv)
    return model
