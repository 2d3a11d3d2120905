"""``lasermap evaluate``: accuracy of a survey's outputs against ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

__all__ = ["evaluate"]


def evaluate(
    out_dir: Path = typer.Argument(
        ...,
        exists=True,
        file_okay=False,
        dir_okay=True,
        help="Output folder of `lasermap run` (or of single stages).",
    ),
    ground_truth: Path = typer.Option(
        ...,
        "--ground-truth",
        "-g",
        exists=True,
        file_okay=False,
        dir_okay=True,
        help="Folder with gt_trajectory.tum, gt_rig.yaml, gt_scene.ply, gt_occupancy.yaml (the "
        "profiler's plane), gt_navigation.yaml (the robot's band; `lasermap simulate` writes "
        "them beside the log).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the evaluation as JSON."),
    max_points: int = typer.Option(
        500_000,
        "--max-points",
        min=1000,
        help="Cloud points compared with the scene (seeded uniform subsample).",
        rich_help_panel="Details",
    ),
    seed: int = typer.Option(
        0, "--seed", help="Seed of the cloud subsample.", rich_help_panel="Details"
    ),
    rpe_delta: float = typer.Option(
        1.0,
        "--rpe-delta",
        min=0.01,
        help="Path distance between the pose pairs of the relative pose error, m.",
        rich_help_panel="Details",
    ),
    max_time_diff: float = typer.Option(
        0.01,
        "--max-time-diff",
        min=0.0,
        help="Largest time difference when associating poses, s.",
        rich_help_panel="Details",
    ),
) -> None:
    """Compare OUT with ground truth: trajectory ATE/RPE, cloud-to-scene distances, calibration
    error, occupancy IoU; writes OUT/evaluation.json.

    Trajectories are aligned by SE(3) Umeyama without scale (planar trajectory_2d.tum: x, y, yaw
    with an SE(2) fit) and, separately, by their first pose. Clouds are moved into the world with
    their trajectory's Umeyama alignment. Parts whose files are missing are listed, not errors.

    Example:

        lasermap evaluate out/ --ground-truth survey/
    """
    import json

    from lasermap_cli.errors import InputError
    from lasermap_cli.evaluate import evaluate_survey, write_evaluation

    result = evaluate_survey(
        out_dir,
        ground_truth,
        max_points=max_points,
        seed=seed,
        max_time_diff=max_time_diff,
        rpe_delta_m=rpe_delta,
    )
    written = write_evaluation(out_dir, result)
    if as_json:
        typer.echo(json.dumps(json.loads(written.read_text()), indent=2))
    else:
        _print_tables(result, written)
    errors = _errors(result)
    if errors:
        raise InputError(f"{len(errors)} part(s) could not be evaluated: {errors[0]}")
    if not any(_statuses(result)):
        raise InputError(
            f"nothing to evaluate in {out_dir}: no output matches the ground truth files"
        )


def _entries(result: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    entries = [(f"{k}", v) for k, v in result["trajectories"].items()]
    entries += [(f"{k}", v) for k, v in result["clouds"].items()]
    entries.append(("rig.yaml", result["calibration"]))
    entries += [(f"{k}", v) for k, v in result["occupancy"].items()]
    return entries


def _statuses(result: dict[str, Any]) -> list[str]:
    return [name for name, part in _entries(result) if part.get("status") == "ok"]


def _errors(result: dict[str, Any]) -> list[str]:
    return [
        f"{name}: {part['error']}"
        for name, part in _entries(result)
        if part.get("status") == "error"
    ]


def _cm(value: float | None) -> str:
    return "–" if value is None else f"{100.0 * value:.2f} cm"


def _print_tables(result: dict[str, Any], written: Path) -> None:
    import sys

    from rich.console import Console
    from rich.table import Table

    console = Console() if sys.stdout.isatty() else Console(width=160)
    table = Table(title="Trajectory (APE = ATE; RPE per pose pair)", title_justify="left")
    for column in (
        "file",
        "compared",
        "poses",
        "ATE RMSE (Umeyama)",
        "ATE RMSE (first pose)",
        "rot. RMSE (Umeyama)",
        "RPE trans.",
        "RPE rot.",
        "end error",
    ):
        table.add_column(column, justify="left" if column in ("file", "compared") else "right")
    for name, part in result["trajectories"].items():
        if part["status"] != "ok":
            table.add_row(name, _why(part), *[""] * 7)
            continue
        u, f, r = part["umeyama"]["ape"], part["first_pose"]["ape"], part["rpe"]
        table.add_row(
            name,
            part["compared"],
            f"{part['matched']}/{part['poses']}",
            _cm(u["translation_m"]["rmse"]),
            _cm(f["translation_m"]["rmse"]),
            f"{u['rotation_deg']['rmse']:.3f}°",
            f"{_cm(r['translation_m']['rmse'])} / {r['delta']}",
            f"{r['rotation_deg']['rmse']:.3f}°",
            _cm(part["first_pose"]["end_error_m"]),
        )
    console.print(table)

    table = Table(title="Cloud to scene distance", title_justify="left")
    for column in (
        "file",
        "points",
        "mean",
        "RMS",
        "median",
        "95th pct.",
        "within 2 cm",
        "RMS ≤ 10 cm",
    ):
        table.add_column(column, justify="left" if column == "file" else "right")
    for name, part in result["clouds"].items():
        if part["status"] != "ok":
            table.add_row(name, _why(part), *[""] * 6)
            continue
        table.add_row(
            name,
            f"{part['points']:,}/{part['total_points']:,}",
            _cm(part["mean_m"]),
            _cm(part["rms_m"]),
            _cm(part["median_m"]),
            _cm(part["p95_m"]),
            f"{100.0 * part['within_0.02m']:.1f} %",
            _cm(part["inlier_rms_m"]),
        )
    console.print(table)

    table = Table(title="Calibration error (rig.yaml vs gt_rig.yaml)", title_justify="left")
    for column in ("sensor", "translation", "rotation", "Δ roll/pitch/yaw", "time offset"):
        table.add_column(column, justify="left" if column == "sensor" else "right")
    calibration = result["calibration"]
    if calibration["status"] != "ok":
        table.add_row("rig.yaml", _why(calibration), "", "", "")
    else:
        for role, e in calibration["sensors"].items():
            rpy = ", ".join(f"{v:+.3f}" for v in e["rotation_rpy_deg"])
            table.add_row(
                role,
                f"{e['translation_mm']:.1f} mm",
                f"{e['rotation_deg']:.3f}°",
                f"{rpy}°",
                f"{e['time_offset_ms']:.2f} ms",
            )
    console.print(table)

    table = Table(title="Occupancy vs the ground-truth grids (within 10 cm)", title_justify="left")
    columns = ("file", "reference", "Δ all", "IoU occupied", "IoU ±1 cell", "precision")
    for column in (*columns, "recall (seen)", "free outside"):
        table.add_column(column, justify="left" if column in ("file", "reference") else "right")
    for name, part in result["occupancy"].items():
        if part["status"] != "ok":
            table.add_row(name, _why(part), "", "", "", "", "", "")
            continue
        table.add_row(
            name,
            part["reference"],
            f"{part['delta_percent']:.2f} %",
            f"{part['iou_occupied']:.3f}",
            f"{part['iou_occupied_tolerant']:.3f}",
            f"{part['occupied_precision']:.3f}",
            f"{part['occupied_recall_seen']:.3f}",
            f"{100 * part['free_outside']:.2f} %",
        )
    console.print(table)
    if result["missing"]:
        console.print(f"[yellow]missing:[/] {', '.join(Path(m).name for m in result['missing'])}")
    console.print(f"alignment: {result['alignment']}")
    console.print(f"written: {written}")


def _why(part: dict[str, Any]) -> str:
    if part["status"] == "missing":
        return "[yellow]missing " + ", ".join(Path(m).name for m in part["missing"]) + "[/]"
    return f"[red]error: {part.get('error', '')}[/]"
