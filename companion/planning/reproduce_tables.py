"""Thesis table 6.1 reproduced: energy by objective and acceleration limit, WP3 / WP4 / WP6.

The thesis (6.4) plans each mission with Algorithm 3 (segment times 2·sqrt(d / a_max)) for the
four Euler-Lagrange objectives (eq. 6.1-6.2: min velocity, acceleration, jerk, snap), flies it
in simulation at 4 ms and integrates the rotor power. We do the same with
``plan_min_derivative(..., allocation="thesis")`` (Algorithm 3 times exactly, not stretched to
honour a_max: the thesis does not stretch) and ``companion.planning.energy`` (fast and
faithful). Only the cells the thesis fills are planned and compared; its "–" cells are left out.

Table 6.1's unit reads "Wh", but its 195-222 are the magnitude of the F450's mean electrical
power in W (hover ≈ 193 W; a 3S 3000 mAh pack holds ~33 Wh): we print both our energy (Wh)
and mean power (W), and compare the thesis's numbers to the mean power.

The thesis prints no coordinates for these flights: ``examples/thesis_table6_1_missions.json``
defines our own, near its GPS-hold point (table 5.1), with the point counts and shapes of the
figures named in the table's caption (5.12 → WP3, 5.6 → WP4, 5.10 → WP6).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from companion.planning.energy import EnergyEstimate, TrajectorySamples
from companion.planning.errors import InvalidInput, PlanningError
from companion.planning.polynomial import PLANNER_ORDERS
from companion.planning.timing import plan_min_derivative

MISSIONS_FILE = Path(__file__).resolve().parents[2] / "examples" / "thesis_table6_1_missions.json"
MISSION_IDS = ("WP3", "WP4", "WP6")
OBJECTIVES = ("minvel", "minacc", "minjerk", "minsnap")
OBJECTIVE_LABELS = {"minvel": "min ṙ (vel)", "minacc": "min r̈ (acc)",
                    "minjerk": "min r⃛ (jerk)", "minsnap": "min r⁽⁴⁾ (snap)"}
PLOT_LABELS = {"minvel": "min vel", "minacc": "min acc", "minjerk": "min jerk",
               "minsnap": "min snap"}
A_MAX_M_S2 = (0.1, 0.5, 1.0, 2.0)

# Thesis table 6.1, as printed ("Wh"; read as mean power, W), columns WP3, WP4, WP6; None = "-".
# The print repeats "min r̈" for the third row: by section 6.3 it is the jerk (r⃛) row.
THESIS_TABLE_6_1: dict[tuple[float, str], tuple[float | None, float | None, float | None]] = {
    (0.1, "minvel"): (196.12, 197.79, None),
    (0.1, "minacc"): (195.18, 196.31, 196.11),
    (0.1, "minjerk"): (195.0, 195.46, 195.27),
    (0.1, "minsnap"): (194.88, 195.23, 195.14),
    (0.5, "minvel"): (None, None, None),
    (0.5, "minacc"): (195.96, 197.23, 196.42),
    (0.5, "minjerk"): (195.79, 198.97, 196.35),
    (0.5, "minsnap"): (195.29, 197.07, 196.23),
    (1.0, "minvel"): (None, None, None),
    (1.0, "minacc"): (198.92, 203.24, 199.8),
    (1.0, "minjerk"): (198.96, 206.88, 199.35),
    (1.0, "minsnap"): (198.16, None, 200.47),
    (2.0, "minvel"): (None, None, None),
    (2.0, "minacc"): (202.94, 222.55, 212.62),
    (2.0, "minjerk"): (202.24, None, 212.59),
    (2.0, "minsnap"): (202.27, None, 212.79),
}


@dataclass(frozen=True)
class Mission:
    """A GPS mission converted to local ENU (x east, y north, z up, m) around ``home``."""

    id: str
    figure: str
    description: str
    waypoints_geodetic: tuple[tuple[float, float, float], ...]  # lat °, lon °, alt above home m
    waypoints_enu_m: np.ndarray  # (K, 3)

    @property
    def path_length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.waypoints_enu_m, axis=0), axis=1)))


@dataclass(frozen=True)
class MissionSet:
    note: str
    home: tuple[float, float, float]  # lat °, lon °, altitude AMSL m
    v_max_m_s: float
    missions: tuple[Mission, ...]


def load_missions(path: Path = MISSIONS_FILE) -> MissionSet:
    """Read the missions file; waypoints → ENU with pymap3d.geodetic2enu. Typed errors."""
    try:
        raw = json.loads(Path(path).read_text())
        home = raw["home"]
        h = (float(home["latitude_deg"]), float(home["longitude_deg"]),
             float(home["altitude_amsl_m"]))
        missions = []
        for m in raw["missions"]:
            geo = tuple((float(w["latitude_deg"]), float(w["longitude_deg"]),
                         float(w["altitude_rel_m"])) for w in m["waypoints"])
            e, n, u = pymap3d.geodetic2enu(np.array([g[0] for g in geo]),
                                           np.array([g[1] for g in geo]),
                                           h[2] + np.array([g[2] for g in geo]), *h)
            missions.append(Mission(str(m["id"]), str(m["figure"]), str(m["description"]), geo,
                                    np.column_stack((e, n, u))))
        return MissionSet(str(raw["note"]), h, float(raw["v_max_m_s"]), tuple(missions))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InvalidInput(f"cannot read missions file {path}: {exc!r}", field=None) from exc


@dataclass(frozen=True)
class Table61Row:
    mission: str
    objective: str
    a_max_m_s2: float
    thesis_w: float | None
    duration_s: float | None = None
    path_length_m: float | None = None
    fast: EnergyEstimate | None = None
    faithful: EnergyEstimate | None = None
    note: str = ""

    def to_dict(self) -> dict:
        return {
            "mission": self.mission, "objective": self.objective, "a_max_m_s2": self.a_max_m_s2,
            "thesis_w": self.thesis_w, "duration_s": self.duration_s,
            "path_length_m": self.path_length_m,
            "fast": None if self.fast is None else self.fast.summary(),
            "faithful": None if self.faithful is None else self.faithful.summary(),
            "note": self.note,
        }


def table_cases(quick: bool) -> list[tuple[str, str, float]]:
    """(mission, objective, a_max) of the cells the thesis fills; ``quick``: WP3 at 0.1 and
    2 m/s² only (0.1 is the only limit with a minimum-velocity cell)."""
    missions = ("WP3",) if quick else MISSION_IDS
    limits = (0.1, 2.0) if quick else A_MAX_M_S2
    return [(m, o, a) for a in limits for o in OBJECTIVES for m in missions
            if THESIS_TABLE_6_1[(a, o)][MISSION_IDS.index(m)] is not None]


def run_table_6_1(mset: MissionSet, cases: list[tuple[str, str, float]], faithful: bool,
                  tick: Callable[[str], None]) -> list[Table61Row]:
    """Plan and estimate each case; a planner or flight failure becomes the row's note."""
    by_id = {m.id: m for m in mset.missions}
    rows = []
    for mission_id, objective, a_max in cases:
        tick(f"table 6.1: {mission_id} {objective} a_max={a_max:g}")
        thesis = THESIS_TABLE_6_1[(a_max, objective)][MISSION_IDS.index(mission_id)]
        mission = by_id.get(mission_id)
        if mission is None:
            rows.append(Table61Row(mission_id, objective, a_max, thesis,
                                   note="mission missing from the missions file"))
            continue
        try:
            poly = plan_min_derivative(mission.waypoints_enu_m, PLANNER_ORDERS[objective],
                                       mset.v_max_m_s, a_max, allocation="thesis")
        except PlanningError as exc:
            rows.append(Table61Row(mission_id, objective, a_max, thesis,
                                   note=f"planner failed: {exc.cause}: {exc.message}"))
            continue
        except Exception as exc:  # noqa: BLE001 - a report row, not a crash (module docstring)
            rows.append(Table61Row(mission_id, objective, a_max, thesis,
                                   note=f"planner crashed: {exc!r}"))
            continue
        samples = TrajectorySamples.from_polynomial(poly)
        fast = samples.fast()
        notes = []
        if objective == "minvel":
            notes.append("velocity jumps at waypoints: fast estimate omits the impulses")
        flown = None
        if faithful:
            try:
                flown = samples.faithful()
            except PlanningError as exc:
                notes.append(f"SITL flight failed: {exc.message}")
            except Exception as exc:  # noqa: BLE001
                notes.append(f"SITL flight crashed: {exc!r}")
        rows.append(Table61Row(mission_id, objective, a_max, thesis, poly.duration_s,
                               mission.path_length_m, fast, flown, "; ".join(notes)))
    return rows


def _f(x: float | None, fmt: str) -> str:
    return "–" if x is None or not np.isfinite(x) else format(x, fmt)


def table_6_1_pivot(rows: list[Table61Row]) -> str:
    """Markdown in the thesis's layout: a_max × objective rows, per mission Wh | W | thesis W.

    Our numbers are the SITL flight's; a value marked * is the fast estimate (no flight).
    """
    missions = [m for m in MISSION_IDS if any(r.mission == m for r in rows)]
    by = {(r.a_max_m_s2, r.objective, r.mission): r for r in rows}
    head = "| a_max (m/s²) | objective | " + " | ".join(
        f"{m} E (Wh) | {m} P (W) | {m} thesis" for m in missions) + " |"
    lines = [head, "|---|---|" + "---|" * (3 * len(missions))]
    keys = sorted({(r.a_max_m_s2, OBJECTIVES.index(r.objective)) for r in rows})
    for a_max, k in keys:
        objective = OBJECTIVES[k]
        cells = []
        for m in missions:
            r = by.get((a_max, objective, m))
            est = None if r is None else (r.faithful or r.fast)
            star = "" if r is None or r.faithful is not None else "*"
            cells += [_f(est and est.energy_wh, ".3f") + star,
                      _f(est and est.mean_power_w, ".2f") + star,
                      _f(None if r is None else r.thesis_w, ".2f")]
        lines.append(f"| {a_max:g} | {OBJECTIVE_LABELS[objective]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _power(r: Table61Row) -> float | None:
    est = r.faithful or r.fast
    return None if est is None else est.mean_power_w


def table_6_1_trends(rows: list[Table61Row]) -> list[str]:
    """The table's two trends, ours against the thesis's, in words computed from the rows:
    mean power against a_max per mission and objective, and which objective draws least."""
    lines = []
    for mid in MISSION_IDS:
        sel = [r for r in rows if r.mission == mid and _power(r) is not None]
        if not sel:
            continue
        rising = same = compared = 0
        for objective in OBJECTIVES:
            pts = sorted((r.a_max_m_s2, _power(r), r.thesis_w) for r in sel
                         if r.objective == objective)
            if len(pts) < 2:
                continue
            compared += 1
            ours_up = pts[-1][1] > pts[0][1]
            rising += ours_up
            same += ours_up == (pts[-1][2] > pts[0][2])
        lowest = []
        for a_max in A_MAX_M_S2:
            cell = [r for r in sel if r.a_max_m_s2 == a_max]
            if len(cell) >= 2:
                ours = min(cell, key=lambda r: _power(r))
                theirs = min(cell, key=lambda r: r.thesis_w)
                lowest.append((a_max, ours.objective, theirs.objective))
        agree = sum(o == t for _, o, t in lowest)
        lines.append(
            f"- **{mid}**: mean power rises from the lowest to the highest a_max for {rising} of "
            f"{compared} objectives (the thesis's direction in {same} of {compared}); the "
            f"objective drawing least is the thesis's in {agree} of {len(lowest)} a_max rows ("
            + ", ".join(f"{a:g}: ours {PLOT_LABELS[o]}, thesis {PLOT_LABELS[t]}"
                        for a, o, t in lowest) + ").")
    return lines + [
        "",
        "Why: Algorithm 3 gives every leg T = 2·sqrt(d / a_max), so a larger a_max flies the "
        "same path faster, with larger accelerations and tilts: more thrust during the "
        "accelerations (power grows as T^1.5), but, with forward-flight aerodynamics, less "
        "induced power while cruising faster (translational lift, minimum near 8 m/s). Where "
        "the legs are short, the accelerations dominate and mean power rises with a_max, as "
        "in the thesis; on long legs at moderate speed the cruise saving can win. A higher "
        "derivative order spreads the acceleration more evenly over each leg (lower peaks, "
        "same mean), which is why min snap draws least at small a_max in the thesis; the "
        "thesis's model has no forward-flight power, so its differences between objectives "
        "(< 1 %) come from the accelerations alone.",
    ]


def table_6_1_markdown(rows: list[Table61Row], mset: MissionSet) -> str:
    """Markdown: the thesis-layout pivot, then one line per case with fast and SITL values."""
    lines = [
        "## Table 6.1 — energy by objective and acceleration limit",
        "",
        "Missions: **our own**, defined in `examples/thesis_table6_1_missions.json` near the "
        "thesis's GPS-hold point (44.418163, 26.086555); the thesis prints no coordinates for "
        "its WP3 / WP4 / WP6 flights (figs. 5.12, 5.6, 5.10). Planned with Algorithm 3 times "
        "exactly (T = 2·sqrt(d / a_max) per leg, not stretched: the thesis does not stretch, "
        "so peaks can exceed a_max); only the cells the thesis fills are flown.",
        "",
        "The thesis's column unit says Wh, but its 195–222 are mean electrical power in W "
        "(our hover power is 193.9 W; a 3S 3000 mAh pack holds ~33 Wh). Its numbers are "
        "therefore compared with our **mean power**; energy per flight (Wh) is ours alone.",
        "",
        table_6_1_pivot(rows),
        "Trends, ours against the thesis's:",
        "",
        *table_6_1_trends(rows),
        "",
        "All cases, fast estimate and SITL flight side by side:",
        "",
        "| a_max (m/s²) | objective | mission | duration (s) | E fast (Wh) | E SITL (Wh) "
        "| P fast (W) | P SITL (W) | thesis (W) | P SITL − thesis (W) | rms track (m) | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        f, s = r.fast, r.faithful
        p_sitl = None if s is None else s.mean_power_w
        diff = None if p_sitl is None or r.thesis_w is None else p_sitl - r.thesis_w
        lines.append(
            f"| {r.a_max_m_s2:g} | {OBJECTIVE_LABELS[r.objective]} | {r.mission} "
            f"| {_f(r.duration_s, '.1f')} | {_f(f and f.energy_wh, '.3f')} "
            f"| {_f(s and s.energy_wh, '.3f')} | {_f(f and f.mean_power_w, '.2f')} "
            f"| {_f(p_sitl, '.2f')} | {_f(r.thesis_w, '.2f')} | {_f(diff, '+.2f')} "
            f"| {_f(s and s.rms_error_m, '.3f')} | {r.note} |")
    lines += ["", "Missions (local ENU around home, metres):", ""]
    for m in mset.missions:
        pts = ", ".join(f"({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f})"
                        for p in np.round(m.waypoints_enu_m, 1) + 0.0)
        lines.append(f"- **{m.id}** ({m.figure}, {m.description}): {pts}; "
                     f"{m.path_length_m:.1f} m of straight legs")
    return "\n".join(lines) + "\n"


def plot_table_6_1(rows: list[Table61Row], mset: MissionSet, out_dir: Path) -> list[Path]:
    """Mean power and energy vs a_max per mission and objective, and the mission paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    missions = [m for m in MISSION_IDS if any(r.mission == m for r in rows)]
    fig, axes = plt.subplots(2, len(missions), figsize=(4.5 * len(missions), 7), squeeze=False)
    for col, mid in enumerate(missions):
        for objective, colour in zip(OBJECTIVES, ("C0", "C1", "C2", "C3"), strict=True):
            sel = [r for r in rows if r.mission == mid and r.objective == objective and r.fast]
            if not sel:
                continue
            a = [r.a_max_m_s2 for r in sel]
            label = PLOT_LABELS[objective]
            power = [r.faithful.mean_power_w if r.faithful else r.fast.mean_power_w for r in sel]
            energy = [r.faithful.energy_wh if r.faithful else r.fast.energy_wh for r in sel]
            axes[0, col].plot(a, power, "o-", color=colour, label=f"ours {label}")
            thesis = [(r.a_max_m_s2, r.thesis_w) for r in sel if r.thesis_w is not None]
            if thesis:
                axes[0, col].plot(*zip(*thesis, strict=True), "x--", color=colour,
                                  label=f"thesis {label}")
            axes[1, col].plot(a, energy, "o-", color=colour, label=label)
        axes[0, col].set_title(f"{mid}: mean electrical power")
        axes[0, col].set_ylabel("W")
        axes[1, col].set_title(f"{mid}: energy per flight (ours)")
        axes[1, col].set_ylabel("Wh")
        for ax in axes[:, col]:
            ax.set_xscale("log")
            ax.set_xticks(A_MAX_M_S2, [f"{a:g}" for a in A_MAX_M_S2])
            ax.minorticks_off()
            ax.set_xlabel("a_max (m/s²)")
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    fig.tight_layout()
    path = out_dir / "table6_1_power_energy.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(6, 6))
    for m in mset.missions:
        if m.id not in missions:
            continue
        poly = plan_min_derivative(m.waypoints_enu_m, 4, mset.v_max_m_s, 1.0)
        xy = poly.sample(np.linspace(0.0, poly.duration_s, 400))
        line = ax.plot(xy[:, 0], xy[:, 1], label=f"{m.id} min snap, a_max = 1")[0]
        ax.plot(m.waypoints_enu_m[:, 0], m.waypoints_enu_m[:, 1], "o", color=line.get_color())
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("table 6.1 missions (ours), around 44.418163, 26.086555")
    fig.tight_layout()
    path = out_dir / "table6_1_missions.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written
