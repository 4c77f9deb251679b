"""The localisation fix: true pose plus noise at a rate, standing in for the paper's visual SLAM.

Scenario section `[localisation]`; a rate of 0 sends no fix (pure odometry).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FixParams:
    rate_hz: float = 2.0          # fixes per second; 0 = none
    noise_xy: float = 0.02        # std of the position error [m]
    noise_th: float = 0.01        # std of the heading error [rad]

    def validate(self):
        if self.rate_hz < 0 or self.noise_xy < 0 or self.noise_th < 0:
            raise ValueError("rate_hz and noises must be >= 0")


def noisy_fix(params: FixParams, pose, rng: np.random.Generator) -> list[float]:
    x, y, th = pose
    return [x + rng.normal(0.0, params.noise_xy), y + rng.normal(0.0, params.noise_xy),
            th + rng.normal(0.0, params.noise_th)]
