"""The soak's invariants in two simulated minutes: 10 SITL vehicles fly AUTO missions uploaded
through the GCS, 50 WebSocket clients in two processes stay connected and get telemetry of
every vehicle, RSS is sampled; the flight logs stay within a tiny budget (0.3 MB in 15 kB
files: rotation and retention at work all along), and once the SITL is killed with every
vehicle flying the GCS closes every flight on its silence timeout and holds no log open.
Speed and latency are bench figures (`ecoswarm bench reliability --only soak`), never asserted
here."""

from __future__ import annotations

from pathlib import Path

from ecoswarm.reliability.soak import soak
from ecoswarm.reliability.soak_clients import ClientStats, Histogram, record
from ecoswarm.reliability.soak_report import distances_m, render
from ecoswarm.reliability.soak_storage import storage_goals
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


def test_soak_two_simulated_minutes_within_a_tlog_budget(tmp_path: Path) -> None:
    cfg = SoakConfig(sim_duration_s=120.0, window_s=60.0, sample_period_s=2.0, speedup=5.0,
                     tlog_max_total_mb=0.3, tlog_max_file_mb=0.015, silence_timeout_s=3.0)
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
    dist = distances_m(r)  # they flew: at least 0.5 m/s on average over the two minutes
    assert sorted(dist) == every and min(dist.values()) > 60.0, dist
    # the logs: within budget at every sample and at the recorder's peak, retention deleted
    # files all along, one log open per vehicle, none once the vehicles vanished
    v = r.vanish
    assert v is not None and v.deleted_files > 20 and v.budget_short == 0, v
    assert max(s.tlog_mb for s in r.samples) <= 0.3 and v.peak_mb <= 0.3, v
    # one log open per vehicle, and the parts just rotated out until the recorder's worker
    # has closed them (15 kB files: ~10 rotations a second here)
    assert max(s.tlog_open for s in r.samples) <= 2 * cfg.vehicles, \
        [s.tlog_open for s in r.samples]
    assert v.open_before == cfg.vehicles and v.silent_closed == cfg.vehicles, v
    assert v.open_fds_after == 0 and v.open_flights_after == 0, v
    assert v.disk_mb_after <= 0.3
    section = render(r)
    assert "| 0-1 |" in section.markdown and "| 1-2 |" in section.markdown
    assert "| tlogs within the 0.3 MB budget" in section.markdown
    assert all(ok for _, ok, _ in storage_goals(r)), storage_goals(r)
