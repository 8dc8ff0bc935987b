"""The operator-level mission, one contract for every service that reads one.

``schema``: the pydantic input model (GPS waypoints, obstacles, limits, finish, planner,
options) with its bounds, chosen once, and the plan output model; ``MissionIn.to_spec()`` is
the mission as the planner's typed ``MissionSpec``. ``plan``: the one planning entry (the
companion's ``plan_mission`` path) and its reported figures. The companion's HTTP API, the GCS
(preview, forwarding to the companion, mission files) all go through here.

Adding a planner: its module registers it (``companion.planning.registry``);
``companion.planner.PLANNERS`` and the schema's ``Planner`` literal are derived from the
registry. Adding a planner option: a field on ``MissionIn`` (bounds, default,
description) and a field of the same name on ``companion.planner.MissionSpec``; ``to_spec``
copies same-named fields, and a unit test fails when one side lacks the other.
"""
