"""`ecoswarm bench energy`: fly the matrix, write ``energy.md``, ``energy.json`` and two
plots (``energy.png``: energy per mission per planner; ``profile.png``: speed and power over
one mission) to ``--out`` (artifacts/energy/), and print the table.

    ecoswarm bench energy [--quick] [--only square40,auto,...] [--out DIR] [--speedup 10]
                          [--wind SPD[,FROM_DEG[,TURB]]] [--repeats N] [--planners a,b,...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from ecoswarm.energy_bench.missions import MISSIONS, QUICK_MISSIONS, by_name
from ecoswarm.energy_bench.run import (
    A_MAX_M_S2,
    AUTO_PLANNERS,
    PLANNERS,
    QUICK_PLANNERS,
    V_MAX_M_S,
    Flight,
    Wind,
    run_matrix,
)

DEFAULT_OUT = Path("artifacts/energy")
COLUMNS = ("mission", "wind", "planner", "energy (Wh)", "× auto", "× stop5", "duration (s)",
           "mean P (W)", "max off polyline 3-D / xy / xy est (m)", "GPS error max (m)",
           "max WP miss true / est (m)",
           "track RMS true / est (m)",
           "solve (s)", "planned (Wh)", "landed+disarmed", "status")


def _f(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _ratio(row: Flight, base: Flight | None) -> str:
    if base is None or row.energy_wh is None or not base.energy_wh:
        return "—"
    return f"{row.energy_wh / base.energy_wh:.2f}"


def table(rows: list[Flight]) -> str:
    ok = {(r.mission, r.wind, r.planner): r for r in rows if r.status == "ok"}
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        auto = ok.get((r.mission, r.wind, "auto"))
        stop5 = ok.get((r.mission, r.wind, "auto-stop5"))
        status = r.status if r.status == "ok" else f"{r.status}: {r.reason}"[:120]
        if r.notes:
            status += " (" + "; ".join(r.notes)[:160] + ")"
        off = "—" if r.max_off_polyline_m is None else \
            f"{r.max_off_polyline_m:.2f} / {r.max_off_polyline_xy_m:.2f} / " \
            f"{_f(r.max_off_polyline_est_xy_m)}"
        est = r.companion.get("tracking_rms_m")
        track = "—" if r.track_rms_m is None else f"{r.track_rms_m:.2f} / {_f(est)}"
        landed = "—" if r.landed is None else ("yes" if r.landed and r.disarmed else "no")
        cells = (r.mission, r.wind, r.planner, _f(r.energy_wh, 3), _ratio(r, auto),
                 _ratio(r, stop5), _f(r.duration_s, 1), _f(r.mean_power_w, 1), off,
                 _f(r.gps_error_max_m), f"{_f(r.max_wp_miss_m)} / {_f(r.max_wp_miss_est_m)}",
                 track, _f(r.solve_time_s, 3),
                 _f(r.planned_wh, 3), landed, status)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_energy(rows: list[Flight], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    winds = list(dict.fromkeys(r.wind for r in rows))
    missions = list(dict.fromkeys(r.mission for r in rows))
    planners = list(dict.fromkeys(r.planner for r in rows if r.energy_wh is not None)) or \
        list(dict.fromkeys(r.planner for r in rows))
    fig, axes = plt.subplots(len(winds), 1, figsize=(max(6, 1.6 * len(missions) + 3),
                                                     3.2 * len(winds)), squeeze=False)
    width = 0.8 / max(1, len(planners))
    for ax, wind in zip(axes[:, 0], winds, strict=True):
        x = np.arange(len(missions))
        for k, planner in enumerate(planners):
            vals = []
            for m in missions:
                r = next((r for r in rows if (r.mission, r.wind, r.planner) == (m, wind, planner)
                          and r.status == "ok"), None)
                vals.append(r.energy_wh if r and r.energy_wh is not None else np.nan)
            bars = ax.bar(x + (k - (len(planners) - 1) / 2) * width, vals, width,
                          label=planner)
            ax.bar_label(bars, fmt="%.2f", fontsize=6, padding=1)
        ax.set_xticks(x, missions)
        ax.set_xlim(-0.5, len(missions) - 0.5)
        ax.set_ylabel("energy, arming → touchdown (Wh)")
        ax.set_title(f"wind: {wind}")
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=8, ncol=len(planners), loc="lower right")
    fig.suptitle(f"SITL battery energy per mission (v_max {V_MAX_M_S:g} m/s, a_max "
                 f"{A_MAX_M_S2:g} m/s², noise on)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_profile(rows: list[Flight], path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with_profile = [r for r in rows if r.profile]
    if not with_profile:
        return False
    fig, (ax_v, ax_p) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for r in with_profile:
        p = r.profile
        ax_v.plot(p["t_s"], p["speed_m_s"], lw=1, label=r.planner)
        ax_p.plot(p["t_s"], p["power_w"], lw=1, label=r.planner)
    ax_v.set_ylabel("true ground speed (m/s)")
    ax_p.set_ylabel("electrical power (W, 0.5 s mean)")
    ax_p.set_xlabel("time from arming (s)")
    for ax in (ax_v, ax_p):
        ax.grid(alpha=0.3)
    ax_v.legend(fontsize=8)
    ax_v.set_title(f"{with_profile[0].mission}, {with_profile[0].wind}: speed and power")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, cwd=Path(__file__).resolve().parents[2])
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5,
                               cwd=Path(__file__).resolve().parents[2]).stdout.strip()
        return out.stdout.strip() + (" + uncommitted changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def write_report(rows: list[Flight], out: Path, settings: dict) -> str:
    out.mkdir(parents=True, exist_ok=True)
    md = table(rows)
    plot_energy(rows, out / "energy.png")
    has_profile = plot_profile(rows, out / "profile.png")
    text = ["# bench energy", "",
            f"Commit {settings['commit']}; speed-up {settings['speedup']:g}×; repeats "
            f"{settings['repeats']} (medians); limits v_max {V_MAX_M_S:g} m/s, a_max "
            f"{A_MAX_M_S2:g} m/s²; SITL noise on, GPS receiver "
            f"{settings.get('gps', 'neo_m8')}; wall {settings['wall_s']:.0f} s.", "",
            "Energy and duration: from arming to touchdown, the SITL battery's integrated "
            "energy read in-process. Distances: true position. Track RMS: true position against "
            "the streamed reference (includes the estimator's GPS error) / the companion's own "
            "figure (estimate against reference). `× auto` / `× stop5`: energy "
            "over the same mission and wind flown as AUTO / stop-at-waypoint AUTO at 5 m/s.",
            "", md, "", "![energy per mission](energy.png)", ""]
    if has_profile:
        text += ["![speed and power profile](profile.png)", ""]
    (out / "energy.md").write_text("\n".join(text))
    (out / "energy.json").write_text(json.dumps(
        {"settings": settings, "flights": [r.as_json() for r in rows]}, indent=1))
    return md


def _wind(text: str) -> Wind:
    parts = [float(x) for x in text.split(",")]
    if not 1 <= len(parts) <= 3 or any(p < 0 for p in parts):
        raise argparse.ArgumentTypeError(f"--wind {text!r}: expected SPD[,FROM_DEG[,TURB]]")
    return Wind(*parts)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm bench energy",
                                description="missions × planners × wind flown in the SITL: "
                                            "energy, duration, polyline distance, tracking")
    p.add_argument("--quick", action="store_true",
                   help=f"smoke run: missions {', '.join(QUICK_MISSIONS)}, planners "
                        f"{', '.join(QUICK_PLANNERS)}")
    p.add_argument("--only", default="", metavar="NAMES",
                   help="comma-separated mission and/or planner names (and 'calm'/'wind') to "
                        f"keep; missions {', '.join(m.name for m in MISSIONS)}")
    p.add_argument("--planners", default=None, metavar="NAMES",
                   help=f"planners to fly, in order ({','.join(PLANNERS)}); names other than "
                        "auto* go to the companion")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output dir ({DEFAULT_OUT})")
    p.add_argument("--speedup", type=float, default=10.0,
                   help="simulated time over wall time for SITL and companion (10)")
    p.add_argument("--wind", type=_wind, default=Wind(5.0, 30.0, 0.0),
                   metavar="SPD[,FROM_DEG[,TURB]]",
                   help="the windy case (5,30,0: 5 m/s from 30°); 0 flies calm only")
    p.add_argument("--repeats", type=int, default=1, help="flights per cell; medians (1)")
    p.add_argument("--gps", default=None, metavar="RECEIVER",
                   help="the airframe's GPS receiver to fly: neo_m8 (fitted; ~2 m) or "
                        "zed_f9p_rtk (RTK fixed; ~1 cm), firmware_sitl/airframes/f450.toml")
    p.add_argument("--profile-mission", default=None,
                   help="mission of the speed/power plot (square250, or the first flown)")
    return p


def select(args: argparse.Namespace) -> tuple[list, list[str], list[Wind]]:
    missions = by_name(list(QUICK_MISSIONS)) if args.quick else list(MISSIONS)
    planners = args.planners.split(",") if args.planners else \
        list(QUICK_PLANNERS if args.quick else PLANNERS)
    winds = [Wind()] + ([args.wind] if args.wind.speed_m_s > 0 else [])
    only = [t.strip() for t in args.only.split(",") if t.strip()]
    if only:
        names = {m.name for m in MISSIONS}
        want_m = [t for t in only if t in names]
        want_p = [t for t in only if t not in names and t not in ("calm", "wind")]
        if want_m:
            missions = by_name(want_m)
        if want_p:
            planners = want_p
        if "calm" in only and "wind" not in only:
            winds = winds[:1]
        elif "wind" in only and "calm" not in only:
            winds = winds[1:]
    return missions, planners, winds


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        missions, planners, winds = select(args)
    except ValueError as exc:
        print(f"ecoswarm bench energy: {exc}", file=sys.stderr)
        return 2
    profile_mission = args.profile_mission or (
        "square250" if any(m.name == "square250" for m in missions) else missions[0].name)
    t0 = time.monotonic()

    def progress(f: Flight) -> None:
        figures = "" if f.energy_wh is None else \
            f" {f.energy_wh:.3f} Wh {f.duration_s:.1f} s off {f.max_off_polyline_m:.2f} m"
        print(f"  {f.mission:<10} {f.wind:<16} {f.planner:<11} #{f.repeat} {f.status}"
              f"{figures} [{f.wall_s:.0f} s wall] {f.reason[:100]}", file=sys.stderr,
              flush=True)

    print(f"bench energy: {len(missions)} missions × {len(winds)} wind × {len(planners)} "
          f"planners × {args.repeats} at {args.speedup:g}×", file=sys.stderr, flush=True)
    rows = run_matrix(missions, planners, winds, args.repeats, args.speedup, profile_mission,
                      progress, gps=args.gps)
    settings = {"commit": _commit(), "speedup": args.speedup, "repeats": args.repeats,
                "wall_s": time.monotonic() - t0, "missions": [m.name for m in missions],
                "planners": planners, "winds": [w.label for w in winds],
                "auto_params": AUTO_PLANNERS, "gps": args.gps or "neo_m8"}
    md = write_report(rows, args.out, settings)
    print(md)
    print(f"\nwritten: {args.out}/energy.md, energy.json, energy.png, profile.png "
          f"({settings['wall_s']:.0f} s wall)")
    return 0 if any(r.status == "ok" for r in rows) else 1
