"""Visualisation with pyvista; imported lazily, never by the core."""
