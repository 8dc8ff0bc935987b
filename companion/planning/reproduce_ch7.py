"""Thesis chapter 7 reproduced: OPTACC / IRRTOPT* scenarios of figs. 7.1-7.5 with energy.

Scene (section 7.2): start (0, 0), goal (5, 10), box (2, 5)-(3, 6), T = 7 s, δt ∈ {1, 0.5,
0.2} s, v_max = 2 m/s, a_max = 2 m/s²; two-vehicle cases of figs. 7.4-7.5. The scenarios are
the ``examples/thesis_fig7_*.json`` files (scenario schema, local x east, y north, m), re-run
with other planners or δt where a figure compares them. Every plan goes through the scenario
dispatcher; a planner that is missing or fails gives a row saying so.

The thesis prints its chapter-7 results as plots; the only numbers in its text are those of
fig. 7.5 (IRRTOPTTACC solved in ~0.84 s, one path 24.63 % longer than in fig. 7.5a, itself
6.6 % longer than the optimum) and the claims of section 7.5, which ``THESIS_CH7`` quotes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from companion.planning.energy import EnergyEstimate, TrajectorySamples
from companion.planning.errors import PlanningError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@dataclass(frozen=True)
class Ch7Case:
    """One row: a figure's scenario file, run with ``planner`` at ``dt_s``.

    ``scene`` groups the cases that share start, goal and obstacles (lengths are compared with
    the OPTACC row of the same scene and δt).
    """

    figure: str
    scene: str
    scenario_file: str
    planner: str
    dt_s: float


CASES_FULL = (
    Ch7Case("7.1", "one", "thesis_fig7_1_dt1.json", "optacc", 1.0),
    Ch7Case("7.1", "one", "thesis_fig7_1_dt0_5.json", "optacc", 0.5),
    Ch7Case("7.1", "one", "thesis_fig7_1_dt0_2.json", "optacc", 0.2),
    Ch7Case("7.2-7.3", "one", "thesis_fig7_2_irrtoptacc.json", "irrtoptacc", 1.0),
    Ch7Case("7.2-7.3", "one", "thesis_fig7_2_irrtoptacc.json", "irrtoptdacc", 1.0),
    Ch7Case("7.2-7.3", "one", "thesis_fig7_2_irrtoptacc.json", "irrtoptddacc", 1.0),
    Ch7Case("7.3", "one", "thesis_fig7_1_dt1.json", "optdacc", 1.0),
    Ch7Case("7.3", "one", "thesis_fig7_1_dt1.json", "optddacc", 1.0),
    Ch7Case("7.4", "two", "thesis_fig7_4_two_uavs.json", "optacc", 0.5),
    Ch7Case("7.4", "two", "thesis_fig7_4_two_uavs.json", "irrtoptacc", 0.5),
    Ch7Case("7.5", "two+obstacles", "thesis_fig7_5_two_uavs_obstacles.json", "irrtoptacc", 0.5),
    Ch7Case("7.5", "two+obstacles", "thesis_fig7_5_two_uavs_obstacles.json", "optacc", 0.5),
)
CASES_QUICK = (CASES_FULL[0], CASES_FULL[3])

THESIS_CH7: dict[tuple[str, str], str] = {
    ("7.1", "optacc"): "plot only; 'OPTACC gave the optimal, minimum-length trajectory' (7.5)",
    ("7.2-7.3", "irrtoptacc"): "plot only; 'IRRTOPT* consumed less energy than OPT*' (7.5)",
    ("7.2-7.3", "irrtoptdacc"): "plot only",
    ("7.2-7.3", "irrtoptddacc"): "plot only",
    ("7.3", "optdacc"): "not shown (OPTDACC named in 7.2)",
    ("7.3", "optddacc"): "not shown (OPTDDACC named in 7.2)",
    ("7.4", "optacc"): "plot only; OPTACC time 'grows exponentially' with vehicles (7.5)",
    ("7.4", "irrtoptacc"): "plot only",
    ("7.5", "irrtoptacc"): "solve ≈ 0.84 s; one path 24.63 % longer than fig. 7.5a's, "
                           "which is 6.6 % longer than the optimum",
    ("7.5", "optacc"): "optimum referred to by fig. 7.5 (no number)",
}


@dataclass(frozen=True)
class Ch7Row:
    case: Ch7Case
    thesis: str
    status: str
    solve_time_s: float | None = None
    wall_time_s: float | None = None
    path_lengths_m: tuple[float, ...] = ()
    cost: float | None = None  # Σ‖u_t‖² over steps and vehicles (eq. 7.6)
    gap: float | None = None  # relative MIP gap reported by the solver (OPT* only)
    duration_s: float | None = None
    fast: tuple[EnergyEstimate, ...] = ()
    faithful: tuple[EnergyEstimate, ...] = ()
    note: str = ""
    result: object | None = None  # the PlanResult, for the figures

    @property
    def ok(self) -> bool:
        return self.result is not None

    @staticmethod
    def total(estimates: tuple[EnergyEstimate, ...]) -> tuple[float, float] | None:
        """(energy Wh summed over vehicles, mean power W per vehicle) or None."""
        if not estimates:
            return None
        e = sum(x.energy_wh for x in estimates)
        return e, 3600.0 * e / sum(x.duration_s for x in estimates)

    def to_dict(self) -> dict:
        return {
            "figure": self.case.figure, "planner": self.case.planner, "dt_s": self.case.dt_s,
            "scenario_file": self.case.scenario_file, "status": self.status,
            "solve_time_s": self.solve_time_s, "wall_time_s": self.wall_time_s,
            "path_lengths_m": list(self.path_lengths_m), "cost": self.cost, "gap": self.gap,
            "duration_s": self.duration_s,
            "fast": [e.summary() for e in self.fast],
            "faithful": [e.summary() for e in self.faithful], "thesis": self.thesis,
            "note": self.note,
        }


def thesis_eq_7_8(sc):
    """``sc`` as the thesis states fig. 7.1's problem (eq. 7.8): ``clearance: "samples"`` with
    the margin v_max·δt·sin(π/4)/2 (0.707, 0.354, 0.141 m at δt = 1, 0.5, 0.2 s)."""
    margin = sc.limits.v_max_m_s * sc.dt_s * math.sin(math.pi / 4) / 2.0
    return replace(sc, clearance="samples", safety_distance_m=margin)


def run_case(case: Ch7Case, faithful: bool) -> Ch7Row:
    """Plan one case through the dispatcher and estimate each vehicle's energy."""
    thesis = THESIS_CH7.get((case.figure, case.planner), "")
    try:
        from companion.planning.registry import load_scenario, plan_scenario, with_planner

        sc = with_planner(load_scenario(EXAMPLES / case.scenario_file), case.planner)
        if sc.dt_s != case.dt_s:
            sc = replace(sc, dt_s=case.dt_s)
        if case.figure == "7.1":  # the thesis's own problem: eq. 7.8 at the samples, margin
            sc = thesis_eq_7_8(sc)  # v_max·δt·sin(π/4)/2
        t0 = time.perf_counter()
        result = plan_scenario(sc)
        wall = time.perf_counter() - t0
    except PlanningError as exc:
        return Ch7Row(case, thesis, f"failed: {exc.cause}", note=exc.message)
    except (ImportError, NotImplementedError) as exc:
        return Ch7Row(case, thesis, "planner missing", note=repr(exc))
    except Exception as exc:  # noqa: BLE001 - a report row, not a crash (module docstring)
        return Ch7Row(case, thesis, "failed: crashed", note=repr(exc))
    fast, flown, notes = [], [], []
    for tr in result.vehicles:
        samples = TrajectorySamples.from_held(tr.t_s, tr.position_m, tr.velocity_m_s,
                                              tr.acceleration_m_s2)
        fast.append(samples.fast())
        if faithful:
            try:
                flown.append(samples.faithful())
            except PlanningError as exc:
                notes.append(f"SITL flight of {tr.id} failed: {exc.message}")
            except Exception as exc:  # noqa: BLE001
                notes.append(f"SITL flight of {tr.id} crashed: {exc!r}")
    if not all(tr.held_acceleration for tr in result.vehicles):
        notes.append("not a held-acceleration plan: densified as if it were")
    return Ch7Row(case, thesis, result.status, result.solve_time_s, wall,
                  tuple(tr.path_length_m for tr in result.vehicles), result.cost, result.gap,
                  float(max(tr.t_s[-1] for tr in result.vehicles)), tuple(fast), tuple(flown),
                  "; ".join(notes), result)


def run_ch7(quick: bool, faithful: bool, tick: Callable[[str], None]) -> list[Ch7Row]:
    rows = []
    for case in CASES_QUICK if quick else CASES_FULL:
        tick(f"ch. 7: fig {case.figure} {case.planner} dt={case.dt_s:g}")
        rows.append(run_case(case, faithful))
    return rows


def _f(x: float | None, fmt: str) -> str:
    return "–" if x is None or not np.isfinite(x) else format(x, fmt)


def _length_vs_optacc(row: Ch7Row, rows: list[Ch7Row]) -> str:
    ref = [r for r in rows if r.case.scene == row.case.scene and r.case.dt_s == row.case.dt_s
           and r.case.planner == "optacc" and r.ok]
    if not ref or not row.ok or row.case.planner == "optacc":
        return ""
    base = ref[0].path_lengths_m
    pct = [100.0 * (a / b - 1.0) for a, b in zip(row.path_lengths_m, base, strict=True)]
    return "length vs OPTACC: " + ", ".join(f"{p:+.1f} %" for p in pct)


def ch7_markdown(rows: list[Ch7Row]) -> str:
    lines = [
        "## Chapter 7 — OPTACC and IRRTOPT* (figs. 7.1–7.5)",
        "",
        "Scene of section 7.2: start (0, 0), goal (5, 10), box (2, 5)–(3, 6), T = 7 s, "
        "v_max = 2 m/s, a_max = 2 m/s² (figs. 7.4–7.5: two UAVs, scenario files in "
        "`examples/`). Cost = Σ‖u_t‖² over steps and vehicles as eq. 7.6 (not × δt, so costs at "
        "different δt are not comparable); ∫‖a‖²dt = cost × δt. Energy: whole T, summed over "
        "vehicles; power: mean per vehicle, hover at 3 m. Fast = flatness estimate of the "
        "densified plan, SITL = flown at 4 ms. Solve time = the planner's own, wall = whole "
        "dispatcher call on this machine (the thesis's hardware is its table 2.1). The "
        "captions of figs. 7.2–7.3 speak of a circle-shaped obstacle whose size the thesis "
        "does not print: these rows keep the box of fig. 7.1. The extra circles of the fig. 7.5 "
        "scene are the scenario file's (the thesis gives no coordinates for them).",
        "",
        "| fig | planner | δt (s) | status | solve (s) | wall (s) | path length (m) | cost Σ‖u‖² "
        "| ∫‖a‖²dt | E fast (Wh) | E SITL (Wh) | P fast (W) | P SITL (W) | rms track (m) "
        "| thesis | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fast, flown = Ch7Row.total(r.fast), Ch7Row.total(r.faithful)
        rms = max((e.rms_error_m for e in r.faithful), default=None)
        lengths = " / ".join(f"{x:.2f}" for x in r.path_lengths_m) or "–"
        integral = None if r.cost is None else r.cost * r.case.dt_s
        note = "; ".join(x for x in (r.note, _length_vs_optacc(r, rows)) if x)
        status = r.status
        if r.gap is not None and r.gap > 1e-3:
            status += f" (gap {100 * r.gap:.1f} %)"
        lines.append(
            f"| {r.case.figure} | {r.case.planner.upper()} | {r.case.dt_s:g} | {status} "
            f"| {_f(r.solve_time_s, '.3f')} | {_f(r.wall_time_s, '.3f')} | {lengths} "
            f"| {_f(r.cost, '.3f')} | {_f(integral, '.3f')} "
            f"| {_f(fast and fast[0], '.4f')} | {_f(flown and flown[0], '.4f')} "
            f"| {_f(fast and fast[1], '.2f')} | {_f(flown and flown[1], '.2f')} "
            f"| {_f(rms, '.3f')} | {r.thesis} | {note} |")
    return "\n".join(lines) + "\n"


def _draw_obstacles(ax, obstacles, safety_m: float) -> None:
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Rectangle

    from companion.planning.geometry import Box, Circle

    for o in obstacles:
        if isinstance(o, Box):
            (x0, y0), (x1, y1) = o.min_m[:2], o.max_m[:2]
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.3"))
            ax.add_patch(Rectangle((x0 - safety_m, y0 - safety_m), x1 - x0 + 2 * safety_m,
                                   y1 - y0 + 2 * safety_m, fill=False, ls=":", color="0.3"))
        elif isinstance(o, Circle):
            ax.add_patch(CirclePatch(o.center_m, o.radius_m, color="0.3"))
            ax.add_patch(CirclePatch(o.center_m, o.radius_m + safety_m, fill=False, ls=":",
                                     color="0.3"))


def plot_ch7(rows: list[Ch7Row], out_dir: Path) -> list[Path]:
    """One figure per thesis figure: paths over the obstacles, and |v|, |a| against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from companion.planning.registry import load_scenario

    written = []
    groups = {
        "7.1": [r for r in rows if r.case.figure == "7.1"],
        "7.2-7.3": [r for r in rows if r.case.scene == "one" and r.case.dt_s == 1.0],
        "7.4": [r for r in rows if r.case.figure == "7.4"],
        "7.5": [r for r in rows if r.case.figure == "7.5"],
    }
    for fig_id, group in groups.items():
        ok = [r for r in group if r.ok]
        if not ok:
            continue
        sc = load_scenario(EXAMPLES / ok[0].case.scenario_file)
        fig, (ax, ax_v, ax_a) = plt.subplots(1, 3, figsize=(14, 4.8),
                                             gridspec_kw={"width_ratios": [1.2, 1, 1]})
        _draw_obstacles(ax, sc.obstacles, sc.safety_distance_m)
        for i, r in enumerate(ok):
            label = f"{r.case.planner.upper()} δt={r.case.dt_s:g}"
            for j, tr in enumerate(r.result.vehicles):
                colour = f"C{i}"
                ls = "-" if j == 0 else "--"
                ax.plot(tr.dense_position_m[:, 0], tr.dense_position_m[:, 1], ls, color=colour,
                        label=label if j == 0 else None)
                ax.plot(tr.position_m[:, 0], tr.position_m[:, 1], ".", color=colour)
                ax_v.plot(tr.t_s, np.linalg.norm(tr.velocity_m_s, axis=1), ls, color=colour,
                          label=label if j == 0 else None)  # linear between samples (eq. 7.5)
                ax_a.step(tr.t_s, np.linalg.norm(tr.acceleration_m_s2, axis=1), ls,
                          where="post", color=colour)
        ax.set_aspect("equal")
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
        ax.set_title(f"thesis fig. {fig_id} (ours)")
        ax.legend(fontsize=7)
        ax_v.set_title("|v| (m/s)")
        ax_a.set_title("|a| held per step (m/s²)")
        for a in (ax, ax_v, ax_a):
            a.grid(True, alpha=0.3)
        for a in (ax_v, ax_a):
            a.set_xlabel("t (s)")
        fig.tight_layout()
        path = out_dir / f"fig{fig_id.replace('.', '_').replace('-7_', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
