"""High → low baking by ray tracing (`baker.bake` → `MapSet`), normals from height fields and
horizon maps.
"""
