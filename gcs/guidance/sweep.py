"""A terminal sweep for a pair whose estimated positions cannot tell the last metre apart
(docs/estimators.md): the pair's relative position is flown along an Archimedean spiral out
to a radius and back in, so that the true relative position sweeps the disk of the estimates'
error and passes within a physical latch's capture distance. Pure: time in, offset out."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Distance between the spiral's turns (m): below twice link-sim's 0.10 m capture distance,
#: so that a static offset inside the disk is passed within the capture distance.
SWEEP_SPACING_M = 0.15
#: Gain (1/s) of the feedback that keeps the pair on its spiral (on top of the feedforward).
SWEEP_GAIN_PER_S = 0.5
#: The relative command is at most this many times the sweep speed (a pair that fell far
#: behind its spiral, a lagging ensemble, is brought back at a bounded speed).
SWEEP_MAX_FACTOR = 2.0


def _spiral(s: float, b: float) -> FloatArray:
    theta = math.sqrt(2.0 * max(s, 0.0) / b)
    return np.array([b * theta * math.cos(theta), b * theta * math.sin(theta)])


def sweep_offset(t_s: float, speed_m_s: float, radius_m: float,
                 spacing_m: float = SWEEP_SPACING_M) -> tuple[FloatArray, FloatArray]:
    """The relative position (m) the pair is to be at t_s after its sweep began, and its rate
    (m/s): along the spiral r = b theta (b = spacing / 2 pi) at about speed_m_s, out to
    radius_m and back in, again and again."""
    if not (speed_m_s > 0 and radius_m > 0 and spacing_m > 0):
        raise ValueError("sweep speed, radius and spacing must be positive")
    b = spacing_m / (2.0 * math.pi)
    length = radius_m**2 / (2.0 * b)  # arc length out to the radius (s = b theta^2 / 2)

    def at(t: float) -> FloatArray:
        s = (speed_m_s * t) % (2.0 * length)
        return _spiral(s if s <= length else 2.0 * length - s, b)

    h = 0.05
    return at(t_s), (at(t_s + h) - at(max(t_s - h, 0.0))) / (t_s + h - max(t_s - h, 0.0))
