"""Configuration (and later bringup) of tspfl."""
