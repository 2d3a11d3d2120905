"""Maps from the profiler and the 3D cloud, and cloud filters for export.

- `raycast`: exact grid traversal of many rays at once (Amanatides–Woo cell sequence).
- `occupancy`: hit/miss occupancy grids from profiler scans and a trajectory.
- `navigation`: navigation maps from a 3D cloud (robot height band over the floor).
- `compare`: agreement of two occupancy grids (percentage difference, occupied-cell IoU).
- `filters`: crop, voxel down-sampling, statistical outliers, dynamic-point removal.
"""

from __future__ import annotations
