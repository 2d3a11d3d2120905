"""Decode benchmark: simulate the paper-sized survey, write it in each log format, decode it.

Figures per format (ROS 1 bag, ROS 2 bag (MCAP storage), standalone MCAP): wall time,
messages/s, points/s and peak RSS of (a) the per-message API ``Log.slices``, (b) the batched
API ``Log.slice_batches`` and (c) ``Log.scans``; plus the time of ``lasermap info``'s checks.
Each decode runs in a fresh subprocess so that its peak RSS is its own. Writes
tests/benchmarks/results/decode.json.

    .venv/bin/python tests/benchmarks/bench_decode.py [--preset paper] [--formats bag,ros2,mcap]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results" / "decode.json"
MODES = ("slices", "slice_batches", "scans", "timecheck")


def _vm_hwm_mb() -> float:
    """Peak RSS of this process since exec (VmHWM; ru_maxrss survives fork + exec on Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    from lasermap_cli.report import peak_rss_mb

    return peak_rss_mb()


def _decode(path: str, mode: str) -> dict[str, Any]:
    from lasermap_cli.io.logs import open_log

    rss0 = _vm_hwm_mb()
    t0 = time.perf_counter()
    c0 = time.process_time()
    messages = points = 0
    with open_log(path) as log:
        if mode == "slices":
            for s in log.slices("/scanner/points"):
                messages += 1
                points += len(s)
        elif mode == "slice_batches":
            for b in log.slice_batches("/scanner/points", max_points=1_000_000):
                messages += len(b.slice_stamps)
                points += len(b)
        elif mode == "scans":
            for scan in log.scans("/profiler/scan"):
                messages += 1
                points += len(scan.ranges)
        else:
            from lasermap_cli.io.timecheck import check_times

            report = check_times(log)
            messages = sum(t.count for t in report.topics.values())
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {
        "mode": mode,
        "wall_s": round(wall, 3),
        "cpu_s": round(cpu, 3),
        "messages": messages,
        "points": points,
        "messages_per_s": round(messages / wall, 1),
        "points_per_s": round(points / wall, 1),
        "points_per_cpu_s": round(points / cpu, 1) if cpu > 0 else None,
        "peak_rss_mb": round(_vm_hwm_mb(), 1),
        "rss_at_start_mb": round(rss0, 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--formats", default="bag,ros2,mcap")
    parser.add_argument("--out", type=Path, default=None, help="keep the logs here (default: temp)")
    parser.add_argument(
        "--reuse", action="store_true", help="decode the logs already in --out (no simulation)"
    )
    parser.add_argument("--decode", nargs=2, metavar=("PATH", "MODE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.decode:
        print(json.dumps(_decode(args.decode[0], args.decode[1])))
        return

    from lasermap_cli.io.atomic import atomic_write_text
    from lasermap_cli.report import peak_rss_mb
    from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

    out = args.out or Path(tempfile.mkdtemp(prefix="bench_decode_"))
    result: dict[str, Any] = {
        "stage": "decode",
        "preset": args.preset,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
        },
    }
    survey = None
    if args.reuse:
        if args.out is None or not RESULTS.is_file():
            parser.error("--reuse needs --out with the logs of an earlier run and its results file")
        previous = json.loads(RESULTS.read_text())
        for key in ("simulate_s", "slices", "points", "scans", "simulate_peak_rss_mb"):
            result[key] = previous.get(key)
    else:
        t0 = time.perf_counter()
        survey = simulate_survey(preset_config(args.preset))
        result["simulate_s"] = round(time.perf_counter() - t0, 2)
        result["slices"] = len(survey.scanner_slices)
        result["points"] = int(sum(len(s) for s in survey.scanner_slices))
        result["scans"] = len(survey.profiler_scans)
        result["simulate_peak_rss_mb"] = round(peak_rss_mb(), 1)
    print(
        f"simulated {args.preset}: {result['slices']} slices, {result['points']} points in {result['simulate_s']} s",
        flush=True,
    )
    result["formats"] = {}
    names = {"bag": "survey.bag", "ros2": "survey", "mcap": "survey.mcap"}
    for fmt in args.formats.split(","):
        t0 = time.perf_counter()
        if survey is None:
            path = out / fmt / names[fmt]
            write_s = previous.get("formats", {}).get(fmt, {}).get("write_s")
        else:
            path = write_survey(survey, out / fmt, fmt=fmt)
            write_s = round(time.perf_counter() - t0, 2)
        entry: dict[str, Any] = {
            "path": str(path),
            "write_s": write_s,
            "size_mb": round(_size(path) / 1e6, 1),
        }
        for mode in MODES:
            proc = subprocess.run(
                [sys.executable, __file__, "--decode", str(path), mode],
                capture_output=True,
                text=True,
                check=True,
            )
            entry[mode] = json.loads(proc.stdout.strip().splitlines()[-1])
            print(fmt, json.dumps(entry[mode]), flush=True)
        result["formats"][fmt] = entry
    # the headline figure: batched decode of the standalone MCAP (else the first format)
    key = "mcap" if "mcap" in result["formats"] else next(iter(result["formats"]))
    best = result["formats"][key]["slice_batches"]
    result.update(
        wall_s=best["wall_s"], peak_rss_mb=best["peak_rss_mb"], points_per_s=best["points_per_s"]
    )
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(RESULTS, json.dumps(result, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
