"""``lasermap compare-maps``: agreement of two occupancy maps (map_server YAML + PGM)."""

from __future__ import annotations

from pathlib import Path

import typer

__all__ = ["compare_maps"]


def compare_maps(
    map_a: Path = typer.Argument(..., help="First map_server YAML."),
    map_b: Path = typer.Argument(..., help="Second map_server YAML (e.g. the ground truth)."),
    as_json: bool = typer.Option(False, "--json", help="Print all figures as JSON."),
) -> None:
    """Compare two occupancy maps: percentage difference Δ and IoU of the occupied cells.

    Both maps are resampled (nearest neighbour) onto their union grid at the finer resolution.
    Δ = 100·Σ|u_a − u_b|/K with u = 1 occupied, 0 free, 0.5 unknown, over the K cells known in at
    least one map (unknown included); Δ_known uses only cells known in both. Example:

        lasermap compare-maps out/occupancy.yaml survey/gt_occupancy.yaml --json
    """
    import json

    from lasermap_cli.io.grids import read_map_server
    from lasermap_cli.maps.compare import compare_grids

    result = compare_grids(read_map_server(map_a), read_map_server(map_b))
    if as_json:
        typer.echo(json.dumps({"a": str(map_a), "b": str(map_b), **result.to_dict()}, indent=2))
        return
    typer.echo(
        f"Δ = {result.delta_percent:.3f} % over {result.cells_compared:,} cells known in either map "
        f"(unknown = 0.5); Δ_known = {result.delta_known_percent:.3f} % over "
        f"{result.cells_known_both:,} cells known in both\n"
        f"occupied IoU = {result.iou_occupied:.4f} (within one cell: "
        f"{result.iou_occupied_tolerant:.4f}); occupied cells {result.occupied_a:,} / "
        f"{result.occupied_b:,}, both {result.occupied_both:,}; grid {result.shape[1]}×"
        f"{result.shape[0]} at {result.resolution:g} m\n"
        f"A against B within {result.tolerance:g} m: occupied precision "
        f"{result.occupied_precision:.3f}, recall {result.occupied_recall:.3f} (of what A "
        f"saw: {result.occupied_recall_seen:.3f}); free recall "
        f"{result.free_recall:.3f}; free cells outside B's free space {result.free_outside:.2%}"
    )
