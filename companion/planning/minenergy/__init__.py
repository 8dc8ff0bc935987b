"""``minenergy``: least-energy waypoint missions near the operator's polyline (plan.py)."""

from companion.planning.minenergy.plan import (
    EnergyLimits,
    MinEnergyPlan,
    VerticalPart,
    plan_min_energy,
)

__all__ = ["EnergyLimits", "MinEnergyPlan", "VerticalPart", "plan_min_energy"]
