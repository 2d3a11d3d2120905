"""``lasermap info``: what a log holds and whether its times can be trusted."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer


def info(
    log: Path = typer.Argument(
        ..., help="ROS 1 .bag, ROS 2 bag folder, .mcap file or CARMEN log (.log/.clf[.gz])."
    ),
    json_out: bool = typer.Option(
        False, "--json", help="Print machine-readable JSON (stable keys) instead of tables."
    ),
    point_sample: int = typer.Option(
        20,
        "--point-sample",
        min=1,
        help="PointCloud2 messages per topic whose per-point times are checked.",
    ),
    check: bool = typer.Option(
        True,
        "--check/--no-check",
        help="Read the whole log to check header stamps, gaps and point times.",
    ),
    profiler_topic: str | None = typer.Option(
        None, help="LaserScan topic of the profiler; checked (type, presence) instead of detected."
    ),
    scanner_topic: str | None = typer.Option(
        None,
        help="PointCloud2 (or actuated LaserScan) topic of the scanner; checked instead of detected.",
    ),
) -> None:
    """Show a log's topics, types, counts, rates, time span, tf frames and static transforms,
    and check its times: header stamps against receive times (a sensor on its own clock),
    stamps out of order or duplicated, gaps and clock jumps, per-point time fields and units.
    Run it first on a new log.

    Example:

        lasermap info survey/survey.bag --json > survey_info.json
    """
    import json

    from lasermap_cli.io.logs import detect_topics, open_log

    with open_log(log) as opened:
        if profiler_topic or scanner_topic:  # explicit topics: wrong ones are an error
            detect_topics(
                opened,
                profiler_topic=profiler_topic,
                scanner_topic=scanner_topic,
                require_profiler=False,
                require_scanner=False,
            )
        data = _collect(
            opened,
            point_sample=point_sample,
            check=check,
            profiler_topic=profiler_topic,
            scanner_topic=scanner_topic,
        )
    if json_out:
        typer.echo(json.dumps(data, indent=2, allow_nan=False, default=_json_default))
    else:
        _print_human(data)


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _collect(
    log: Any,
    *,
    point_sample: int,
    check: bool,
    profiler_topic: str | None = None,
    scanner_topic: str | None = None,
) -> dict[str, Any]:
    from dataclasses import asdict

    from lasermap_cli.errors import LogError
    from lasermap_cli.geometry.se3 import rotation_to_rpy_deg
    from lasermap_cli.io.logs import TF_TOPICS, detect_topics
    from lasermap_cli.io.timecheck import check_times
    from lasermap_cli.progress import progress_bar

    topics = log.topics()
    total = sum(t.count for t in topics.values())
    data: dict[str, Any] = {
        "path": str(log.path),
        "format": log.format,
        "size_bytes": _size(log.path),
        "start": log.start,
        "end": log.end,
        "duration": log.end - log.start,
        "message_count": total,
        "topics": {
            name: {
                "type": t.msgtype,
                "count": t.count,
                "rate_hz": t.rate_hz,
                "first": t.first if t.count else None,
                "last": t.last if t.count else None,
            }
            for name, t in topics.items()
        },
    }
    report = None
    if check:
        with progress_bar("checking times", total, "msgs") as advance:
            report = check_times(log, point_sample=point_sample, progress=advance)
        for name, timing in report.topics.items():
            entry = data["topics"][name]
            entry["frames"] = timing.frames
            entry["header"] = (
                {
                    "stamp_first": timing.stamp_first,
                    "stamp_last": timing.stamp_last,
                    "stamp_offset": timing.stamp_offset,
                    "median_period": timing.median_period,
                    "unsorted": timing.unsorted,
                    "duplicates": timing.duplicates,
                    "gaps": timing.gaps,
                    "max_gap": timing.max_gap,
                    "jumps": timing.jumps,
                    "max_jump": timing.max_jump,
                }
                if timing.has_stamps or timing.median_period is not None
                else None
            )
            entry["point_time"] = asdict(timing.points) if timing.points else None
    tf_data: dict[str, Any] = {"frames": [], "static": [], "dynamic": []}
    if any(t in topics for t in TF_TOPICS):
        buffer = log.tf()
        tf_data["frames"] = sorted(buffer.frames)
        from scipy.spatial.transform import Rotation

        for s in buffer.static_transforms():
            tf_data["static"].append(
                {
                    "parent": s.parent,
                    "child": s.child,
                    "translation": [float(v) for v in s.translation],
                    "rpy_deg": [
                        float(v) for v in rotation_to_rpy_deg(Rotation.from_quat(s.rotation_xyzw))
                    ],
                }
            )
        for (parent, child), (count, first, last) in buffer.dynamic_edges().items():
            rate = (count - 1) / (last - first) if count > 1 and last > first else 0.0
            tf_data["dynamic"].append(
                {
                    "parent": parent,
                    "child": child,
                    "count": count,
                    "first": first,
                    "last": last,
                    "rate_hz": rate,
                }
            )
    data["tf"] = tf_data
    from lasermap_cli.io.images import CAMERA_INFO, COMPRESSED_IMAGE, IMAGE, image_topic_size

    for name, t in topics.items():
        if t.msgtype in (IMAGE, COMPRESSED_IMAGE, CAMERA_INFO):
            size = image_topic_size(log, name)
            data["topics"][name]["image"] = (
                None if size is None else {"width": size[0], "height": size[1], "encoding": size[2]}
            )
    try:
        found = detect_topics(
            log,
            profiler_topic=profiler_topic,
            scanner_topic=scanner_topic,
            require_profiler=False,
            require_scanner=False,
        )
        data["detected"] = {
            "profiler": found.profiler,
            "scanner": found.scanner,
            "scanner_kind": found.scanner_kind,
            "error": None,
        }
    except LogError as err:
        data["detected"] = {
            "profiler": None,
            "scanner": None,
            "scanner_kind": None,
            "error": str(err),
        }
    data["findings"] = report.findings if report is not None else []
    data["checked"] = check
    return data


def _print_human(data: dict[str, Any]) -> None:
    import sys

    from rich.console import Console
    from rich.table import Table

    from lasermap_cli.io.timecheck import human_duration

    console = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    start = data["start"]
    import datetime as _dt

    when = _dt.datetime.fromtimestamp(start, tz=_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    console.print(
        f"[bold]{data['path']}[/bold]  ({data['format']}, {data['size_bytes'] / 1e6:.1f} MB)"
    )
    console.print(
        f"{data['message_count']} messages over {human_duration(data['duration'])} "
        f"(receive time {start:.3f} … {data['end']:.3f} s; starts {when})"
    )
    table = Table(title="Topics", title_justify="left")
    for col, justify in (
        ("topic", "left"),
        ("type", "left"),
        ("count", "right"),
        ("rate Hz", "right"),
        ("first s", "right"),
        ("last s", "right"),
        ("frame", "left"),
    ):
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    for name, t in data["topics"].items():
        table.add_row(
            name,
            t["type"],
            str(t["count"]),
            f"{t['rate_hz']:.2f}",
            "-" if t["first"] is None else f"{t['first'] - start:.3f}",
            "-" if t["last"] is None else f"{t['last'] - start:.3f}",
            ", ".join(t.get("frames") or []) or "-",
        )
    console.print(table)
    clouds = {n: t["point_time"] for n, t in data["topics"].items() if t.get("point_time")}
    if clouds:
        pt = Table(title="Per-point times (sampled PointCloud2 messages)", title_justify="left")
        for col in ("topic", "field", "read as", "offset from stamp s", "span s", "sampled"):
            pt.add_column(col)
        for name, p in clouds.items():
            pt.add_row(
                name,
                p["field"] or "-",
                p["format"],
                f"{p['offset_min']:+.6f} … {p['offset_max']:+.6f}",
                f"{p['span_max']:.6f}",
                str(p["sampled"]),
            )
        console.print(pt)
    cameras = {n: t for n, t in data["topics"].items() if t.get("image")}
    if cameras:
        ct = Table(title="Cameras (first message)", title_justify="left")
        for col in ("topic", "type", "size px", "encoding / model", "rate Hz"):
            ct.add_column(col)
        for name, t in cameras.items():
            im = t["image"]
            ct.add_row(
                name,
                t["type"].rsplit("/", 1)[-1],
                f"{im['width']}×{im['height']}",
                im["encoding"] or "-",
                f"{t['rate_hz']:.2f}",
            )
        console.print(ct)
    tf = data["tf"]
    if tf["static"] or tf["dynamic"]:
        tt = Table(title="Transforms (T_parent_child)", title_justify="left")
        for col in ("parent", "child", "kind", "translation m", "roll pitch yaw deg / samples"):
            tt.add_column(col)
        for s in tf["static"]:
            tr = " ".join(f"{v:+.4f}" for v in s["translation"])
            rpy = " ".join(f"{v:+.3f}" for v in s["rpy_deg"])
            tt.add_row(s["parent"], s["child"], "static", tr, rpy)
        for d in tf["dynamic"]:
            tt.add_row(
                d["parent"], d["child"], "dynamic", "-", f"{d['count']} at {d['rate_hz']:.1f} Hz"
            )
        console.print(tt)
    det = data["detected"]
    if det["error"]:
        console.print(f"[yellow]sensor topics:[/yellow] {det['error']}")
    else:
        console.print(
            f"sensor topics: profiler {det['profiler'] or '-'}, scanner {det['scanner'] or '-'}"
            + (f" ({det['scanner_kind']})" if det["scanner_kind"] else "")
        )
    if not data["checked"]:
        console.print("time checks skipped (--no-check)")
    elif data["findings"]:
        console.print(f"[bold yellow]Time checks: {len(data['findings'])} finding(s)[/bold yellow]")
        for f in data["findings"]:
            console.print(f"  [yellow]![/yellow] {f}", soft_wrap=True)
    else:
        console.print(
            "[green]Time checks: header stamps agree with receive times; no gaps, jumps or disorder.[/green]"
        )
