"""The vehicle's flight software: what it flies on (the plant interface), its modes and commander,
its parameters. No sockets, no clock reads: the vehicle composition drives these parts."""
