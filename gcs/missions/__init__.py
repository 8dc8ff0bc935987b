"""Mission files users bring and take away: QGC .plan, QGC WPL 110 .waypoints, KML (export).

Importers return a ``MissionIn``-shaped dict plus warnings; what cannot be flown is refused
with an ``InvalidField`` naming the item (or dropped, listed in the warnings, on request).
"""
