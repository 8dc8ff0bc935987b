"""ecoswarm: energy-optimal missions for a formation of quadcopters over MAVLink."""

__version__ = "0.1.0"
