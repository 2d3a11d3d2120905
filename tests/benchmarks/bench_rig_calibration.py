"""Issue 24: the scanner's clock offset and the walking carrier's lean, over seeds.

Simulates light 30 s walks (the tiny preset's scanner, no people) with a scanner clock offset,
and walks with standing stretches of several lengths, then calibrates:
- ``clock``: parameters x y roll pitch yaw time_offset along the true trajectory and along
  the planar one (x, y, heading of the truth: what a planar SLAM sees), errors of the offset
  (ms) and of the mount's rotation (deg);
- ``lean``: the mount with and without the ``lean`` parameter along the planar trajectory,
  the mount pitch's error, the lean found, whether it was held, the standing share.

    PYTHONPATH=. python tests/benchmarks/bench_rig_calibration.py [--seeds 1,2,3] [-o OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lasermap_cli.config.base import load_config
from lasermap_cli.config.calibrate import CalibrateConfig
from lasermap_cli.io.rig import read_rig
from lasermap_cli.stages.calibrate import calibrate
from tests.calibration.test_rig_timing_lean import _survey

MOUNT = ["x", "y", "roll", "pitch", "yaw"]


def _errors(rig: Path, truth: Path) -> dict[str, float]:
    got, true = read_rig(rig).sensor("scanner"), read_rig(truth).sensor("scanner")
    rpy = np.subtract(got.rotation_rpy_deg, true.rotation_rpy_deg)
    return {
        "time_offset_error_ms": round(1000 * (got.time_offset - true.time_offset), 3),
        "roll_error_deg": round(float(rpy[0]), 4),
        "pitch_error_deg": round(float(rpy[1]), 4),
        "yaw_error_deg": round(float(rpy[2]), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--offsets", default="0.005,0.02,0.05")
    parser.add_argument("--stands", default="1,3,5")
    parser.add_argument("-o", "--out", default="tests/benchmarks/results/rig_calibration.json")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    rows: dict[str, list[dict[str, object]]] = {"clock": [], "lean": []}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for seed in seeds:
            for offset in (float(v) for v in args.offsets.split(",")):
                d = root / f"clock_{seed}_{offset}"
                log, planar, truth = _survey(
                    d, seed=seed, duration=30.0, scanner_clock_offset=offset
                )
                for name, trajectory in (("true", d / "gt_trajectory.tum"), ("planar", planar)):
                    rig = d / name / "rig.yaml"
                    started = time.perf_counter()
                    config = load_config(CalibrateConfig, parameters=[*MOUNT, "time_offset"])
                    calibrate(log, trajectory, rig, config)
                    row = {"seed": seed, "offset_s": offset, "trajectory": name}
                    row |= _errors(rig, truth) | {"wall_s": round(time.perf_counter() - started, 2)}
                    rows["clock"].append(row)
                    print(row, flush=True)
            for stand in (float(v) for v in args.stands.split(",")):
                d = root / f"lean_{seed}_{stand}"
                log, planar, truth = _survey(d, seed=seed, duration=30.0, stand_time=stand)
                for name, extra in (("mount only", []), ("with lean", ["lean"])):
                    rig = d / name.replace(" ", "_") / "rig.yaml"
                    section = calibrate(
                        log, planar, rig, load_config(CalibrateConfig, parameters=[*MOUNT, *extra])
                    )
                    row = {"seed": seed, "stand_s": stand, "parameters": name}
                    row |= _errors(rig, truth)
                    row |= {
                        "lean_deg": read_rig(rig).carrier_lean_deg,
                        "lean": section["carrier"]["lean"],
                        "standing_share": section["carrier"]["standing_share"],
                    }
                    rows["lean"].append(row)
                    print(row, flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {"benchmark": "rig_calibration", "command": " ".join(sys.argv), **rows}, indent=1
        )
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
