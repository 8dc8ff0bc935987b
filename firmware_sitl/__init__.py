"""Emulated STM32 quadcopter autopilot of the thesis (chapters 3-5), as a Python SITL."""
