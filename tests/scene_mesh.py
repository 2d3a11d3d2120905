"""Distance of points to a simulated scene's static mesh (open3d), for tests that score
geometry against the truth."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.simulate.scene import Scene

Distance = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def mesh_distance(scene: Scene) -> Distance:
    """Unsigned distance of world points to ``scene``'s static mesh."""
    import open3d as o3d

    vertices, triangles = scene.mesh()
    raycast = o3d.t.geometry.RaycastingScene()
    raycast.add_triangles(
        o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32))
    )

    def distance(points: NDArray[np.float64]) -> NDArray[np.float64]:
        query = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
        return raycast.compute_distance(query).numpy().astype(np.float64)

    return distance
