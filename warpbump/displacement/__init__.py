"""Displacing meshes by height maps and checking the result: `displace`, self-intersections and
fold prediction (`intersect`), and the one pipeline of both (`check`).
"""
