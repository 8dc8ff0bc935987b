"""Real-time factor of the SITL while one TCP client receives default-rate telemetry.

The vehicle is armed and hovering at 10 m in GUIDED (so control, motors and the estimator all
work), the server runs flat out (no pacing), and a client in a separate process connects over
TCP, parses everything with pymavlink and counts it. The figure is simulated seconds per
wall-clock second over ``seconds_sim`` of simulated flight after the climb; the CPU-time
based figure (simulated seconds per second of this thread's CPU time) is what to compare on
a busy machine, where the wall-clock one also measures the other processes.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

from firmware_sitl.mavlink.endpoint import VehicleEndpoint
from firmware_sitl.mavlink.server import SitlServer
from firmware_sitl.transport import TcpServerPort
from firmware_sitl.types import FlightMode

_CLIENT = r"""
import json, socket, sys, time
from pymavlink.dialects.v20 import ardupilotmega as m
sock = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
sock.settimeout(0.5)
mav = m.MAVLink(None, 255, 190); mav.robust_parsing = True
counts, nbytes, t0 = {}, 0, time.monotonic()
sock.sendall(m.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(mav))
while True:
    try:
        data = sock.recv(65536)
    except (socket.timeout, TimeoutError):
        continue
    except OSError:
        break
    if not data:
        break
    nbytes += len(data)
    for msg in mav.parse_buffer(data) or []:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
print(json.dumps({"bytes": nbytes, "counts": counts}))
"""


def _hovering_vehicle():  # a Vehicle at 10 m in GUIDED
    from firmware_sitl.vehicle import Vehicle, VehicleConfig

    v = Vehicle(VehicleConfig(sysid=1, params_path=None))
    v.params.set("FS_GCS_ENABLE", 0, persist=False)
    v.step(int(5.0 / v.STEP_S))  # GPS fix and home
    cmd = v.commands
    for result in (cmd.set_mode(FlightMode.GUIDED), cmd.arm(), cmd.takeoff(10.0)):
        if not result.accepted:
            raise RuntimeError(f"bench set-up refused: {result.reason}")
    v.step(int(15.0 / v.STEP_S))
    v.drain_events()
    return v


def bench_with_telemetry(seconds_sim: float = 60.0) -> dict:
    """Real-time factor with one TCP client receiving default-rate telemetry."""
    vehicle = _hovering_vehicle()
    port = TcpServerPort("127.0.0.1", 0)
    endpoint = VehicleEndpoint(vehicle, 1, [port])
    server = SitlServer([endpoint], speedup=None)
    client = subprocess.Popen([sys.executable, "-c", _CLIENT, str(port.port)],
                              stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 10
    while not endpoint.channels() and time.monotonic() < deadline:
        endpoint.poll()
        time.sleep(0.01)
    if not endpoint.channels():
        client.kill()
        raise RuntimeError("benchmark client did not connect")
    start_sim = vehicle.time_s
    t0, cpu0 = time.perf_counter(), time.thread_time()
    server.run(until_sim_s=start_sim + seconds_sim)
    wall, cpu = time.perf_counter() - t0, time.thread_time() - cpu0
    sent = sum(ch.sent for ch in endpoint.channels())
    # let the client read what is still in flight, then close the connection
    flush_until = time.monotonic() + 2.0
    while time.monotonic() < flush_until:
        endpoint.poll()
        time.sleep(0.01)
    server.close()
    out, _ = client.communicate(timeout=10)
    received = json.loads(out or "{}")
    counts = received.get("counts", {})
    return {
        "seconds_sim": seconds_sim,
        "wall_s": round(wall, 3),
        "real_time_factor": round(seconds_sim / wall, 1),
        "cpu_real_time_factor": round(seconds_sim / max(cpu, 1e-9), 1),
        "messages_sent": sent,
        "messages_received": sum(counts.values()),
        "bytes_received": received.get("bytes", 0),
        "messages_per_sim_s": round(sent / seconds_sim, 1),
        "altitude_m": round(vehicle.telemetry().relative_altitude_m, 2),
    }


def bench_without_telemetry(seconds_sim: float = 60.0) -> dict:
    """Reference: the same hover with no endpoint at all (vehicle.step only)."""
    vehicle = _hovering_vehicle()
    steps = int(seconds_sim / vehicle.STEP_S)
    t0, cpu0 = time.perf_counter(), time.thread_time()
    vehicle.step(steps)
    wall, cpu = time.perf_counter() - t0, time.thread_time() - cpu0
    return {"seconds_sim": seconds_sim, "wall_s": round(wall, 3),
            "real_time_factor": round(seconds_sim / wall, 1),
            "cpu_real_time_factor": round(seconds_sim / max(cpu, 1e-9), 1)}


def main(argv: list[str] | None = None) -> int:
    """``python -m firmware_sitl.mavlink.bench [SECONDS_SIM]``: print both figures."""
    args = list(sys.argv[1:] if argv is None else argv)
    seconds = float(args[0]) if args else 60.0
    plain, tele = bench_without_telemetry(seconds), bench_with_telemetry(seconds)
    print(f"vehicle.step only:            {plain['real_time_factor']:7.1f}x real time "
          f"(CPU-time based {plain['cpu_real_time_factor']:.1f}x)")
    print(f"with default-rate telemetry:  {tele['real_time_factor']:7.1f}x real time "
          f"(CPU-time based {tele['cpu_real_time_factor']:.1f}x; "
          f"{tele['messages_per_sim_s']} msg per simulated s, "
          f"{tele['messages_received']}/{tele['messages_sent']} received)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
