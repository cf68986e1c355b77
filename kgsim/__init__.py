"""kgsim: a numba DEM (Hertz-Mindlin no-slip, rolling friction, multi-sphere stalks, walls)."""
