"""Simulation: the plant (a simulated robot), pushes applied to it, the 3D box-to-platform task."""
