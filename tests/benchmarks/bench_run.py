"""Benchmark of the whole `lasermap run` on the paper-sized survey: wall time per stage, total,
peak RSS, real-time factor (survey duration / wall time) and the accuracy against ground truth.

    .venv/bin/python tests/benchmarks/bench_run.py [--log DIR/survey.bag] [--out OUT]

Without --log the paper preset is simulated first (about 5 minutes). Writes
tests/benchmarks/results/run.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--log", type=Path, default=None, help="a simulated survey log (gt beside it)"
    )
    parser.add_argument("--out", type=Path, default=Path("/tmp/lasermap_bench_run"))
    parser.add_argument("--pipeline", default="backpack")
    args = parser.parse_args()

    from lasermap_cli.evaluate import evaluate_survey
    from lasermap_cli.io.logs import open_log
    from lasermap_cli.pipeline import load_pipeline, run_pipeline
    from lasermap_cli.report import peak_rss_mb, read_report

    log = args.log
    if log is None:
        from lasermap_cli.simulate import preset_config, simulate_survey, write_survey

        log = write_survey(
            simulate_survey(preset_config("paper")), args.out.parent / "paper_log", fmt="bag"
        )
    with open_log(log) as opened:
        duration = opened.end - opened.start
    started = time.perf_counter()
    run_pipeline(log, args.out, load_pipeline(args.pipeline), force=True)
    wall = time.perf_counter() - started
    report = read_report(args.out)
    stages = {
        name: {k: section.get(k) for k in ("wall_s", "cpu_s", "peak_rss_mb")}
        for name, section in report.items()
        if isinstance(section, dict) and "wall_s" in section and name != "pipeline"
    }
    evaluation = evaluate_survey(args.out, log.parent)
    result: dict[str, Any] = {
        "stage": "run",
        "log": str(log),
        "survey_duration_s": round(duration, 2),
        "wall_s": round(wall, 2),
        "real_time_factor": round(duration / wall, 3),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "stages": stages,
        "accuracy": _accuracy(evaluation),
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_avg_1min": os.getloadavg()[0],
        },
        "command": f".venv/bin/python tests/benchmarks/bench_run.py --log {log}",
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "run.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


def _accuracy(evaluation: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, part in evaluation.get("trajectories", {}).items():
        if part.get("status") == "ok":
            out[name] = {
                "ate_umeyama_m": part["umeyama"]["ape"]["translation_m"]["rmse"],
                "rot_umeyama_deg": part["umeyama"]["ape"]["rotation_deg"]["rmse"],
            }
    for name, part in evaluation.get("clouds", {}).items():
        if part.get("status") == "ok":
            out[name] = {
                k: part.get(k) for k in ("rms_m", "inlier_rms_m", "median_m", "within_0.02m")
            }
    return out


if __name__ == "__main__":
    main()
