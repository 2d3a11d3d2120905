"""Scaling benchmark: the pipeline on surveys 1×, 2×, 4× … a base duration — wall time, CPU time
and peak RSS per stage, and the growth exponent of each (the slope of log cost over log
duration: 1 is linear).

Each survey is simulated and processed in its own process, so that no survey's peak memory
(``ru_maxrss`` only grows) is counted against the next; the stages' figures come from the run's
report.json. Writes tests/benchmarks/results/scale.json (or --name).

    .venv/bin/python tests/benchmarks/bench_scale.py [--base 30] [--factors 1 2 4] [--preset paper]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
FIGURES = ("wall_s", "cpu_s", "peak_rss_mb")


def growth_exponent(durations: list[float], values: list[float]) -> float | None:
    """Least-squares slope of log(value) over log(duration); None with fewer than two points."""
    pairs = [(math.log(d), math.log(v)) for d, v in zip(durations, values, strict=True) if v > 0]
    if len(pairs) < 2:
        return None
    mx = sum(x for x, _ in pairs) / len(pairs)
    my = sum(y for _, y in pairs) / len(pairs)
    sxx = sum((x - mx) ** 2 for x, _ in pairs)
    if sxx == 0:
        return None
    return round(sum((x - mx) * (y - my) for x, y in pairs) / sxx, 3)


def _lasermap(*args: str) -> list[str]:
    return [sys.executable, "-m", "lasermap_cli", *args]


def _survey(preset: str, duration: float, seed: int, folder: Path) -> tuple[Path, float]:
    """Simulate (unless already there) and return the log and the simulation's wall time."""
    log = folder / "survey.bag"
    if log.is_file():
        return log, 0.0
    started = time.perf_counter()
    command = _lasermap("simulate", "-o", str(folder), "--preset", preset)
    command += ["--duration", str(duration), "--seed", str(seed), "--format", "bag"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return log, time.perf_counter() - started


def _run(log: Path, out: Path, pipeline: str) -> dict[str, Any]:
    """`lasermap run` in a fresh process; its wall time and report's per-stage figures."""
    started = time.perf_counter()
    subprocess.run(
        _lasermap("run", str(log), "-o", str(out), "--pipeline", pipeline, "--force"),
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - started
    report = json.loads((out / "report.json").read_text())
    stages = {
        name: {k: section.get(k) for k in (*FIGURES, "points", "slices") if k in section}
        for name, section in report.items()
        if isinstance(section, dict) and "wall_s" in section and name != "pipeline"
    }
    return {"wall_s": round(wall, 2), "stages": stages}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=float, default=30.0, help="base survey duration, s")
    parser.add_argument("--factors", type=float, nargs="+", default=[1.0, 2.0, 4.0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pipeline", default="backpack")
    parser.add_argument("--work", type=Path, default=Path("/tmp/lasermap_bench_scale"))
    parser.add_argument("--name", default="scale", help="results/NAME.json")
    args = parser.parse_args()

    runs: list[dict[str, Any]] = []
    for factor in args.factors:
        duration = args.base * factor
        folder = args.work / f"{args.preset}_{duration:g}s_seed{args.seed}"
        log, simulate_s = _survey(args.preset, duration, args.seed, folder)
        run = _run(log, folder / "out", args.pipeline)
        runs.append({"factor": factor, "duration_s": duration, "simulate_s": round(simulate_s, 1)})
        runs[-1].update(run)
        print(json.dumps(runs[-1]), flush=True)

    durations = [r["duration_s"] for r in runs]
    exponents: dict[str, Any] = {
        "total_wall_s": growth_exponent(durations, [r["wall_s"] for r in runs])
    }
    for stage in runs[0]["stages"]:
        exponents[stage] = {
            k: growth_exponent(durations, [float(r["stages"][stage].get(k) or 0) for r in runs])
            for k in FIGURES
        }
    result = {
        "stage": "scale",
        "preset": args.preset,
        "seed": args.seed,
        "pipeline": args.pipeline,
        "base_duration_s": args.base,
        "runs": runs,
        "growth_exponent": exponents,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_avg_1min": os.getloadavg()[0],
        },
        "command": "python tests/benchmarks/bench_scale.py "
        + f"--base {args.base:g} --factors {' '.join(f'{f:g}' for f in args.factors)} "
        + f"--preset {args.preset} --seed {args.seed}",
        "note": "peak_rss_mb of a stage is the process's peak so far (ru_maxrss), so it carries "
        "the earlier stages' peaks",
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["growth_exponent"], indent=2))


if __name__ == "__main__":
    main()
