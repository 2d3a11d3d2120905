"""``OUT/report.html``: the page a person opens after a run — figures and the figures' numbers.

Built from ``OUT/report.json`` (one section per stage), the files the stages wrote and, when
present, ``OUT/evaluation.json``. Panels:

* trajectory over the 2D map (``map_2d.yaml`` + ``trajectory_2d.tum``, ``trajectory.tum``);
* top and side views of the cloud before (``cloud_unwound.laz``) and after (``cloud.laz``)
  refinement, as point-density images of a seeded subsample;
* entropy per Powell iteration (every list of numbers under an ``entropy`` key of the
  ``calibrate`` section, in order; ``entropy_per_iteration`` preferred);
* residuals per iteration and residual histograms (lists under ``residual``/``rms``/``cost``
  keys of the ``refine`` section; ``{"edges", "counts"}`` mappings as histograms);
* wall time per stage (each section's ``wall_s``);
* every PNG the stages wrote into OUT.

A panel whose inputs are missing or unreadable says "not available" and why; the page is
always written. Figures are PNGs written atomically into ``OUT/figures/`` (matplotlib's Agg
canvas, no pyplot state), referenced by relative paths so the folder can be moved as a whole.
"""

from __future__ import annotations

import html
import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasermap_cli.io.atomic import atomic_path, atomic_write_text

__all__ = ["FIGURES_DIR", "REPORT_HTML", "numeric_series", "write_report_html"]

logger = logging.getLogger(__name__)

REPORT_HTML = "report.html"
FIGURES_DIR = "figures"
MAX_CLOUD_POINTS = 300_000
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Panel:
    """One section of the page: a title, an image (relative path) or why there is none."""

    title: str
    image: str | None = None
    note: str = ""
    html: str = ""


# --------------------------------------------------------------------------------------------
# reading report.json


def numeric_series(
    node: Any, keywords: tuple[str, ...], *, path: str = "", depth: int = 0
) -> Iterator[tuple[str, list[float]]]:
    """(dotted path, values) of every list of ≥ 2 numbers whose key contains a keyword.

    Walks mappings and lists of mappings (e.g. ``stages[1].entropy``) in document order.
    """
    if depth > 6:
        return
    if isinstance(node, dict):
        for key, value in node.items():
            sub = f"{path}.{key}" if path else str(key)
            if (
                isinstance(value, list)
                and len(value) >= 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            ):
                if any(k in str(key).lower() for k in keywords):
                    yield sub, [float(v) for v in value]
            else:
                yield from numeric_series(value, keywords, path=sub, depth=depth + 1)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            if isinstance(value, (dict, list)):
                yield from numeric_series(value, keywords, path=f"{path}[{i}]", depth=depth + 1)


def _histograms(node: Any, *, path: str = "", depth: int = 0) -> Iterator[tuple[str, F64, F64]]:
    """(path, edges, counts) of every ``{"edges": [...], "counts": [...]}`` mapping."""
    if depth > 6:
        return
    if isinstance(node, dict):
        edges, counts = node.get("edges"), node.get("counts")
        if isinstance(edges, list) and isinstance(counts, list) and len(edges) == len(counts) + 1:
            try:
                e, c = np.asarray(edges, float), np.asarray(counts, float)
            except (TypeError, ValueError):
                return
            yield path or "histogram", e, c
            return
        for key, value in node.items():
            yield from _histograms(
                value, path=f"{path}.{key}" if path else str(key), depth=depth + 1
            )
    elif isinstance(node, list):
        for i, value in enumerate(node):
            if isinstance(value, (dict, list)):
                yield from _histograms(value, path=f"{path}[{i}]", depth=depth + 1)


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        logger.warning("%s is not readable JSON; ignored", path)
        return {}
    return data if isinstance(data, dict) else {}


# --------------------------------------------------------------------------------------------
# figures


def _figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def _save(fig: Any, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")


class NotAvailable(Exception):
    """A panel's inputs are missing (the message says which)."""


def _need(*paths: Path) -> None:
    missing = [p.name for p in paths if not p.exists()]
    if missing:
        raise NotAvailable(f"{', '.join(missing)} not found")


def _trajectory_map(out: Path, target: Path) -> str:
    from matplotlib.transforms import Affine2D

    from lasermap_cli.io.trajectories import read_tum

    paths = [out / "trajectory_2d.tum", out / "trajectory.tum"]
    have_map = (out / "map_2d.yaml").is_file()
    if not have_map and not any(p.is_file() for p in paths):
        raise NotAvailable("map_2d.yaml, trajectory_2d.tum and trajectory.tum not found")
    fig = _figure(10, 8)
    ax = fig.add_subplot()
    notes = []
    bounds: list[F64] = []
    if have_map:
        from lasermap_cli.io.grids import read_map_server

        grid = read_map_server(out / "map_2d.yaml")
        shade = np.full(grid.shape, 0.8)
        shade[grid.data == 0] = 1.0
        shade[grid.data == 100] = 0.0
        h, w = grid.shape
        x0, y0, yaw = grid.origin
        image = ax.imshow(
            shade,
            cmap="gray",
            vmin=0,
            vmax=1,
            origin="lower",
            extent=(x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution),
            interpolation="nearest",
        )
        if abs(yaw) > 1e-9:
            image.set_transform(Affine2D().rotate_around(x0, y0, yaw) + ax.transData)
        c, s = math.cos(yaw), math.sin(yaw)
        u = np.array([0.0, w, 0.0, w]) * grid.resolution
        v = np.array([0.0, 0.0, h, h]) * grid.resolution
        bounds.append(np.column_stack([x0 + c * u - s * v, y0 + s * u + c * v]))
    else:
        notes.append("map_2d.yaml not found")
    for path, colour, label in zip(
        paths,
        ("tab:blue", "tab:orange"),
        ("2D SLAM (trajectory_2d)", "refined (trajectory)"),
        strict=True,
    ):
        if not path.is_file():
            notes.append(f"{path.name} not found")
            continue
        xy = read_tum(path).translations[:, :2]
        bounds.append(xy)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, linewidth=1.2, label=label)
        ax.plot(xy[:1, 0], xy[:1, 1], "o", color=colour, markersize=5)
    if bounds:
        lo, hi = np.vstack(bounds).min(axis=0), np.vstack(bounds).max(axis=0)
        pad = 0.03 * float(max(hi - lo)) + 0.5
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")
    ax.set_title("Trajectory over the 2D map (start: dot)")
    _save(fig, target)
    return "; ".join(notes)


def _density(ax: Any, a: F64, b: F64, title: str, xlabel: str, ylabel: str) -> None:
    """Points per cell (≈ 500 cells across), darker = more, clipped at the 99th percentile."""
    span = max(float(np.ptp(a)), float(np.ptp(b)), 1e-3)
    cell = max(span / 500.0, 0.01)
    bins = (max(int(np.ptp(a) / cell), 1), max(int(np.ptp(b) / cell), 1))
    counts, xe, ye = np.histogram2d(a, b, bins=bins)
    occupied = counts[counts > 0]
    vmax = float(np.percentile(occupied, 99)) if len(occupied) else 1.0
    ax.imshow(
        np.ma.masked_equal(counts.T, 0.0),
        origin="lower",
        extent=(xe[0], xe[-1], ye[0], ye[-1]),
        cmap="Greys",
        vmin=0,
        vmax=max(vmax, 1.0),
        interpolation="nearest",
        aspect="equal",
    )
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)


def _cloud_views(out: Path, target: Path, seed: int) -> str:
    from lasermap_cli.evaluate import read_cloud_sample

    names = [("cloud_unwound.laz", "before refinement"), ("cloud.laz", "after refinement")]
    present = [(n, label) for n, label in names if (out / n).is_file()]
    if not present:
        raise NotAvailable("cloud_unwound.laz and cloud.laz not found")
    fig = _figure(12, 4.5 * len(present))
    axes = fig.subplots(len(present), 2, squeeze=False, width_ratios=(1, 1.4))
    notes = [f"{n} not found" for n, _ in names if not (out / n).is_file()]
    for row, (name, label) in enumerate(present):
        xyz, total = read_cloud_sample(out / name, max_points=MAX_CLOUD_POINTS, seed=seed)
        if len(xyz) == 0:
            notes.append(f"{name} has no points")
            continue
        shown = f"{len(xyz):,} of {total:,} points"
        _density(axes[row][0], xyz[:, 0], xyz[:, 1], f"{label}: top", "x [m]", "y [m]")
        _density(axes[row][1], xyz[:, 0], xyz[:, 2], f"{name}: side, {shown}", "x [m]", "z [m]")
    _save(fig, target)
    return "; ".join(notes)


def _curves(series: list[tuple[str, list[float]]], ax: Any, ylabel: str) -> None:
    """Series one after another along the iteration axis (coarse-to-fine stages continue)."""
    start = 0
    for label, values in series:
        x = np.arange(start, start + len(values))
        ax.plot(x, values, marker="o", markersize=3, linewidth=1.2, label=label)
        start += len(values)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if len(series) > 1:
        ax.legend(fontsize=8)


def _entropy(report: dict[str, Any], target: Path) -> str:
    section = report.get("calibrate")
    if not isinstance(section, dict):
        raise NotAvailable("report.json has no calibrate section")
    preferred = section.get("entropy_per_iteration")
    series = (
        [("entropy_per_iteration", [float(v) for v in preferred])]
        if isinstance(preferred, list) and len(preferred) >= 2
        else list(numeric_series(section, ("entropy",)))
    )
    if not series:
        raise NotAvailable("the calibrate section holds no entropy per iteration")
    fig = _figure(9, 4.5)
    ax = fig.add_subplot()
    _curves(series, ax, "Rényi quadratic entropy")
    ax.set_title("Calibration: entropy per Powell iteration")
    _save(fig, target)
    return ""


def _residuals(report: dict[str, Any], target: Path) -> str:
    section = report.get("refine")
    if not isinstance(section, dict):
        raise NotAvailable("report.json has no refine section")
    series = [
        (p, v)
        for p, v in numeric_series(section, ("residual", "rms", "cost"))
        if "hist" not in p.lower()
    ]
    histograms = list(_histograms(section))
    if not series and not histograms:
        raise NotAvailable("the refine section holds no residuals per iteration or histograms")
    panels = (1 if series else 0) + (1 if histograms else 0)
    fig = _figure(6 * panels, 4.5)
    axes = fig.subplots(1, panels, squeeze=False)[0]
    k = 0
    if series:
        _curves(series, axes[k], "residual")
        axes[k].set_title("Refinement: residuals per iteration")
        k += 1
    if histograms:
        ax = axes[k]
        for label, edges, counts in histograms:
            ax.stairs(counts, edges, label=label, fill=False, linewidth=1.2)
        ax.set_xlabel("residual")
        ax.set_ylabel("count")
        ax.set_title("Residual histograms")
        ax.legend(fontsize=8)
    _save(fig, target)
    return ""


def _timing(report: dict[str, Any], target: Path) -> str:
    stages = [
        (name, float(section["wall_s"]))
        for name, section in report.items()
        if isinstance(section, dict)
        and isinstance(section.get("wall_s"), (int, float))
        and math.isfinite(float(section["wall_s"]))
    ]
    if not stages:
        raise NotAvailable("report.json has no stage with wall_s")
    fig = _figure(9, 0.6 * len(stages) + 1.2)
    ax = fig.add_subplot()
    names = [n for n, _ in stages]
    values = [v for _, v in stages]
    ax.barh(names, values, color="tab:blue")
    ax.invert_yaxis()
    for i, v in enumerate(values):
        ax.text(v, i, f" {v:.1f} s", va="center", fontsize=9)
    ax.set_xlabel("wall time [s]")
    ax.set_xlim(0, max(values) * 1.2 if max(values) > 0 else 1)
    ax.set_title(f"Wall time per stage (total {sum(values):.1f} s)")
    _save(fig, target)
    return ""


# --------------------------------------------------------------------------------------------
# tables


def _scalar_rows(section: Any, prefix: str = "", depth: int = 0) -> Iterator[tuple[str, str]]:
    if depth > 2 or not isinstance(section, dict):
        return
    for key, value in section.items():
        name = f"{prefix}{key}"
        if isinstance(value, bool) or value is None:
            yield name, str(value)
        elif isinstance(value, int):
            yield name, f"{value:,}"
        elif isinstance(value, float):
            yield name, f"{value:.6g}"
        elif isinstance(value, str):
            yield name, value if len(value) <= 120 else value[:117] + "..."
        elif isinstance(value, dict):
            yield from _scalar_rows(value, f"{name}.", depth + 1)
        elif (
            isinstance(value, list)
            and len(value) <= 6
            and all(isinstance(v, (int, float, str)) for v in value)
        ):
            yield name, ", ".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in value)


def _table(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _evaluation_html(evaluation: dict[str, Any]) -> str:
    rows: list[tuple[str, str]] = []
    for name, part in evaluation.get("trajectories", {}).items():
        if part.get("status") == "ok":
            u = part["umeyama"]["ape"]["translation_m"]["rmse"]
            f = part["first_pose"]["ape"]["translation_m"]["rmse"]
            rows.append(
                (
                    name,
                    f"ATE RMSE {100 * u:.2f} cm (Umeyama), {100 * f:.2f} cm (first pose); "
                    f"{part['compared']}, {part['matched']} poses",
                )
            )
        else:
            rows.append((name, str(part.get("status"))))
    for name, part in evaluation.get("clouds", {}).items():
        if part.get("status") == "ok":
            rows.append(
                (
                    name,
                    f"to scene: mean {100 * part['mean_m']:.2f} cm, RMS {100 * part['rms_m']:.2f} cm, "
                    f"95% {100 * part['p95_m']:.2f} cm, within 2 cm {100 * part['within_0.02m']:.1f} %",
                )
            )
        else:
            rows.append((name, str(part.get("status"))))
    calibration = evaluation.get("calibration", {})
    for role, e in calibration.get("sensors", {}).items():
        rows.append(
            (f"rig.yaml: {role}", f"{e['translation_mm']:.1f} mm, {e['rotation_deg']:.3f}°")
        )
    for name, part in evaluation.get("occupancy", {}).items():
        if part.get("status") == "ok":
            rows.append(
                (
                    name,
                    f"Δ {part['delta_percent']:.2f} %, IoU {part['iou_occupied']:.3f} "
                    f"(±1 cell {part['iou_occupied_tolerant']:.3f})",
                )
            )
    note = html.escape(str(evaluation.get("alignment", "")))
    return _table(rows) + f"<p class='note'>{note}</p>"


# --------------------------------------------------------------------------------------------
# the page

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; }
img { max-width: 100%; border: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0; }
th, td { text-align: left; padding: 2px 10px; border-bottom: 1px solid #eee; vertical-align: top; }
th { font-weight: 600; color: #444; }
.na { color: #a60; font-style: italic; } .note { color: #666; font-size: 0.85em; }
details { margin: 0.4em 0; }
"""


def write_report_html(out_dir: str | os.PathLike[str], *, seed: int = 0) -> Path:
    """Build ``out_dir/report.html`` and its PNGs in ``out_dir/figures/``; returns the page's path.

    Never fails because an input is missing or unreadable: that panel says "not available".
    Raises `ExportError` only when the page itself cannot be written.
    """
    out = Path(out_dir)
    figures = out / FIGURES_DIR
    report = _read_json(out / "report.json")
    evaluation = _read_json(out / "evaluation.json")

    builders: list[tuple[str, str, Callable[[Path], str]]] = [
        ("Trajectory over the 2D map", "trajectory_map.png", lambda p: _trajectory_map(out, p)),
        (
            "Cloud before and after refinement",
            "cloud_views.png",
            lambda p: _cloud_views(out, p, seed),
        ),
        ("Calibration: entropy per iteration", "entropy.png", lambda p: _entropy(report, p)),
        ("Refinement: residuals", "residuals.png", lambda p: _residuals(report, p)),
        ("Time per stage", "timing.png", lambda p: _timing(report, p)),
    ]
    panels: list[Panel] = []
    for title, name, build in builders:
        target = figures / name
        try:
            note = build(target)
            panels.append(Panel(title, f"{FIGURES_DIR}/{name}", note))
        except NotAvailable as why:
            panels.append(Panel(title, None, f"not available: {why}"))
        except Exception as err:  # a broken input spoils its panel, never the page
            logger.warning("report panel '%s' failed: %s: %s", title, err.__class__.__name__, err)
            panels.append(Panel(title, None, f"not available: {err.__class__.__name__}: {err}"))
        if panels[-1].image is None and target.exists():
            target.unlink()  # a figure from an earlier run no longer matches

    stage_pngs = sorted(p.name for p in out.glob("*.png") if p.is_file())
    for name in stage_pngs:
        panels.append(Panel(f"Written by a stage: {name}", name))

    title = f"lasermap report: {out.resolve().name}"
    meta = report.get("lasermap", {}) if isinstance(report.get("lasermap"), dict) else {}
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<p class='note'>"
        + html.escape(
            f"generated {time.strftime('%Y-%m-%d %H:%M:%S %Z')}"
            + (f" · lasermap {meta.get('version')}" if meta.get("version") else "")
            + (f" · {out.resolve()}" if out.exists() else "")
        )
        + "</p>",
        "<h2>Accuracy against ground truth</h2>",
        _evaluation_html(evaluation)
        if evaluation
        else "<p class='na'>not available: no evaluation.json (run <code>lasermap evaluate</code>)</p>",
    ]
    for panel in panels:
        parts.append(f"<h2>{html.escape(panel.title)}</h2>")
        if panel.image is not None:
            parts.append(
                f"<img src='{html.escape(panel.image, quote=True)}' alt='{html.escape(panel.title, quote=True)}'>"
            )
            if panel.note:
                parts.append(f"<p class='note'>{html.escape(panel.note)}</p>")
        else:
            parts.append(f"<p class='na'>{html.escape(panel.note)}</p>")
    parts.append("<h2>Stages (report.json)</h2>")
    sections = {k: v for k, v in report.items() if isinstance(v, dict) and k != "lasermap"}
    if not sections:
        parts.append("<p class='na'>not available: no report.json</p>")
    for name, section in sections.items():
        rows = list(_scalar_rows(section))
        parts.append(
            f"<details><summary>{html.escape(name)} ({len(rows)} figures)</summary>{_table(rows)}</details>"
        )
    parts.append("</body></html>")
    return atomic_write_text(out / REPORT_HTML, "\n".join(parts) + "\n")
