"""Pure control laws of the source document: no I/O, no clock reads, no transport imports.

Conventions (see ``quaternion``): inertial frame NED, body frame FRD, unit quaternion stored in the
document's order ``(q1, q2, q3, eta)`` = Hamilton body-to-NED ``(x, y, z, w)``; every array named
``*_xyzw``. SI units throughout.
"""
