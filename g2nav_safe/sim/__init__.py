"""Closed-loop simulator: world geometry, pedestrians, robot, sensors, scenarios and metrics."""
