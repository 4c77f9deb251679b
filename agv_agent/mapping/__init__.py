"""The agent's map: depth frames -> 3D log-odds voxels (eq 14) -> 2D grid (eq 15) -> distance
field."""
