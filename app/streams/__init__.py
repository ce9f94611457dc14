"""LSL at the edges: the one guarded inlet, receivers, stream descriptions, clock, markers."""
