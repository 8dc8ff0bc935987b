"""The soak's invariants in one simulated minute: 10 SITL vehicles fly AUTO missions uploaded
through the GCS, 50 WebSocket clients in two processes stay connected and get telemetry of
every vehicle, RSS is sampled. Speed and latency are bench figures (`ecoswarm bench
reliability --only soak`), never asserted here."""

from __future__ import annotations

from pathlib import Path

from ecoswarm.reliability.soak import soak
from ecoswarm.reliability.soak_clients import ClientStats, Histogram, record
from ecoswarm.reliability.soak_report import distances_m, render
from ecoswarm.reliability.soak_types import SoakConfig, flying


def test_client_bookkeeping_counts_gaps_duplicates_and_windows() -> None:
    stats = ClientStats()
    for tb in (900, 1000, 1000, 1100, 1400, 2100):  # 1000 twice (a HEARTBEAT snapshot)
        record(stats, {"sysid": 3, "time_boot_ms": tb, "server_time": 10.0, "lat": 44.0,
                       "lon": 26.0, "alt_amsl_m": 80.0 + tb / 100}, 10.002, 1000, 1000, 100.0,
               True)
    w0, w1 = stats.windows[0], stats.windows[1]
    assert (w0.snapshots, w0.positions, w0.lost) == (4, 3, 2)  # 1200, 1300 missing; 900 early
    assert (w1.snapshots, w1.positions, w1.lost) == (1, 1, 6)
    assert stats.sysids == {3} and abs(stats.distance_m[3] - 11.0) < 1e-6
    h = Histogram()
    for ms in range(1, 101):
        h.add(float(ms))
    assert 50.0 <= h.quantile_ms(0.5) <= 50.0 * 1.05 * 1.05
    assert 95.0 <= h.quantile_ms(0.95) <= 95.0 * 1.05 * 1.05


def test_battery_capacity_parameter_sizes_the_pack() -> None:
    """The soak's hour on one pack rests on BATT_CAPACITY reaching the battery model."""
    from firmware_sitl.vehicle import Vehicle, VehicleConfig

    v = Vehicle(VehicleConfig(noise=False))
    v.params.set("BATT_CAPACITY", 60000, persist=False)
    assert v.battery.capacity_mah == 60000.0
    v.battery.draw(200.0, 360.0)  # 200 W for 6 min: ~1.6 Ah of 60 Ah
    assert 96.0 < v.battery.state.remaining_pct(v.battery.capacity_mah) < 99.0


def test_soak_one_simulated_minute(tmp_path: Path) -> None:
    cfg = SoakConfig(sim_duration_s=60.0, window_s=30.0, sample_period_s=2.0, speedup=5.0)
    r = soak(cfg, tmp_path)
    assert not r.problems, r.problems
    assert r.samples and r.samples[-1].sim_s >= cfg.sim_duration_s
    last = r.samples[-1].vehicles
    assert len(last) == cfg.vehicles and all(flying(v) for v in last), \
        [(v["sysid"], v["mode"], v["armed"], v["mission_seq"]) for v in last]
    assert len(r.clients) == cfg.clients
    assert [c["disconnects"] for c in r.clients] == [0] * cfg.clients
    every = list(range(1, cfg.vehicles + 1))
    assert all(c["sysids"] == every for c in r.clients)
    assert all(c["windows"][k]["positions"] > 0 for c in r.clients for k in ("0", "1"))
    for name in ("sitl", "gcs", "clients"):
        assert all(s.procs[name].rss_mb > 0 and s.procs[name].fds > 0 for s in r.samples)
    dist = distances_m(r)  # they flew: at least 0.5 m/s on average over the minute
    assert sorted(dist) == every and min(dist.values()) > 30.0, dist
    section = render(r)
    assert "| 0-0.5 |" in section.markdown and "| 0.5-1 |" in section.markdown
