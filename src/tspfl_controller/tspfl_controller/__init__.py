"""Task spaces, the task-space PFL law and (later) the controller node of tspfl."""
