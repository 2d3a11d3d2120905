"""Benchmark: Monte Carlo localisation of second walks in the surfel map of a first walk.

The map is built from a first walk (``--seed 1``, no people, the scanner at ``--map-beams`` × 100
lines/s) placed by its ground truth; each second walk (``--scene-seed 1 --seed W``, wheel odometry
at 50 Hz, the preset's people or ``--people``) is localised from its records in memory:

- tracking from the true start, 3D and 2D model: ATE (RMS of the xy error, m), RMS yaw error
  (deg), the update time with 500 particles (median, p95; numba, one thread) and the real-time
  factor (walk duration / localisation wall time);
- global localisation from ``--starts`` random start times per walk (particles over the whole
  floor, 5000): success when the estimate is within 0.5 m of the truth after 10 s of walking;
- the model alone: one 3D likelihood of 300 points for 500 particles, repeated;
- the command (`localize_log`, log decoding included) on the first walk: its real-time factor.

    NUMBA_NUM_THREADS=1 nice -n 10 .venv/bin/python tests/benchmarks/bench_localize.py \
        [--preset tiny|sample] [--walks 2,3,4] [--starts 5] [--people N] [--map-beams 300]

Writes tests/benchmarks/results/localize_<preset>[_people<N>].json.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(ROOT))

from lasermap_cli.localize import (  # noqa: E402
    LocalizationMap,
    MclParams,
    Observation,
    localization_map,
    localize,
    pose_errors,
)
from lasermap_cli.localize.models import loglik_3d  # noqa: E402
from lasermap_cli.simulate import SimulatedSurvey, preset_config, simulate_survey  # noqa: E402
from lasermap_cli.simulate.write import write_survey  # noqa: E402
from lasermap_cli.tools.localization import (  # noqa: E402
    PlanarTrack,
    localize_log,
    observations_2d,
    observations_3d,
    track_from_matrices,
)
from tests.localize.scenes import BASE_Z, map_walk, start_pose, write_map  # noqa: E402

GLOBAL_AFTER_S = 10.0
SUCCESS_M = 0.5


def odometry_track(survey: SimulatedSurvey) -> PlanarTrack:
    samples = survey.odometry
    T = np.tile(np.eye(4), (len(samples), 1, 1))
    T[:, :3, :3] = Rotation.from_quat([s.rotation_xyzw for s in samples]).as_matrix()
    T[:, :3, 3] = [s.translation for s in samples]
    return track_from_matrices(np.array([s.stamp for s in samples]), T)


def observations(survey: SimulatedSurvey, model: str) -> list[Observation]:
    track = odometry_track(survey)
    rig = survey.gt_rig
    if model == "3d":
        T = rig.sensor("scanner").T_base_sensor
        return list(observations_3d(survey.scanner_slices, track, T, 0.2))
    T = rig.sensor("profiler").T_base_sensor
    return list(observations_2d(survey.profiler_scans, track, T, 0.2))


def tracking(
    survey: SimulatedSurvey, obs: list[Observation], lmap: LocalizationMap
) -> dict[str, Any]:
    t0 = time.perf_counter()
    result = localize(obs, lmap, MclParams(), start=start_pose(survey))
    wall = time.perf_counter() - t0
    xy, yaw = pose_errors(result, survey.gt_trajectory)
    ms = result.update_ms[1:]  # the first includes numba's start
    duration = float(result.times[-1] - result.times[0])
    return {
        "ate_rms_m": float(np.sqrt(np.mean(xy**2))),
        "ate_max_m": float(xy.max()),
        "yaw_rms_deg": math.degrees(float(np.sqrt(np.mean(yaw**2)))),
        "update_ms_median": float(np.median(ms)),
        "update_ms_p95": float(np.percentile(ms, 95)),
        "updates": len(result),
        "recoveries": result.recoveries,
        "real_time_factor": duration / wall,
    }


def global_runs(
    survey: SimulatedSurvey,
    obs: list[Observation],
    lmap: LocalizationMap,
    starts: int,
    rng: np.random.Generator,
) -> list[dict[str, Any]]:
    times = np.array([o.time for o in obs])
    latest = times[-1] - GLOBAL_AFTER_S - 0.5
    runs = []
    for k in range(starts):
        t_start = float(rng.uniform(times[0], max(latest, times[0])))
        part = [o for o in obs if o.time >= t_start]
        params = replace(MclParams(), seed=int(rng.integers(1 << 30)))
        t0 = time.perf_counter()
        result = localize(part, lmap, params, start=None)
        wall = time.perf_counter() - t0
        xy, _ = pose_errors(result, survey.gt_trajectory)
        at = int(np.searchsorted(result.times, result.times[0] + GLOBAL_AFTER_S))
        at = min(at, len(xy) - 1)
        runs.append(
            {
                "start_s": t_start - times[0],
                "error_after_10s_m": float(xy[at]),
                "final_error_m": float(xy[-1]),
                "success": bool(xy[at] < SUCCESS_M),
                "wall_s": wall,
            }
        )
        print(f"  global {k}: {runs[-1]}", flush=True)
    return runs


def model_timing(
    lmap: LocalizationMap, obs: list[Observation], repeat: int = 200
) -> dict[str, float]:
    """One 3D likelihood of 300 points for 500 particles around a pose, repeated."""
    rng = np.random.default_rng(0)
    o = max(obs, key=lambda o: len(o.points))
    points = o.points[rng.choice(len(o.points), min(300, len(o.points)), replace=False)]
    particles = np.zeros((500, 3)) + rng.normal(0, 0.1, (500, 3))
    assert lmap.lookup is not None
    loglik_3d(particles, points, BASE_Z, lmap.lookup, 0.04, 0.8, 0.2)  # compile / load
    ms = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        loglik_3d(particles, points, BASE_Z, lmap.lookup, 0.04, 0.8, 0.2)
        ms.append((time.perf_counter() - t0) * 1e3)
    return {"points": len(points), "particles": 500, "median_ms": float(np.median(ms))}


def command_rtf(survey: SimulatedSurvey, map_surfels: Any) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        log = write_survey(survey, folder / "walk", "bag")
        write_map(map_surfels, folder / "map")
        out = {}
        for model in ("3d", "2d"):
            section = localize_log(
                log,
                folder / "map" / "surfels.ply",
                folder / f"run_{model}",
                model=model,
                start=start_pose(survey),
                rig=folder / "walk" / "gt_rig.yaml",
                base_z=BASE_Z,
            )
            out[model] = {
                "wall_s": section["wall_s"],
                "log_duration_s": section["log_duration_s"],
                "real_time_factor": section["real_time_factor"],
                "update_ms_median": section["update_ms"]["median"],
            }
        return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="tiny", choices=["tiny", "sample"])
    parser.add_argument("--walks", default="2,3,4")
    parser.add_argument("--starts", type=int, default=5, help="global starts per walk and model")
    parser.add_argument("--people", type=int, default=None)
    parser.add_argument("--map-beams", type=int, default=300, help="the map walk's scanner beams")
    args = parser.parse_args()
    t0 = time.perf_counter()
    surfels = map_walk(args.preset, beams=args.map_beams)
    print(f"map: {len(surfels)} surfels in {time.perf_counter() - t0:.1f} s", flush=True)
    maps = {
        m: localization_map(surfels, base_z=BASE_Z, profiler_z=0.08, model=m) for m in ("3d", "2d")
    }
    rng = np.random.default_rng(12345)
    walks: dict[str, Any] = {}
    first: SimulatedSurvey | None = None
    timing: dict[str, float] = {}
    for seed in (int(s) for s in args.walks.split(",")):
        survey = simulate_survey(
            preset_config(
                args.preset, seed=seed, scene_seed=1, odometry_rate=50.0, people=args.people
            )
        )
        first = first or survey
        entry: dict[str, Any] = {"walk": survey.summary["walk"]}
        for model in ("3d", "2d"):
            obs = observations(survey, model)
            entry[model] = {"tracking": tracking(survey, obs, maps[model])}
            runs = global_runs(survey, obs, maps[model], args.starts, rng)
            entry[model]["global"] = runs
            if model == "3d" and not timing:
                timing = model_timing(maps[model], obs)
            print(f"walk {seed} {model}: {entry[model]['tracking']}", flush=True)
        walks[str(seed)] = entry
    assert first is not None
    summary: dict[str, Any] = {}
    for model in ("3d", "2d"):
        track = [w[model]["tracking"] for w in walks.values()]
        runs = [r for w in walks.values() for r in w[model]["global"]]
        summary[model] = {
            "tracking_ate_rms_m": [t["ate_rms_m"] for t in track],
            "tracking_yaw_rms_deg": [t["yaw_rms_deg"] for t in track],
            "update_ms_median": [t["update_ms_median"] for t in track],
            "global_success_rate": float(np.mean([r["success"] for r in runs])) if runs else None,
            "global_starts": len(runs),
        }
    report = {
        "command": "NUMBA_NUM_THREADS=1 nice -n 10 .venv/bin/python tests/benchmarks/bench_localize.py "
        + " ".join(sys.argv[1:]),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "preset": args.preset,
        "people": args.people,
        "map_beams": args.map_beams,
        "map_surfels": len(surfels),
        "summary": summary,
        "model_3d_alone": timing,
        "command_on_first_walk": command_rtf(first, surfels),
        "walks": walks,
        "wall_s": time.perf_counter() - t0,
    }
    RESULTS.mkdir(exist_ok=True)
    suffix = f"_people{args.people}" if args.people is not None else ""
    path = RESULTS / f"localize_{args.preset}{suffix}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(summary, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
