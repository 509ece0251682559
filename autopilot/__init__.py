"""Per-vehicle autopilot: the document's control laws (``autopilot.control``) and, later, the vehicle process."""
