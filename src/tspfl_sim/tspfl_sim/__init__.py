"""Robot model, split dynamics and (later) the simulator node of tspfl."""
