"""`ecoswarm bench energy`: missions x planners x wind, each flown in the SITL (noise on).

``missions`` builds the GPS missions in local metres, ``sitl`` runs one SITL vehicle in this
process behind its real TCP MAVLink server and records its true state every service tick,
``fly`` flies one mission as ArduCopter-style AUTO (pymavlink mission upload) or through the
companion process's HTTP API, ``metrics`` turns a recording into figures, ``report`` runs the
matrix and writes the markdown table and the plots. See docs/energy.md, "bench energy".
"""
