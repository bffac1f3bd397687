"""Composite-CBF safety filter for PX4 quadrotors (offboard companion application)."""

__version__ = "0.1.0"
