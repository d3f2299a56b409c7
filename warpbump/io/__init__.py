"""File input/output: meshes (trimesh and an OBJ reader of our own), images (PNG, EXR), reports."""
