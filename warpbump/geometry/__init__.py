"""Meshes and what is derived from them alone: the `Mesh` type, MikkTSpace tangents, tessellation,
UV atlases and texel maps, procedural meshes.
"""
