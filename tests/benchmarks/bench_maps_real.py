"""Profiler maps of the real CARMEN logs: the two halves of each walk mapped apart and scored
against each other, with and without the grazing rule of `lasermap_cli.maps.occupancy`.

Real logs have no true map, but a building does not change between the first and the second
half of a walk (people aside): a map rule that keeps the walls it saw and invents none makes
the two halves' maps agree more. For each log of ``../shared/data/carmen`` (Freiburg building
079, Intel Research Lab, ACES) the scans are placed with the log's reference poses (one pose
per scan), split at the middle, and mapped at 5 cm with ranges cut at 25 m; each half is scored
against the other (`compare_grids`, 10 cm): occupied precision, recall of what the half saw, and
the tolerant IoU, for ``surface_margin=0`` (misses counted up to the hit, the old rule) and the
default (misses stop a cell short of the surface along the beam).

    .venv/bin/python tests/benchmarks/bench_maps_real.py [--data ../shared/data/carmen]

Writes tests/benchmarks/results/maps_real.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).resolve().parent / "results"
DATA = ROOT.parent / "shared" / "data" / "carmen"
LOGS = ("freiburg-079", "intel", "aces")
sys.path.insert(0, str(ROOT))

from tests.maps.real_halves import half_maps  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args()
    cases = []
    for name in LOGS:
        path = args.data / f"{name}-corrected.log.gz"
        old, new = half_maps(path, (0.0, None))
        row = {"log": path.name, "misses_to_the_hit": old, "misses_stop_a_cell_short": new}
        cases.append(row)
        print(json.dumps(row), flush=True)
    result = {
        "command": ".venv/bin/python tests/benchmarks/bench_maps_real.py",
        "machine": platform.platform(),
        "definition": "profiler maps (5 cm, ranges cut at 25 m) of the first and second half of "
        "each log on its reference poses, scored against each other within 10 cm",
        "cases": cases,
    }
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "maps_real.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
