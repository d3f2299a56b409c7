"""Warp at run time: start-up and devices (`device`), CPU launches over every core (`launch`),
pinned host↔device copies (`transfer`).
"""
