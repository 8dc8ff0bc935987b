"""`ecoswarm bench gcs`: telemetry latency SITL → WebSocket client, and WebSocket fan-out.

1. Latency: one SITL vehicle (real process, 1× speed) → GCS (real `ecoswarm gcs` process, TCP
   link) → a WebSocket client. A second TCP client on the same SITL port maps the SITL's
   time_boot_ms to this machine's clock (offset = the smallest arrival − time_boot_ms seen, i.e.
   the fastest direct delivery); the WebSocket client records when the GCS delivered the
   snapshot carrying each GLOBAL_POSITION_INT. Latency = arrival − (time_boot_ms + offset).
   With ``--browser`` the receiving end is the real page in headless Chromium as well.
2. Fan-out: N synthetic vehicles at R Hz (GLOBAL_POSITION_INT + 1 Hz HEARTBEAT over UDP, each
   stamped with its send time) → GCS → C WebSocket clients in another process; reports the
   delivery rate per client, messages lost, latency p50/p95 and the GCS process's CPU.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


class Gcs:
    """An `ecoswarm gcs` subprocess with a logged-in admin token."""

    def __init__(self, links: list[str]) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="ecoswarm-gcs-bench-"))
        self.port = _free_port()
        cmd = [sys.executable, "-m", "ecoswarm.cli", "gcs", "--port", str(self.port),
               "--state-dir", str(self.dir), "--log-level", "error"]
        for link in links:
            cmd += ["--link", link]
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True)
        self.url = f"http://127.0.0.1:{self.port}"
        for _ in range(200):
            try:
                httpx.get(self.url + "/api/v1/health", timeout=0.5)
                break
            except httpx.HTTPError:
                time.sleep(0.05)
        c = httpx.Client(base_url=self.url + "/api/v1")
        self.token = c.post("/auth/login", json={"username": "admin",
                                                 "password": "admin"}).json()["access_token"]
        c.post("/auth/password", headers={"Authorization": f"Bearer {self.token}"},
               json={"old_password": "admin", "new_password": "bench-password"})

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/api/v1/ws/telemetry"  # token: ws_subprotocols

    def cpu_s(self) -> float:
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


# -- 1. latency through a real SITL ----

def latency(duration_s: float, browser: bool) -> dict:
    from pymavlink import mavutil

    from firmware_sitl.testing import sitl_vehicles

    with sitl_vehicles(instances=1, speedup=1.0, params={"FS_GCS_ENABLE": 0}) as sitl:
        gcs = Gcs([sitl[0].pymavlink_url])
        offsets: list[float] = []
        stop = threading.Event()

        def observe() -> None:
            obs = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=250)
            while not stop.is_set():
                m = obs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
                if m is not None:
                    offsets.append(time.time() - m.time_boot_ms / 1000.0)
            obs.close()

        observer = threading.Thread(target=observe, daemon=True)
        observer.start()
        try:
            time.sleep(2.0)  # streams requested, rates settled
            got = asyncio.run(_ws_receive(gcs.ws_url, gcs.token, duration_s))
            page = _browser_receive(gcs, duration_s) if browser else []
        finally:
            stop.set()
            observer.join(2)
            gcs.stop()
    offset = min(offsets)  # the SITL's boot instant on this machine's clock (s)
    lat = [1000 * (t - (tb / 1000.0 + offset)) for tb, t in got]
    out = {"ws_samples": len(lat), "ws_p50_ms": _pct(lat, 0.5), "ws_p95_ms": _pct(lat, 0.95)}
    if browser:
        blat = [t_ms - 1000 * (tb / 1000.0 + offset) for tb, t_ms in page]
        out |= {"browser_samples": len(blat), "browser_p50_ms": _pct(blat, 0.5),
                "browser_p95_ms": _pct(blat, 0.95)}
    return out


async def _ws_receive(url: str, token: str, duration_s: float) -> list[tuple[int, float]]:
    import websockets

    from gcs.api.routes.ws import vehicle_snapshots, ws_subprotocols

    out: list[tuple[int, float]] = []
    seen: set[int] = set()
    async with websockets.connect(url, subprotocols=ws_subprotocols(token)) as ws:
        end = time.monotonic() + duration_s
        async for now, v in vehicle_snapshots(ws, lambda: time.monotonic() < end):
            tb = v.get("time_boot_ms")
            if tb is not None and tb not in seen:
                seen.add(tb)
                out.append((tb, now))
    return out


def _browser_receive(gcs: Gcs, duration_s: float) -> list[tuple[int, float]]:
    """The page's own WebSocket in headless Chromium: Date.now() at each new time_boot_ms."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return []
    chromium = os.environ.get("ECOSWARM_CHROMIUM", "/usr/bin/chromium")
    if not Path(chromium).exists():
        return []
    args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium, args=args)
        page = b.new_page()
        page.goto(gcs.url + "/")
        page.evaluate(f"sessionStorage.setItem('ecoswarm.token', '{gcs.token}')")
        page.add_init_script("""
          window.__lat = []; const seen = new Set(); const W = window.WebSocket;
          window.WebSocket = function (...a) { const ws = new W(...a);
            ws.addEventListener('message', (e) => { const m = JSON.parse(e.data);
              for (const it of (m.type === 'batch' ? m.items : [m])) { const v = it.vehicle;
                if (v && !seen.has(v.time_boot_ms)) { seen.add(v.time_boot_ms);
                  window.__lat.push([v.time_boot_ms, Date.now()]); } } });
            return ws; };
        """)
        page.reload()
        time.sleep(duration_s)
        data = page.evaluate("window.__lat")
        b.close()
    return [(int(tb), float(t)) for tb, t in data]


# -- 2. fan-out ----

def _sender(udp_port: int, vehicles: int, rate_hz: float, duration_s: float, t_ref: float,
            stop: threading.Event) -> int:
    """Each vehicle at ``rate_hz``, their phases spread over the period (real vehicles are not
    synchronised); HEARTBEAT at 1 Hz. Returns the positions sent per vehicle-stream total."""
    from pymavlink.dialects.v20 import ardupilotmega as M

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mavs = [M.MAVLink(None, srcSystem=i + 1, srcComponent=1) for i in range(vehicles)]
    slot = 1.0 / (rate_hz * vehicles)
    n = 0
    k = 0
    t_next = time.monotonic()
    end = t_next + duration_s
    while time.monotonic() < end and not stop.is_set():
        i = k % vehicles
        mav = mavs[i]
        if (k // vehicles) % max(1, int(rate_hz)) == 0:
            hb = mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                      M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5, M.MAV_STATE_ACTIVE)
            sock.sendto(hb.pack(mav), ("127.0.0.1", udp_port))
        tb = int((time.time() - t_ref) * 1000)
        msg = mav.global_position_int_encode(tb, int((44.418 + 1e-5 * i) * 1e7),
                                             int(26.086 * 1e7), 90_000, 10_000, 100, 0, 0, 0)
        sock.sendto(msg.pack(mav), ("127.0.0.1", udp_port))
        n += 1
        k += 1
        t_next += slot
        time.sleep(max(0.0, t_next - time.monotonic()))
    return n


def _clients_main(url: str, clients: int, duration_s: float, t_ref: float, out: str) -> None:
    """The token comes in ECOSWARM_BENCH_TOKEN (argv is readable by every local user)."""
    from gcs.api.routes.ws import vehicle_snapshots, ws_subprotocols

    protocols = ws_subprotocols(os.environ["ECOSWARM_BENCH_TOKEN"])

    async def one() -> tuple[int, list[float], list[float]]:
        import websockets

        lat: list[float] = []
        ingest: list[float] = []  # send -> GCS publish (the snapshot's server_time)
        count = 0
        seen: dict[int, int] = {}
        async with websockets.connect(url, max_queue=None, subprotocols=protocols) as ws:
            end = time.monotonic() + duration_s
            async for now, v in vehicle_snapshots(ws, lambda: time.monotonic() < end):
                tb = v.get("time_boot_ms")
                if tb is None or seen.get(v["sysid"]) == tb:
                    continue
                seen[v["sysid"]] = tb
                count += 1
                lat.append(1000 * (now - t_ref) - tb)
                ingest.append(1000 * (v["server_time"] - t_ref) - tb)
        return count, lat, ingest

    async def run() -> list:
        return await asyncio.gather(*(one() for _ in range(clients)))
    res = asyncio.run(run())
    Path(out).write_text(json.dumps([list(r) for r in res]))


def fanout(vehicles: int, rate_hz: float, clients: int, duration_s: float,
           client_procs: int = 2) -> dict:
    udp_port = _free_port(socket.SOCK_DGRAM)
    gcs = Gcs([f"udpin:127.0.0.1:{udp_port}"])
    outs = [Path(gcs.dir) / f"clients{i}.json" for i in range(client_procs)]
    t_ref = time.time()
    stop = threading.Event()
    try:
        warm = threading.Thread(target=_sender, args=(udp_port, vehicles, rate_hz, 2.0, t_ref,
                                                      stop))
        warm.start()
        warm.join()  # the GCS has seen every vehicle
        share = [clients // client_procs + (i < clients % client_procs)
                 for i in range(client_procs)]
        procs = [subprocess.Popen([sys.executable, "-c",
                                   "import sys; from gcs.bench import _clients_main as m; "
                                   "m(sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), "
                                   "float(sys.argv[4]), sys.argv[5])",
                                   gcs.ws_url, str(n), str(duration_s + 1.0), str(t_ref),
                                   str(out)], cwd=REPO,
                                  env=dict(os.environ, ECOSWARM_BENCH_TOKEN=gcs.token))
                 for n, out in zip(share, outs, strict=True)]
        time.sleep(1.0)  # clients connected
        cpu0, w0 = gcs.cpu_s(), time.monotonic()
        sent = _sender(udp_port, vehicles, rate_hz, duration_s, t_ref, stop)
        cpu = (gcs.cpu_s() - cpu0) / (time.monotonic() - w0)
        for proc in procs:
            proc.wait(duration_s + 30)
        res = [r for out in outs for r in json.loads(out.read_text())]
    finally:
        stop.set()
        gcs.stop()
    counts = [r[0] for r in res]
    lat = [x for r in res for x in r[1]]
    ingest = [x for r in res[:1] for x in r[2]]  # the same for every client
    expected = sent  # per client: positions sent in the window (clients listen 1 s longer)
    return {"vehicles": vehicles, "rate_hz": rate_hz, "clients": clients,
            "positions_sent": sent, "delivered_per_client_min": min(counts),
            "delivered_per_client_median": statistics.median(counts),
            "delivered_total_per_s": sum(counts) / duration_s,
            "loss_pct": max(0.0, 100.0 * (1 - min(counts) / max(1, expected))),
            "latency_p50_ms": _pct(lat, 0.5), "latency_p95_ms": _pct(lat, 0.95),
            "ingest_p50_ms": _pct(ingest, 0.5), "ingest_p95_ms": _pct(ingest, 0.95),
            "gcs_cpu_pct": 100.0 * cpu, "client_procs": client_procs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ecoswarm bench gcs", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=10.0, help="seconds per measurement")
    p.add_argument("--vehicles", type=int, default=10)
    p.add_argument("--rate", type=float, default=10.0, help="position rate per vehicle, Hz")
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--client-procs", type=int, default=2,
                   help="processes the WebSocket clients are spread over")
    p.add_argument("--browser", action="store_true", help="also measure in headless Chromium")
    p.add_argument("--skip-latency", action="store_true")
    p.add_argument("--skip-fanout", action="store_true")
    a = p.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPUs, python {sys.version.split()[0]}")
    if not a.skip_latency:
        r = latency(a.duration, a.browser)
        print(f"latency SITL -> GCS -> WebSocket client: p50 {r['ws_p50_ms']:.1f} ms, "
              f"p95 {r['ws_p95_ms']:.1f} ms ({r['ws_samples']} positions)")
        if "browser_p50_ms" in r:
            print(f"latency SITL -> GCS -> Chromium page:    p50 {r['browser_p50_ms']:.1f} ms, "
                  f"p95 {r['browser_p95_ms']:.1f} ms ({r['browser_samples']} positions)")
    if not a.skip_fanout:
        r = fanout(a.vehicles, a.rate, a.clients, a.duration, a.client_procs)
        print(f"fan-out {r['vehicles']} vehicles x {r['rate_hz']:g} Hz -> {r['clients']} "
              f"WebSocket clients ({r['client_procs']} processes): "
              f"{r['delivered_total_per_s']:.0f} msg/s delivered, "
              f"per client min {r['delivered_per_client_min']} / "
              f"{r['positions_sent']} sent (loss {r['loss_pct']:.1f} %), "
              f"latency p50 {r['latency_p50_ms']:.1f} ms p95 {r['latency_p95_ms']:.1f} ms "
              f"(of which UDP -> GCS publish p50 {r['ingest_p50_ms']:.1f} ms "
              f"p95 {r['ingest_p95_ms']:.1f} ms), "
              f"GCS CPU {r['gcs_cpu_pct']:.0f} % of one core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
