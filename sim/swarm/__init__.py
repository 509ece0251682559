"""The swarm's processes: the vehicle process (``autopilot``), the launcher and its supervisor, the
zygote that forks vehicles, the Zenoh router and the swarm's credentials."""
