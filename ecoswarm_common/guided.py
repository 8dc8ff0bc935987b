"""What a GUIDED autopilot does when its setpoint stream stalls, defined once.

The SITL takes ``GUIDED_CARRY_ON_S`` as the default of its ``GUID_CARRY_ON`` parameter: a
stalled position + velocity + acceleration stream is flown on along its last setpoint for that
long, then the vehicle brakes along its velocity at ``WPNAV_ACCEL`` and holds where it stopped
(docs/sitl.md "GUIDED stream loss"). The companion takes the same figure as how far past a
vehicle's newest telemetry it may assume the vehicle's clock (and so the vehicle along its
setpoint) moved on (``companion.executor``).

0.3 s: three times the host stalls seen on a shared 2-CPU machine (~100 ms of wall time; docs/
companion.md "Time and speed-up"), so a companion descheduled for a few 25 Hz frames is bridged
without a dip in speed, and short enough that a companion that died costs only 0.3 s x speed
of extra travel before the brake. ArduCopter carries a stalled pos/vel/accel target on for
GUID_TIMEOUT (3 s) before it stops; the SITL keeps GUID_TIMEOUT (3 s) as the time after which
a stale stream becomes LOITER.
"""

from __future__ import annotations

GUIDED_CARRY_ON_S = 0.3  # s; the SITL's GUID_CARRY_ON default and the companion's assumption
