"""Farm data collection by k vehicles (issue 13; docs/collection.md).

- ``problem``: the typed problem (sensors in the mission frame, vehicles, reserve, layers) and
  ``CollectionError``, which names the sensor or vehicle at fault;
- ``cost``: the one energy/time price (cruise at the max-range speed, hover, stops);
- ``detour``: straight lines around the planners' obstacles (visibility graph);
- ``routing``: assignment and order, OR-Tools vehicle routing with battery capacity;
- ``passes``: pass points and dwells per route, an SOCP (cvxpy + Clarabel);
- ``trajectory``: the route as a reference (straight legs, trapezoid speeds, dwells);
- ``plan``: ``plan_collection`` → ``CollectionPlan``;
- ``baseline``: nearest-neighbour tour, hover over each sensor;
- ``fly``: both flown in the in-process SITL in lockstep, data collected on the true path;
- ``random_farms``, ``bench``: ``ecoswarm bench collection``.
Nothing is imported here: ``import companion.planning.collection.problem`` pays for no solver.
"""
