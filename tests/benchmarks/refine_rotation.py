"""Where the refinement's rotation error lies: per body axis and per frequency band (issue 4).

Runs `refine_trajectory` on the sample survey of the refinement tests (seed 3, the planar start
of `tests/semirigid/conftest.py`), once per ``--set`` group of overrides (none: the defaults),
and prints the surface RMS, the ATE and the rotation RMSE against ground truth (after the
Umeyama alignment, as the tests do), then the rotation error in the body frame about x (roll),
y (pitch) and z (yaw), split at about 0.3 Hz into a slow part (a Gaussian low-pass) and the
rest, and the share of each axis's error power in frequency bands. The gait's sway (roll,
≈1 Hz) and nod (pitch, ≈2 Hz) are printed from ground truth for comparison.

    .venv/bin/python tests/benchmarks/refine_rotation.py [--set smooth_tilt_deg=2.0 ...] ...
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

F64 = NDArray[np.float64]
BANDS_HZ = ((0.0, 0.5), (0.5, 1.5), (1.5, 2.5), (2.5, 5.0), (5.0, 50.0))


def _body_errors(truth: F64, estimate: F64) -> F64:
    """(N, 3) rotation vectors of truthᵀ·estimate (the error in the body frame), radians."""
    rel = np.einsum("nji,njk->nik", truth[:, :3, :3], estimate[:, :3, :3])
    return np.asarray(Rotation.from_matrix(rel).as_rotvec())


def _report(name: str, error: F64, dt: float) -> None:
    slow = gaussian_filter1d(error, 0.5 / dt, axis=0)
    rms = lambda x: np.degrees(np.sqrt(np.mean(x**2, axis=0)))  # noqa: E731
    total = np.degrees(np.sqrt(np.mean(np.sum(error**2, axis=1))))
    print(
        f"  {name}: rotation RMSE {total:.3f}°; about x, y, z {np.round(rms(error), 3)}, "
        f"slow {np.round(rms(slow), 3)}, the rest {np.round(rms(error - slow), 3)}"
    )


def _bands(error: F64, dt: float) -> None:
    freq = np.fft.rfftfreq(len(error), dt)
    for axis, label in enumerate(("x (roll)", "y (pitch)", "z (yaw)")):
        power = np.abs(np.fft.rfft(error[:, axis])) ** 2
        shares = [power[(freq >= lo) & (freq < hi)].sum() / power.sum() for lo, hi in BANDS_HZ]
        print(
            f"    {label:9s} "
            + "  ".join(
                f"{lo:g}–{hi:g} Hz {s * 100:4.1f}%"
                for (lo, hi), s in zip(BANDS_HZ, shares, strict=True)
            )
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--set",
        nargs="+",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one run with these RefineParams overrides (repeat for more runs)",
    )
    args = parser.parse_args()

    from lasermap_cli.semirigid import RefineParams, refine_trajectory
    from lasermap_cli.simulate import preset_config, simulate_survey
    from tests.semirigid.conftest import make_problem

    p = make_problem(simulate_survey(preset_config("sample", seed=3)))
    dt = float(np.median(np.diff(p.node_times)))
    euler = Rotation.from_matrix(p.truth[:, :3, :3]).as_euler("ZYX")
    freq = np.fft.rfftfreq(len(euler), dt)
    for k, label in ((2, "roll (sway)"), (1, "pitch (nod)")):
        power = np.abs(np.fft.rfft(euler[:, k] - euler[:, k].mean())) ** 2
        print(
            f"gt {label}: RMS {np.degrees(euler[:, k].std()):.2f}°, "
            f"peak at {freq[1 + np.argmax(power[1:])]:.2f} Hz"
        )
    print("planar start:")
    _report("start", _body_errors(p.truth, p.in_world(p.planar)), dt)
    runs: list[dict[str, Any]] = [
        {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in group)}
        for group in args.set
    ] or [{}]
    for overrides in runs:
        result = refine_trajectory(
            p.points_base, p.times, p.node, p.node_times, p.planar, RefineParams(**overrides)
        )
        ate, rot = p.ate(result.poses)
        print(
            f"{overrides or 'defaults'}: {len(result.iterations)} iterations, surface RMS "
            f"{p.surface_rms(result.poses) * 1000:.2f} mm, ATE {ate * 1000:.1f} mm, "
            f"rotation {rot:.3f}°"
        )
        error = _body_errors(p.truth, p.in_world(result.poses))
        _report("refined", error, dt)
        _bands(error, dt)


if __name__ == "__main__":
    main()
