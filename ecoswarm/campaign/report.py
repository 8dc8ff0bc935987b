"""`ecoswarm campaign report DIR`: summary tables and figures of a campaign's results.

Per swept factor, and per combination of all of them: tasks, success rate (status ok), and
median and IQR (the 25-75 % range) of each figure the rows have, over the ok rows. Written to
``DIR/summary.md`` (printed too) and ``DIR/summary.csv`` (long format: one line per group and
figure); figures ``DIR/<factor>.png`` and ``.svg``: success rate and one box per level of
each figure with data (matplotlib, Agg backend). Only what is in the directory is reported:
a campaign still running, or killed, is summarised as far as it got.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from ecoswarm.campaign.results import ResultsError, read_rows, read_spec
from ecoswarm_common.durable import write_durably

METRICS = ("planned_energy_wh", "flown_energy_wh", "cost", "planned_duration_s",
           "flown_duration_s", "solve_time_s", "path_length_m", "min_clearance_m",
           "min_separation_m", "tracking_rms_m", "tracking_max_m")
MAX_FIGURE_METRICS = 4


def level_of(row: dict[str, Any], factor: str) -> Any:
    """The row's level of ``factor`` (a column, a scenario parameter or a planner option)."""
    if factor in row and factor not in ("scenario", "options"):
        return row[factor]
    for column in ("scenario", "options"):
        doc = json.loads(row[column] or "{}")
        if factor in doc:
            return doc[factor]
    return None


def _label(value: Any) -> str:
    return json.dumps(value) if isinstance(value, list | dict) else str(value)


def _stats(values: list[float]) -> tuple[float, float, float]:
    if not values:
        return (math.nan, math.nan, math.nan)
    q25, med, q75 = np.percentile(np.asarray(values, float), [25, 50, 75])
    return float(med), float(q25), float(q75)


def summarise(rows: list[dict], factors: list[str]) -> list[dict[str, Any]]:
    """Long-format summary: one dict per (grouping, level, metric)."""
    metrics = [m for m in METRICS if any(r[m] is not None for r in rows)]
    groupings = [[f] for f in factors] + ([factors] if len(factors) > 1 else [])
    out = []
    for group in groupings:
        buckets: dict[tuple, list[dict]] = defaultdict(list)
        for r in rows:
            buckets[tuple(_label(level_of(r, f)) for f in group)].append(r)
        for level in sorted(buckets, key=_sort_key):
            members = buckets[level]
            ok = [r for r in members if r["status"] == "ok"]
            for m in metrics:
                med, q25, q75 = _stats([r[m] for r in ok if r[m] is not None])
                out.append({"group": "×".join(group), "level": ", ".join(level),
                            "metric": m, "n": len(members), "ok": len(ok),
                            "success_rate": len(ok) / len(members), "median": med,
                            "q25": q25, "q75": q75})
    return out


def _sort_key(level: tuple) -> tuple:
    def one(s: str) -> tuple:
        try:
            return (0, float(s), "")
        except ValueError:
            return (1, 0.0, s)
    return tuple(one(x) for x in level)


def _fmt(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.4g}"


def markdown(spec: dict, rows: list[dict], summary: list[dict]) -> str:
    statuses = defaultdict(int)
    for r in rows:
        statuses[r["status"]] += 1
    lines = [f"# Campaign {spec['name']} ({spec['kind']})", "",
             f"{len(rows)} rows: " + ", ".join(f"{n} {s}" for s, n in sorted(statuses.items())),
             ""]
    metrics = list(dict.fromkeys(s["metric"] for s in summary))
    for group in dict.fromkeys(s["group"] for s in summary):
        lines += [f"## by {group}", "",
                  "| level | n | success | " + " | ".join(f"{m} median [IQR]"
                                                         for m in metrics) + " |",
                  "|---|---|---|" + "---|" * len(metrics)]
        levels: dict[str, dict[str, dict]] = defaultdict(dict)
        for s in summary:
            if s["group"] == group:
                levels[s["level"]][s["metric"]] = s
        for level, by_metric in levels.items():
            first = next(iter(by_metric.values()))
            cells = [f"{_fmt(s['median'])} [{_fmt(s['q25'])}, {_fmt(s['q75'])}]"
                     for s in (by_metric[m] for m in metrics)]
            lines.append(f"| {level} | {first['n']} | {first['success_rate']:.0%} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    failures = defaultdict(int)
    for r in rows:
        if r["status"] != "ok":
            failures[(r["failure"] or "").split(":")[0]] += 1
    if failures:
        lines += ["## failures", ""] + [f"- {n} × {cause}" for cause, n in
                                         sorted(failures.items(), key=lambda x: -x[1])] + [""]
    return "\n".join(lines)


def figures(directory: Path, rows: list[dict], factors: list[str]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [m for m in METRICS if any(r[m] is not None and r["status"] == "ok"
                                         for r in rows)][:MAX_FIGURE_METRICS]
    written = []
    for f in factors:
        levels = sorted({_label(level_of(r, f)) for r in rows}, key=lambda s: _sort_key((s,)))
        fig, axes = plt.subplots(1, 1 + len(metrics), figsize=(3.2 * (1 + len(metrics)), 3.2),
                                 squeeze=False)
        members = {lv: [r for r in rows if _label(level_of(r, f)) == lv] for lv in levels}
        rate = [sum(r["status"] == "ok" for r in members[lv]) / len(members[lv])
                for lv in levels]
        ax = axes[0][0]
        ax.bar(range(len(levels)), rate)
        ax.set_ylim(0, 1.05)
        ax.set_title("success rate")
        for k, m in enumerate(metrics, start=1):
            data = [[r[m] for r in members[lv] if r["status"] == "ok" and r[m] is not None]
                    for lv in levels]
            ax = axes[0][k]
            ax.boxplot([d if d else [math.nan] for d in data], positions=range(len(levels)))
            ax.set_title(m)
        for ax in axes[0]:
            ax.set_xticks(range(len(levels)), levels, rotation=30, fontsize=7)
            ax.set_xlabel(f)
        fig.tight_layout()
        for ext in ("png", "svg"):
            buf = io.BytesIO()
            fig.savefig(buf, format=ext, dpi=110)
            path = directory / f"{f}.{ext}"
            write_durably(path, buf.getvalue())
            written.append(path)
        plt.close(fig)
    return written


def write_report(directory: Path) -> tuple[str, list[Path]]:
    """Write summary.md, summary.csv and the figures into ``directory``; the markdown."""
    spec = read_spec(directory)
    rows = read_rows(directory)
    factors = list(spec.get("factors", {})) or ["planner"]
    summary = summarise(rows, factors)
    text = markdown(spec, rows, summary)
    write_durably(directory / "summary.md", text.encode())
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["group", "level", "metric", "n", "ok",
                                             "success_rate", "median", "q25", "q75"])
    writer.writeheader()
    writer.writerows(summary)
    write_durably(directory / "summary.csv", buf.getvalue().encode())
    paths = [directory / "summary.md", directory / "summary.csv"]
    if rows:
        paths += figures(directory, rows, factors)
    return text, paths


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="ecoswarm campaign report",
                                description="Summary tables (median, IQR, success rate per "
                                            "factor level) and figures of a campaign")
    p.add_argument("directory", type=Path, help="a campaign results directory")
    args = p.parse_args(argv)
    try:
        text, paths = write_report(args.directory)
    except ResultsError as exc:
        print(f"ecoswarm campaign report: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    print("written: " + ", ".join(p.name for p in paths), file=sys.stderr)
    return 0
