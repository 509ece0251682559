"""Plants: what a vehicle's flight software flies on (the boundary of :mod:`autopilot.plant`)."""
