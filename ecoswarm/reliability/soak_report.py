"""Figures and the markdown section of the soak (``ecoswarm.reliability.soak``).

Windows are spans of simulated time (the vehicles' clock) from the moment the flight window
opened; RSS growth is measured from the end of the first window (the warm-up) to the last
sample; latency is GCS publish to client receive (wall ms), from the clients' histograms.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from ecoswarm.reliability import Section
from ecoswarm.reliability.soak_clients import Histogram
from ecoswarm.reliability.soak_storage import storage_figures, storage_goals, storage_lines
from ecoswarm.reliability.soak_types import Sample, SoakResult, flying

# -- figures -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class WindowFigures:
    """One window of ``window_s`` simulated seconds, over all clients and processes."""

    index: int
    wall_s: float  # first to last snapshot the clients received in it
    speedup: float  # simulated over wall seconds
    rss_mb: dict[str, float]  # per process (name), the largest sample in the window
    cpu_pct: dict[str, float]  # per process, of one core (NaN: one sample only)
    latency_p50_ms: float  # GCS publish -> client receive, all clients
    latency_p95_ms: float
    latency_max_ms: float
    msgs_per_client_s: float  # vehicle snapshots
    positions_per_client_s: float
    delivered_pct: float  # positions received / (received + missing)
    lost: int  # positions missing, all clients


def _window_samples(samples: tuple[Sample, ...], k: int, window_s: float) -> list[Sample]:
    """Samples in window ``k``, led by the last one before it (for CPU differences)."""
    before = [s for s in samples if s.sim_s < k * window_s]
    inside = [s for s in samples if k * window_s <= s.sim_s < (k + 1) * window_s]
    return before[-1:] + inside


def windows(r: SoakResult) -> list[WindowFigures]:
    cfg, out = r.config, []
    for k in range(math.ceil(cfg.sim_duration_s / cfg.window_s)):
        ws = [c["windows"][str(k)] for c in r.clients if str(k) in c["windows"]]
        ss = _window_samples(r.samples, k, cfg.window_s)
        if not ws or not ss:
            continue
        hist = Histogram()
        for w in ws:
            hist.merge(Histogram({int(b): n for b, n in w["latency"].items()}))
        span = max(w["last_wall_s"] for w in ws) - min(w["first_wall_s"] for w in ws)
        span = max(span, 1e-3)
        got, lost = sum(w["positions"] for w in ws), sum(w["lost"] for w in ws)
        dt = ss[-1].wall_s - ss[0].wall_s
        cpu = {p: (ss[-1].procs[p].cpu_s - ss[0].procs[p].cpu_s) / dt * 100.0 if dt > 0
               else math.nan for p in ss[0].procs}
        n = len(r.clients)
        out.append(WindowFigures(
            k, span, cfg.window_s / span,
            {p: max(s.procs[p].rss_mb for s in ss[1:] or ss) for p in ss[0].procs}, cpu,
            hist.quantile_ms(0.5), hist.quantile_ms(0.95),
            max(w["latency_max_ms"] for w in ws), sum(w["snapshots"] for w in ws) / n / span,
            got / n / span, 100.0 * got / max(1, got + lost), lost))
    return out


@dataclass(frozen=True, slots=True)
class Growth:
    """RSS (MB) and descriptors of one process from the end of the warm-up to the end."""

    process: str
    baseline_mb: float  # at the end of the first window (warm-up)
    end_mb: float
    per_sim_hour_mb: float
    fds_baseline: int
    fds_end: int

    @property
    def pct(self) -> float:
        return 100.0 * (self.end_mb - self.baseline_mb) / self.baseline_mb


def _warm_end(r: SoakResult) -> Sample:
    """The last sample of the first window (the warm-up), or the first sample."""
    return ([s for s in r.samples if s.sim_s < r.config.window_s] or list(r.samples[:1]))[-1]


def growth(r: SoakResult) -> list[Growth]:
    """RSS and descriptors from the end of the warm-up window to the last sample."""
    base, end = _warm_end(r), r.samples[-1]
    hours = max(end.sim_s - base.sim_s, 1.0) / 3600.0
    return [Growth(p, base.procs[p].rss_mb, end.procs[p].rss_mb,
                   (end.procs[p].rss_mb - base.procs[p].rss_mb) / hours,
                   base.procs[p].fds, end.procs[p].fds) for p in base.procs]


def distances_m(r: SoakResult) -> dict[int, float]:
    """Distance each vehicle flew in the measured span, from the positions a client got."""
    tracked = [c for c in r.clients if c["distance_m"]]
    return {int(k): v for k, v in tracked[0]["distance_m"].items()} if tracked else {}


# -- report ------------------------------------------------------------------------------------

RSS_GROWTH_GOAL_PCT = 20.0  # SITL and GCS, end of the warm-up window to the end
LATENCY_GROWTH_GOAL = 2.0  # p95 of the last window over the first
MIN_MEAN_SPEED_M_S = 1.0  # every vehicle: distance over simulated time, or it did not fly


def _f(x: float, digits: int = 1) -> str:
    return "n/a" if math.isnan(x) else f"{x:.{digits}f}"


def goals(r: SoakResult) -> list[tuple[str, bool, str]]:
    """(goal, met, the figure) for each bound the soak checks."""
    cfg, ws, gs, dist = r.config, windows(r), growth(r), distances_m(r)
    out = [("the simulated time elapsed, no process died", not r.problems,
            f"{r.samples[-1].sim_s:.0f} s of {cfg.sim_duration_s:.0f} s" if r.samples
            else "no sample")]
    for g in gs:
        if g.process in ("sitl", "gcs"):
            out.append((f"{g.process} RSS growth after warm-up < {RSS_GROWTH_GOAL_PCT:g} %",
                        g.pct < RSS_GROWTH_GOAL_PCT,
                        f"{g.pct:+.1f} % ({g.baseline_mb:.1f} -> {g.end_mb:.1f} MB)"))
    if ws:
        ratio = ws[-1].latency_p95_ms / ws[0].latency_p95_ms
        out.append((f"latency p95 of the last window <= {LATENCY_GROWTH_GOAL:g}x the first",
                    ratio <= LATENCY_GROWTH_GOAL,
                    f"{ws[-1].latency_p95_ms:.1f} / {ws[0].latency_p95_ms:.1f} ms = {ratio:.2f}x"))
    disconnects = sum(c["disconnects"] for c in r.clients)
    out.append(("no client disconnected", disconnects == 0 and len(r.clients) == cfg.clients,
                f"{disconnects} disconnects, {len(r.clients)} of {cfg.clients} clients "
                "reported"))
    full = set(range(1, cfg.vehicles + 1))
    blind = sum(set(c["sysids"]) != full for c in r.clients)
    out.append(("every client got telemetry of every vehicle", blind == 0 and bool(r.clients),
                f"{blind} clients missed a vehicle"))
    last = r.samples[-1].vehicles if r.samples else ()
    n_flying = sum(flying(v) for v in last)
    out.append(("every vehicle still flying at the end (armed, AUTO, airborne)",
                n_flying == cfg.vehicles, f"{n_flying} of {cfg.vehicles}"))
    span_s = max(1.0, min(r.samples[-1].sim_s, cfg.sim_duration_s)) if r.samples else 1.0
    slowest = min(dist.values(), default=0.0)
    out.append((f"every vehicle moved (>= {MIN_MEAN_SPEED_M_S:g} m/s on average)",
                len(dist) == cfg.vehicles and slowest / span_s >= MIN_MEAN_SPEED_M_S,
                f"least distance {slowest:.0f} m in {span_s:.0f} s"))
    return out + storage_goals(r)


def render(r: SoakResult) -> Section:
    cfg, ws, gs = r.config, windows(r), growth(r)
    dist = sorted(distances_m(r).values())
    sim = r.samples[-1].sim_s if r.samples else 0.0
    wall = r.samples[-1].wall_s - r.samples[0].wall_s if len(r.samples) > 1 else math.nan
    first_sim = r.samples[0].sim_s if r.samples else 0.0
    achieved = (sim - first_sim) / wall if wall == wall and wall > 0 else math.nan
    measured = ("fixed by the caller" if math.isnan(r.speedup_measured) else
                f"flat-out SITL factor measured first {r.speedup_measured:.1f}x (10 vehicles "
                "in-process, no telemetry), half of it")
    lines = [
        f"{cfg.vehicles} SITL vehicles (one process) flying AUTO square circuits uploaded "
        f"through the GCS API, the GCS with {cfg.vehicles} TCP links, {len(r.clients)} "
        f"WebSocket clients in {cfg.client_procs} processes; {sim / 60:.1f} simulated min "
        f"measured after {r.start_wall_s:.0f} s of start-up and take-off.",
        "",
        f"Speed-up: {measured}; run at {r.speedup_set:g}x; achieved {_f(achieved, 2)}x over "
        "the run. GCS heartbeats at 10 Hz wall; FS_GCS_ENABLE=1 with FS_GCS_TIMEOUT "
        f"{min(120.0, 5 * r.speedup_set):g} s simulated (= 5 s wall); telemetry asked at "
        f"{cfg.ws_rate_hz_wall / r.speedup_set:.3g} Hz simulated (= {cfg.ws_rate_hz_wall:g} Hz "
        f"wall per vehicle), per-client WebSocket cap {cfg.ws_cap_hz_wall:g} Hz per vehicle; "
        f"BATT_CAPACITY {cfg.battery_mah} mAh so one pack lasts the hour "
        "(battery failsafes on). No companion: on two shared cores the SITL, the GCS and the "
        "clients already fill the machine; the companion's links are measured by the links "
        "and crash sections.",
        "",
        "| window (sim min) | wall s | speed-up | RSS SITL / GCS / clients MB | "
        "CPU % SITL / GCS / clients | "
        "latency p50 / p95 / max ms | snapshots per client/s | positions per client/s | "
        "positions delivered |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for w in ws:
        a, b = w.index * cfg.window_s / 60, (w.index + 1) * cfg.window_s / 60
        lines.append(
            f"| {a:g}-{b:g} | {w.wall_s:.0f} | {w.speedup:.2f}x | {w.rss_mb['sitl']:.1f} / "
            f"{w.rss_mb['gcs']:.1f} / {w.rss_mb['clients']:.1f} | "
            f"{' / '.join(_f(w.cpu_pct[p], 0) for p in ('sitl', 'gcs', 'clients'))} | "
            f"{w.latency_p50_ms:.1f} / {w.latency_p95_ms:.1f} / {w.latency_max_ms:.0f} | "
            f"{w.msgs_per_client_s:.1f} | {w.positions_per_client_s:.1f} | "
            f"{w.delivered_pct:.2f} % ({w.lost} lost) |")
    lines += ["", "| process | RSS after warm-up MB | RSS at end MB | growth | MB per sim hour | "
              "open fds (warm-up -> end) |", "|---|---|---|---|---|---|"]
    lines += [f"| {g.process} | {g.baseline_mb:.1f} | {g.end_mb:.1f} | {g.pct:+.1f} % | "
              f"{g.per_sim_hour_mb:+.1f} | {g.fds_baseline} -> {g.fds_end} |" for g in gs]
    if r.samples:
        s, w0 = r.samples[-1], _warm_end(r)
        lines += ["", f"Storage after warm-up -> at the end: SQLite {w0.db_mb:.2f} -> "
                  f"{s.db_mb:.2f} MB, WAL {w0.wal_mb:.2f} -> {s.wal_mb:.2f} MB, tlogs "
                  f"{w0.tlog_mb:.1f} -> {s.tlog_mb:.1f} MB. Distance flown per vehicle "
                  f"(from the positions one client received): min "
                  f"{dist[0] if dist else 0:.0f} m, median "
                  f"{statistics.median(dist) if dist else 0:.0f} m, max "
                  f"{dist[-1] if dist else 0:.0f} m. Battery left at the end: min "
                  f"{min((v['battery_pct'] or 0.0) for v in s.vehicles):.0f} %."]
    lines += storage_lines(r)
    checks = goals(r)
    lines += ["", "| goal | met | figure |", "|---|---|---|"]
    lines += [f"| {g} | {'yes' if ok else '**NO**'} | {fig} |" for g, ok, fig in checks]
    missed = [f"{g}: {fig}" for g, ok, fig in checks if not ok]
    if missed:
        lines += ["", "**Goals missed:** " + "; ".join(missed) + "."]
    lines += [f"\n- {p}" for p in r.problems]
    errors = [e for c in r.clients for e in c["errors"]]
    if errors:
        lines += ["", f"First client errors ({len(errors)} in all):", "```", *errors[:5], "```"]
    figures: dict[str, float | int | str] = {
        "soak_sim_s": round(sim, 1), "soak_speedup_achieved": round(achieved, 2),
        "soak_disconnects": sum(c["disconnects"] for c in r.clients)}
    for g in gs:
        figures[f"soak_rss_growth_pct_{g.process}"] = round(g.pct, 2)
    if ws:
        figures["soak_latency_p95_ms_first"] = round(ws[0].latency_p95_ms, 1)
        figures["soak_latency_p95_ms_last"] = round(ws[-1].latency_p95_ms, 1)
        figures["soak_delivered_pct_min"] = round(min(w.delivered_pct for w in ws), 3)
    figures |= storage_figures(r)
    return Section("Load and soak", "\n".join(lines) + "\n", all(ok for _, ok, _ in checks),
                   figures)

