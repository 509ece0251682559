"""The companion computer: the document's formation laws flying a PX4-style vehicle from outside
(``autopilot-companion``), through OFFBOARD attitude and thrust setpoints over MAVLink.

:mod:`.link` the MAVLink connection to the vehicle, :mod:`.companion` the flying (the formation member
on the vehicle's telemetry), :mod:`.cli` the process.
"""
