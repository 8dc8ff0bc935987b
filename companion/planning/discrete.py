"""The discrete planners' registry entries: OPT* (``milp``, SCIP) and IRRTOPT* (``formation``,
OMPL + Clarabel). Both plan start → goal on the δt grid, held accelerations per step. The
solvers are imported when a plan is asked for, not when the planners are listed.
"""

from __future__ import annotations

from companion.planning.planner_entry import PlannerEntry
from companion.planning.result import PlanResult
from companion.planning.scenario import Requirements, Scenario

START_TO_GOAL_ON_A_GRID = Requirements(start_to_goal_only=True, max_steps=2000,
                                       reachable_in_horizon=True)


def plan_optacc(sc: Scenario) -> PlanResult:
    from companion.planning.milp import plan_optacc as solve

    return solve(sc)


def plan_irrtopt(sc: Scenario) -> PlanResult:
    from companion.planning.formation import plan_irrtopt as solve

    return solve(sc)


PLANNER_ENTRIES = tuple(
    PlannerEntry(name, "discrete", START_TO_GOAL_ON_A_GRID, plan)
    for plan, names in ((plan_optacc, ("optacc", "optdacc", "optddacc")),
                        (plan_irrtopt, ("irrtoptacc", "irrtoptdacc", "irrtoptddacc")))
    for name in names)
