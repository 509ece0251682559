"""What the flight software makes of its sensors: the estimate the laws fly on.

:func:`direct` takes a sensor sample of :mod:`autopilot.plant`'s layout as the estimate: the
navigation fix's position and velocity, the attitude sensor's quaternion, the gyro's rate (its bias
included: the document's laws are analysed with the rate measured). It is what an autopilot does
behind an external navigation source (PX4's EKF2 fed by motion capture and RTK, at their accuracy);
the errors are the plant's sensor models', so the estimate is never the true state when they are on.
"""

from __future__ import annotations

from .jit import njit
from .types import Estimate


@njit
def direct(s) -> Estimate:
    """The estimate of a sensor sample ``s`` (16 floats or more, :mod:`autopilot.plant` layout)."""
    return Estimate((s[0], s[1], s[2]), (s[3], s[4], s[5]), (s[6], s[7], s[8], s[9]), (s[10], s[11], s[12]))
