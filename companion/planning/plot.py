"""Figures like the thesis's 7.1-7.5: x-y paths with obstacles, |v| and |a| against time."""

from __future__ import annotations

import numpy as np

from companion.planning.geometry import Box, Circle, Cylinder
from companion.planning.result import PlanResult
from companion.planning.scenario import Scenario


def plot_result(sc: Scenario, result: PlanResult, path: str) -> None:
    """Write a PNG: left the top view (x east, y north, m), right speed and acceleration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Rectangle

    fig, (ax, ax_v, ax_a) = plt.subplots(1, 3, figsize=(14, 4.8),
                                         gridspec_kw={"width_ratios": [1.3, 1, 1]})
    for obs in sc.obstacles:
        if isinstance(obs, Box):
            lo, hi = obs.bounds()
            ax.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], color="0.4"))
            lo, hi = obs.bounds(sc.safety_distance_m)
            ax.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ls="--", color="0.4"))
        elif isinstance(obs, Circle | Cylinder):
            ax.add_patch(CirclePatch(obs.center_m, obs.radius_m, color="0.4"))
            ax.add_patch(CirclePatch(obs.center_m, obs.radius_m + sc.safety_distance_m,
                                     fill=False, ls="--", color="0.4"))
    for tr in result.vehicles:
        line, = ax.plot(tr.dense_position_m[:, 0], tr.dense_position_m[:, 1], label=tr.id)
        ax.plot(tr.position_m[:, 0], tr.position_m[:, 1], ".", color=line.get_color())
        ax_v.plot(tr.t_s, np.linalg.norm(tr.velocity_m_s, axis=1), label=tr.id)
        if tr.held_acceleration:
            ax_a.step(tr.t_s, np.linalg.norm(tr.acceleration_m_s2, axis=1), where="post")
        else:
            ax_a.plot(tr.t_s, np.linalg.norm(tr.acceleration_m_s2, axis=1))
    ax_v.axhline(sc.limits.v_max_m_s, ls=":", color="k")
    ax_a.axhline(sc.limits.a_max_m_s2, ls=":", color="k")
    ax.set(xlabel="x east [m]", ylabel="y north [m]", aspect="equal",
           title=f"{result.planner}: cost {result.cost:.3f}, {result.solve_time_s:.2f} s")
    ax.legend(loc="best")
    ax_v.set(xlabel="t [s]", ylabel="|v| [m/s]", title="speed")
    ax_a.set(xlabel="t [s]", ylabel="|a| [m/s²]", title="acceleration")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
