"""3D occupancy of a small known room: a sensor inside casts real rays (the simulator's ray
caster); free, occupied and unknown voxels are checked against the room, a wall lower than the
ceiling casts a shadow that stays unknown, and the files read back."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from lasermap_cli.io.voxels import (
    read_voxels_npz,
    write_octomap,
    write_voxel_centres,
    write_voxels_npz,
)
from lasermap_cli.maps.occupancy3d import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    Occupancy3dParams,
    VoxelAccumulator,
    VoxelGrid,
    voxel_agreement,
)
from lasermap_cli.simulate.scene import CEILING, FLOOR, GLASS, WALL, Scene

F64 = NDArray[np.float64]
SENSOR = np.array([1.0, 2.0, 1.5])
LO, HI = np.array([-0.5, -0.5, -0.5]), np.array([6.5, 4.5, 3.0])


def room(glass: bool = False) -> Scene:
    """6 × 4 m, 2.5 m high, a 0.8 m partition at x = 3.05 from y = 0.5 to 3.5 (glass: a glass
    panel instead)."""
    corners = [(0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)]
    a = [corners[i] for i in range(4)] + [(3.05, 0.5)]
    b = [corners[(i + 1) % 4] for i in range(4)] + [(3.05, 3.5)]
    z = [(0.0, 2.5)] * 4 + [(0.0, 0.8)]
    mat = [WALL] * 4 + [GLASS if glass else WALL]
    return Scene(
        wall_a=np.array(a),
        wall_b=np.array(b),
        wall_z=np.array(z),
        wall_material=np.array(mat, np.int64),
        rect_center=np.array([[3.0, 2.0], [3.0, 2.0]]),
        rect_half=np.array([[3.0, 2.0], [3.0, 2.0]]),
        rect_yaw=np.zeros(2),
        rect_z=np.array([0.0, 2.5]),
        rect_material=np.array([FLOOR, CEILING], np.int64),
        cyl_center=np.zeros((0, 2)),
        cyl_radius=np.zeros(0),
        cyl_z=np.zeros((0, 2)),
        cyl_material=np.zeros(0, np.int64),
        z_min=0.0,
        z_max=2.5,
    )


def scan(scene: Scene, n: int = 40_000) -> tuple[F64, F64]:
    """Points of ``n`` rays in a Fibonacci sphere from SENSOR, and their origins."""
    k = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * k / n)
    azimuth = np.pi * (1.0 + 5**0.5) * k
    d = np.column_stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)]
    )
    origins = np.tile(SENSOR, (n, 1))
    hits = scene.cast(origins, d, with_people=False)
    ok = hits.hit
    rng = np.random.default_rng(0)
    r = hits.range[ok] + rng.normal(0.0, 0.005, int(ok.sum()))
    return origins[ok] + r[:, None] * d[ok], origins[ok]


def build(scene: Scene, params: Occupancy3dParams = Occupancy3dParams()) -> VoxelGrid:
    points, origins = scan(scene)
    acc = VoxelAccumulator(LO, HI, params)
    acc.add(points, origins)
    return acc.grid()


@pytest.fixture(scope="module")
def grid() -> VoxelGrid:
    return build(room())


def state(grid: VoxelGrid, *xyz: float) -> int:
    i, j, k = grid.index(np.array([xyz]))[0]
    return int(grid.state[i, j, k])


def test_agrees_with_the_room(grid: VoxelGrid) -> None:
    scores = voxel_agreement(grid, room().surface_points(0.02))
    assert scores["occupied_precision"] >= 0.97, scores
    assert scores["occupied_recall"] >= 0.9, scores
    assert scores["free_precision"] >= 0.99, scores
    assert scores["agreement"] >= 0.98, scores


def test_free_occupied_and_the_shadow_of_a_low_wall(grid: VoxelGrid) -> None:
    assert state(grid, 2.0, 2.0, 0.5) == FREE  # between the sensor and the partition
    assert state(grid, 3.05, 2.0, 0.55) == OCCUPIED  # the partition
    assert state(grid, 3.05, 2.0, 1.65) == FREE  # above it: beams passed
    assert state(grid, 3.55, 2.0, 0.35) == UNKNOWN  # its shadow: no beam came down there
    assert state(grid, 4.05, 2.0, 0.35) == UNKNOWN
    # the floor and the ceiling lie on voxel faces: one of the two voxels at each holds it
    assert OCCUPIED in (state(grid, 2.05, 2.05, -0.05), state(grid, 2.05, 2.05, 0.05))
    assert OCCUPIED in (state(grid, 1.05, 2.05, 2.45), state(grid, 1.05, 2.05, 2.55))
    assert state(grid, 1.05, 2.05, 2.35) == FREE
    assert state(grid, 6.05, 2.05, 1.25) == OCCUPIED  # the far wall (x = 6), over the partition
    assert state(grid, 6.35, 2.0, 1.25) == UNKNOWN  # outside the room


def test_glass_panel_is_free_where_beams_passed_it() -> None:
    # the inverse sensor model cannot see what returns nothing: the panel's voxels are free
    glass = build(room(glass=True))
    assert state(glass, 3.05, 2.0, 0.55) == FREE
    assert state(glass, 3.55, 2.0, 0.35) == FREE


def test_max_range_cuts_rays_without_a_hit() -> None:
    near = build(room(), Occupancy3dParams(max_range=3.0))
    assert state(near, 3.05, 2.0, 0.55) == OCCUPIED  # 2.2 m away
    assert state(near, 3.05, 2.0, 1.65) == FREE
    assert state(near, 6.05, 2.05, 1.25) == UNKNOWN  # the far wall lies 5 m away
    assert state(near, 5.5, 2.0, 1.5) == UNKNOWN


def test_chunks_give_the_same_grid() -> None:
    points, origins = scan(room(), 5000)
    whole = VoxelAccumulator(LO, HI)
    whole.add(points, origins)
    parts = VoxelAccumulator(LO, HI)
    for part in np.array_split(np.arange(len(points)), 3)[::-1]:
        parts.add(points[part], origins[part])
    assert np.array_equal(whole.hits, parts.hits) and np.array_equal(whole.misses, parts.misses)
    assert parts.rays == len(points)


def test_files_read_back(grid: VoxelGrid, tmp_path) -> None:  # type: ignore[no-untyped-def]
    pyoctomap = pytest.importorskip("pyoctomap")  # a third-party wheel, not our code
    back = read_voxels_npz(write_voxels_npz(tmp_path / "g.npz", grid))
    assert np.array_equal(back.state, grid.state) and back.origin == grid.origin
    ply = write_voxel_centres(tmp_path / "g_occupied.ply", grid).read_bytes()
    assert f"element vertex {int((grid.state == OCCUPIED).sum())}".encode() in ply
    tree = pyoctomap.OcTree(0.1)
    assert tree.readBinary(str(write_octomap(tmp_path / "g.bt", grid)))
    for xyz, occupied in (((3.05, 2.0, 0.55), True), ((2.0, 2.0, 0.5), False)):
        node = tree.search(np.array(xyz))
        assert node is not None and tree.isNodeOccupied(node) == occupied
    assert tree.search(np.array([3.55, 2.0, 0.35])) is None  # unknown is not in the tree
