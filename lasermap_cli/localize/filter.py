"""The particle filter over planar poses (x, y, yaw): sample motion, weight, low-variance
resampling, and recovery as in augmented MCL (Thrun, Burgard, Fox: Probabilistic Robotics,
tables 4.3, 4.4 and 8.3).

Augmented MCL injects a few random particles while the short-term average likelihood is below
the long-term one; with 500 particles over a building few land near the truth, so here a
collapse (w_fast well below w_slow) re-seeds the whole floor with the global particle count:
a kidnapped or lost filter localises itself again instead of tracking a wrong hypothesis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "RECOVERY_RATIO",
    "MclParams",
    "MotionNoise",
    "ParticleFilter",
    "low_variance_indices",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class MotionNoise:
    """σ of the sampled motion: translation per metre travelled, heading per metre and per
    radian turned, and floors per update (the odometry is never exact, not even at rest)."""

    trans_per_m: float = 0.05
    rot_per_m: float = math.radians(1.0)
    rot_per_rad: float = 0.05
    trans_min: float = 0.005  # m
    rot_min: float = math.radians(0.2)


@dataclass(frozen=True)
class MclParams:
    """Parameters of `localize`: the measurement noise, the particle counts, the resampling and
    the recovery (the model is the `LocalizationMap`'s)."""

    particles: int = 500  # while tracking
    global_particles: int = 5000  # from a uniform start, until converged
    seed: int = 0
    init_sigma_xy: float = 0.1  # spread of a known start, m
    init_sigma_yaw: float = math.radians(3.0)
    sigma_3d: float = 0.04  # point-to-plane noise on top of the surfel's thickness, m
    sigma_2d: float = 0.05  # end point to wall distance noise, m
    # a global start weighs with σ times this until it converges: particles a few decimetres
    # off the truth must still outweigh those in the wrong room (annealing)
    global_sigma_scale: float = 3.0
    # `independent` while a global start has not converged: one update must not pick a winner
    # among thousands of hypotheses, a few must (annealing the likelihood)
    independent_global: float = 2.0
    alpha_hit: float = 0.8
    alpha_rand: float = 0.2
    # measurements of one update are correlated (points of one wall share its error): the
    # log-likelihood is scaled as if there were at most this many independent ones
    independent: float = 30.0
    max_points_3d: int = 300  # scanner points per update (a seeded random subset)
    max_beams_2d: int = 90  # profiler beams per update (evenly spaced)
    update_period: float = 0.2  # s between measurement updates
    resample_neff: float = 0.5  # resample when N_eff < this fraction of the particles
    converged_spread: float = 0.3  # m: a global start becomes tracking (fewer particles)
    recovery: bool = True
    alpha_slow: float = 0.01
    alpha_fast: float = 0.1
    # recover only when the short-term average likelihood falls below this share of the
    # long-term one: the average of a good track wanders with what the sensor sees (a crowd,
    # a view of unmapped space), a lost one collapses. None: the model's (`RECOVERY_RATIO`)
    recovery_ratio: float | None = None
    motion: MotionNoise = field(default_factory=MotionNoise)


# the 3D model's average wanders more (the scanner's narrow view alternates between mapped walls
# and open space; 0.25 re-seeded good tracks on the 40 s sample walks), the 2D one's less
# (0.1 missed a 2.9 m kidnapping on the tiny walk)
RECOVERY_RATIO = {"3d": 0.1, "2d": 0.25}


def low_variance_indices(weights: F64, count: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """``count`` indices drawn by the low-variance (systematic) sampler: one random offset,
    evenly spaced pointers into the cumulative weights (table 4.4): O(N), and a particle of
    weight w is copied ⌊count·w⌋ or ⌈count·w⌉ times."""
    cum = np.cumsum(weights)
    cum /= cum[-1]
    pointers = (rng.uniform() + np.arange(count)) / count
    return np.minimum(np.searchsorted(cum, pointers, side="right"), len(weights) - 1)


class ParticleFilter:
    """Particles (P, 3: x, y, yaw) with normalised weights; the state of one localisation run."""

    def __init__(self, params: MclParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self.particles = np.zeros((0, 3))
        self.weights = np.zeros(0)
        self.w_slow = 0.0
        self.w_fast = 0.0
        self.recoveries = 0
        self.global_mode = False

    def __len__(self) -> int:
        return len(self.particles)

    def start_at(self, pose: F64) -> None:
        """``particles`` particles around a known pose (x, y, yaw)."""
        p = self.params
        n = p.particles
        noise = self.rng.normal(size=(n, 3)) * (p.init_sigma_xy, p.init_sigma_xy, p.init_sigma_yaw)
        self.particles = np.asarray(pose, np.float64)[None, :] + noise
        self.weights = np.full(n, 1.0 / n)
        self.global_mode = False

    def start_anywhere(self, positions: F64, jitter: float) -> None:
        """``global_particles`` particles at random standing positions (F, 2), each moved by up
        to ± ``jitter`` m, with uniform headings."""
        n = self.params.global_particles
        self.particles = self._random(positions, jitter, n)
        self.weights = np.full(n, 1.0 / n)
        self.global_mode = True

    def _random(self, positions: F64, jitter: float, n: int) -> F64:
        pick = positions[self.rng.integers(0, len(positions), n)]
        xy = pick + self.rng.uniform(-jitter, jitter, (n, 2))
        return np.column_stack([xy, self.rng.uniform(-math.pi, math.pi, n)])

    def predict(self, delta: F64) -> None:
        """Move every particle by the odometry increment ``delta`` (dx, dy, dyaw in the base
        frame of the earlier pose) with noise growing with the motion."""
        m = self.params.motion
        n = len(self.particles)
        dist = math.hypot(delta[0], delta[1])
        s_t = m.trans_min + m.trans_per_m * dist
        s_r = m.rot_min + m.rot_per_m * dist + m.rot_per_rad * abs(delta[2])
        dx = delta[0] + self.rng.normal(0.0, s_t, n)
        dy = delta[1] + self.rng.normal(0.0, s_t, n)
        dyaw = delta[2] + self.rng.normal(0.0, s_r, n)
        yaw = self.particles[:, 2]
        c, s = np.cos(yaw), np.sin(yaw)
        self.particles[:, 0] += c * dx - s * dy
        self.particles[:, 1] += s * dx + c * dy
        self.particles[:, 2] = np.mod(yaw + dyaw + math.pi, 2.0 * math.pi) - math.pi

    def weigh(self, loglik: F64, measurements: int) -> None:
        """Multiply the weights by the (tempered) likelihoods and track the average likelihood
        per measurement for recovery (w_slow, w_fast)."""
        p = self.params
        independent = p.independent_global if self.global_mode else p.independent
        scale = min(1.0, independent / max(measurements, 1))
        log_w = np.log(np.maximum(self.weights, 1e-300)) + scale * loglik
        top = float(np.max(log_w))
        w = np.exp(log_w - top)
        self.weights = w / w.sum()
        per = float(np.sum(self.weights * np.exp(loglik / max(measurements, 1))))
        if self.w_slow == 0.0:
            self.w_slow = self.w_fast = per
        else:
            self.w_slow += p.alpha_slow * (per - self.w_slow)
            self.w_fast += p.alpha_fast * (per - self.w_fast)

    def estimate(self) -> tuple[F64, float, float]:
        """Weighted mean pose (circular mean of yaw), the xy spread (√ of the trace of the
        weighted covariance, m) and the yaw spread (circular std, rad)."""
        w = self.weights
        xy = w @ self.particles[:, :2]
        c = float(w @ np.cos(self.particles[:, 2]))
        s = float(w @ np.sin(self.particles[:, 2]))
        yaw = math.atan2(s, c)
        d = self.particles[:, :2] - xy
        spread = math.sqrt(float(w @ np.einsum("ij,ij->i", d, d)))
        r = min(math.hypot(c, s), 1.0)
        yaw_spread = math.sqrt(-2.0 * math.log(max(r, 1e-12)))
        return np.array([xy[0], xy[1], yaw]), spread, yaw_spread

    def resample(self, positions: F64 | None, jitter: float, spread: float) -> bool:
        """Low-variance resampling when the effective sample size is low; a global start
        shrinks to the tracking count once the spread is below ``converged_spread``. With
        recovery, a collapse of the likelihood (w_fast < recovery_ratio · w_slow) restarts
        the filter from the whole floor, as a global start. True if resampled."""
        p = self.params
        ratio = p.recovery_ratio if p.recovery_ratio is not None else 0.25
        collapsed = p.recovery and self.w_slow > 0 and self.w_fast < ratio * self.w_slow
        if collapsed and positions is not None and len(positions):
            self.start_anywhere(positions, jitter)
            self.recoveries += 1
            self.w_slow = self.w_fast = 0.0
            return True
        if self.global_mode and spread < p.converged_spread:
            self.global_mode = False
            count = p.particles
        else:
            count = len(self.particles)
        neff = 1.0 / float(np.sum(self.weights**2))
        if count == len(self.particles) and neff >= p.resample_neff * len(self.particles):
            return False
        self.particles = self.particles[low_variance_indices(self.weights, count, self.rng)]
        self.weights = np.full(count, 1.0 / count)
        return True
