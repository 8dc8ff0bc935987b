"""The two example studies' own figures from a results directory (examples/campaigns/).

- ``energy``: every planner's flown energy over AUTO's on the same mission (same shape, seed and
  wind: the tasks share the scenario, so the pairs are common random numbers), per planner and
  wind level: median, IQR, n, failures; and planned over flown energy, tracking RMS;
- ``irrt``: IRRTOPT*'s success rate and cost over the best cost known for the scene (the least
  cost any task of the same scenario and seed reached, at any budget) per obstacle density and
  sample budget, with the solve time; and the recommended budget: the smallest whose success
  rate is within 5 points of the best budget's and whose cost ratio's upper quartile is ≤ 1.02
  (three scenes in four within 2 % of the best known) at every density.

``python -m ecoswarm.campaign.studies energy|irrt DIR [--out DIR]`` reads a campaign results
directory (``ecoswarm campaign``'s) and writes ``<study>.md`` and a PNG figure; ``ecoswarm
campaign report DIR`` gives the generic per-factor tables beside it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RECOMMEND_SUCCESS_SLACK = 0.05
RECOMMEND_COST_RATIO = 1.02


def read_rows(directory: Path) -> list[dict]:
    """The directory's rows (``results.read_rows``: one per key); FileNotFoundError if none."""
    from ecoswarm.campaign.results import read_rows as rows_of

    rows = rows_of(directory)
    if not rows:
        raise FileNotFoundError(f"no campaign results under {directory}")
    return rows


@dataclass(frozen=True, slots=True)
class Summary:
    n: int
    median: float
    q1: float
    q3: float

    @staticmethod
    def of(values: Iterable[float]) -> Summary:
        v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
        if v.size == 0:
            return Summary(0, float("nan"), float("nan"), float("nan"))
        q1, med, q3 = np.percentile(v, [25, 50, 75])
        return Summary(int(v.size), float(med), float(q1), float(q3))

    def text(self, fmt: str = "{:.3f}") -> str:
        if self.n == 0:
            return "–"
        return f"{fmt.format(self.median)} [{fmt.format(self.q1)}, {fmt.format(self.q3)}]"


def _scene(r: dict, drop: tuple[str, ...] = ()) -> str:
    """The mission a row flew: scenario (less ``drop``) and seed, as text."""
    sc = {k: v for k, v in json.loads(r["scenario"]).items() if k not in drop}
    return json.dumps(sc, sort_keys=True) + f"#{r['seed']}"


# -- energy ----------------------------------------------------------------------------------
def energy_table(rows: list[dict]) -> tuple[list[dict], dict]:
    """One line per (planner, wind): ratio to AUTO, planned/flown, tracking; and the ratios."""
    auto = {_scene(r): r["flown_energy_wh"] for r in rows
            if r["planner"] == "auto" and r["status"] == "ok"}
    groups: dict[tuple[str, float], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["planner"], float(json.loads(r["scenario"])["wind_speed_m_s"]))].append(r)
    lines, ratios = [], {}
    for (planner, wind), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        ok = [r for r in rs if r["status"] == "ok"]
        ratio = [r["flown_energy_wh"] / auto[_scene(r)] for r in ok if _scene(r) in auto]
        ratios[(planner, wind)] = ratio
        lines.append({
            "planner": planner, "wind_m_s": wind, "tasks": len(rs),
            "failed": len(rs) - len(ok),
            "ratio": Summary.of(ratio),
            "flown_wh": Summary.of(r["flown_energy_wh"] for r in ok),
            "planned_over_flown": Summary.of(r["planned_energy_wh"] / r["flown_energy_wh"]
                                             for r in ok if r["planned_energy_wh"]),
            "duration_s": Summary.of(r["flown_duration_s"] for r in ok),
            "tracking_rms_m": Summary.of(r["tracking_rms_m"] for r in ok),
            "failures": sorted({r["failure"][:80] for r in rs if r["status"] != "ok"})})
    return lines, ratios


def energy_markdown(lines: list[dict]) -> str:
    head = ("| wind (m/s) | planner | tasks | failed | flown energy × AUTO, median [IQR] | "
            "flown Wh | planned ÷ flown | flown s | tracking RMS (m) |\n"
            "|---|---|---|---|---|---|---|---|---|")
    body = [f"| {ln['wind_m_s']:g} | {ln['planner']} | {ln['tasks']} | {ln['failed']} | "
            f"{ln['ratio'].text()} | {ln['flown_wh'].text('{:.2f}')} | "
            f"{ln['planned_over_flown'].text()} | {ln['duration_s'].text('{:.1f}')} | "
            f"{ln['tracking_rms_m'].text('{:.2f}')} |" for ln in lines]
    fails = [f"- {ln['planner']} at {ln['wind_m_s']:g} m/s: " + "; ".join(ln["failures"])
             for ln in lines if ln["failures"]]
    return "\n".join([head, *body, "", *fails])


def energy_figure(ratios: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    planners = sorted({p for p, _ in ratios if p != "auto"})
    winds = sorted({w for _, w in ratios})
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / max(len(winds), 1)
    for k, w in enumerate(winds):
        data = [ratios.get((p, w), []) or [np.nan] for p in planners]
        pos = np.arange(len(planners)) + (k - (len(winds) - 1) / 2) * width
        b = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                       showfliers=False)
        for patch in b["boxes"]:
            patch.set_facecolor(f"C{k}")
            patch.set_alpha(0.6)
        ax.plot([], [], color=f"C{k}", lw=6, alpha=0.6, label=f"wind {w:g} m/s")
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xticks(np.arange(len(planners)), planners)
    ax.set_ylabel("flown energy ÷ AUTO's, same mission")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- IRRT* budget ----------------------------------------------------------------------------
def irrt_table(rows: list[dict]) -> tuple[list[dict], int | None]:
    best: dict[str, float] = {}
    for r in rows:
        if r["status"] == "ok" and r["cost"] is not None:
            s = _scene(r)
            best[s] = min(best.get(s, np.inf), r["cost"])
    groups: dict[tuple[float, int], list[dict]] = defaultdict(list)
    for r in rows:
        dens = float(json.loads(r["scenario"])["obstacle_density"])
        groups[(dens, int(json.loads(r["options"]).get("irrt_samples", 0)))].append(r)
    lines = []
    for (dens, budget), rs in sorted(groups.items()):
        ok = [r for r in rs if r["status"] == "ok"]
        lines.append({
            "density": dens, "budget": budget, "tasks": len(rs), "ok": len(ok),
            "success": len(ok) / len(rs) if rs else float("nan"),
            "ratio": Summary.of(r["cost"] / best[_scene(r)] for r in ok
                                if r["cost"] is not None and best.get(_scene(r), 0) > 0),
            "solve_s": Summary.of(r["solve_time_s"] for r in ok),
            "obstacles": Summary.of(r["n_obstacles"] for r in rs),
            "failures": sorted({r["failure"][:80] for r in rs if r["status"] != "ok"})})
    return lines, recommend(lines)


def recommend(lines: list[dict]) -> int | None:
    """The smallest budget within RECOMMEND_SUCCESS_SLACK of the best success rate and with an
    upper-quartile cost ratio ≤ RECOMMEND_COST_RATIO, at every density."""
    budgets = sorted({ln["budget"] for ln in lines})
    by = {(ln["density"], ln["budget"]): ln for ln in lines}
    densities = sorted({ln["density"] for ln in lines})
    for b in budgets:
        good = True
        for d in densities:
            best = max(by[(d, x)]["success"] for x in budgets if (d, x) in by)
            ln = by.get((d, b))
            if ln is None or ln["success"] < best - RECOMMEND_SUCCESS_SLACK or \
                    not ln["ratio"].q3 <= RECOMMEND_COST_RATIO:
                good = False
                break
        if good:
            return b
    return None


def irrt_markdown(lines: list[dict], pick: int | None) -> str:
    head = ("| C_obst/C_space | samples | tasks | success | cost ÷ best known, median [IQR] | "
            "solve s, median [IQR] | obstacles |\n|---|---|---|---|---|---|---|")
    body = [f"| {ln['density']:.0%} | {ln['budget']} | {ln['tasks']} | "
            f"{ln['success']:.0%} ({ln['ok']}) | {ln['ratio'].text()} | "
            f"{ln['solve_s'].text('{:.2f}')} | {ln['obstacles'].text('{:.0f}')} |"
            for ln in lines]
    fails = [f"- {ln['density']:.0%}, {ln['budget']} samples: " + "; ".join(ln["failures"])
             for ln in lines if ln["failures"]]
    rec = (f"Recommended budget: **{pick} samples** (rule: ecoswarm.campaign.studies.recommend)"
           if pick is not None else "No budget meets the rule at every density.")
    return "\n".join([head, *body, "", rec, "", *fails])


def irrt_figure(lines: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(12, 3.8))
    for k, d in enumerate(sorted({ln["density"] for ln in lines})):
        ls = [ln for ln in lines if ln["density"] == d]
        b = [ln["budget"] for ln in ls]
        a1.plot(b, [ln["success"] for ln in ls], "o-", color=f"C{k}", label=f"{d:.0%}")
        a2.errorbar(b, [ln["ratio"].median for ln in ls],
                    yerr=[[ln["ratio"].median - ln["ratio"].q1 for ln in ls],
                          [ln["ratio"].q3 - ln["ratio"].median for ln in ls]],
                    fmt="o-", color=f"C{k}", capsize=3)
        a3.plot(b, [ln["solve_s"].median for ln in ls], "o-", color=f"C{k}")
    for ax, label in ((a1, "success rate"), (a2, "cost ÷ best known (median, IQR)"),
                      (a3, "solve time, median (s)")):
        ax.set_xscale("log")
        ax.set_xlabel("IRRT* samples")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    a1.legend(title="C_obst/C_space", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ecoswarm.campaign.studies")
    p.add_argument("study", choices=("energy", "irrt"))
    p.add_argument("results", type=Path)
    p.add_argument("--out", type=Path, default=None, help="where to write (the results dir)")
    args = p.parse_args(argv)
    out = args.out or args.results
    out.mkdir(parents=True, exist_ok=True)
    try:
        rows = read_rows(args.results)
    except FileNotFoundError as exc:
        print(f"studies: {exc}", file=sys.stderr)
        return 2
    if args.study == "energy":
        lines, ratios = energy_table(rows)
        text = energy_markdown(lines)
        energy_figure(ratios, out / "energy_ratio.png")
    else:
        lines, pick = irrt_table(rows)
        text = irrt_markdown(lines, pick)
        irrt_figure(lines, out / "irrt_budget.png")
    (out / f"{args.study}.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
