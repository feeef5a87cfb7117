"""Swing-up planner (task-space search) and (later) the planner node of tspfl."""
