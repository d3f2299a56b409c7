"""The per-pixel renderer (`renderer`: `SurfaceMaps` → `Renderer` → `Image`), its mip chains, the
ground truth's displaced micro-mesh, and the per-mode error measures.
"""
