"""Warp device code: ``@wp.func`` building blocks and the ``@wp.kernel`` entry points.

Modules here only define device code; host modules elsewhere in warpbump launch it. Every
function documents its spaces and units so it can be called from user kernels.
"""
