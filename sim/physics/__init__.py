"""The simulator's physics: what a vehicle's body, motors, sensors and world do, compiled.

Nothing here knows a law, a gain or a neighbour: the plant steps take actuator commands and give
sensor samples (the boundary of :mod:`autopilot.plant`).
"""
