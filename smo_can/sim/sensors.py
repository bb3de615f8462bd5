"""ESC sensor models: noise, offsets, quantization, vibration, message rates and jitter."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SensorParameters:
    """How the ESC sensor cluster sees the true motion (SI units)."""

    steering_resolution: float = math.radians(0.1)
    """Steering wheel angle quantization [rad]."""
    yaw_rate_noise: float = math.radians(0.2)
    """Yaw rate white noise RMS [rad/s]."""
    yaw_rate_offset: float = math.radians(0.15)
    """Yaw rate constant offset [rad/s]."""
    lateral_acceleration_noise: float = 0.15
    """Lateral acceleration white noise RMS [m/s^2]."""
    lateral_acceleration_offset: float = 0.08
    """Lateral acceleration constant offset [m/s^2]."""
    longitudinal_acceleration_noise: float = 0.15
    """Longitudinal acceleration white noise RMS [m/s^2]."""
    longitudinal_acceleration_offset: float = -0.05
    """Longitudinal acceleration constant offset [m/s^2]."""
    speed_noise: float = 0.03
    """Vehicle speed white noise RMS [m/s]."""
    steering_period: float = 0.01
    """Steering angle message period [s]."""
    inertial_period: float = 0.01
    """Yaw rate / acceleration message period [s]."""
    speed_period: float = 0.02
    """Wheel speed message period [s]."""
    timestamp_jitter: float = 0.0005
    """Uniform +- jitter of each row's timestamp [s]."""
    lateral_acceleration_vibration: float = 0.0
    """RMS over the drive of band-limited body vibration on the lateral acceleration
    [m/s^2] (see :func:`vibration`); 0: a quiet car. A real track car: about 1."""
    yaw_rate_vibration: float = 0.0
    """RMS over the drive of band-limited vibration on the yaw rate [rad/s]; real: ~0.013."""


VIBRATING = SensorParameters(lateral_acceleration_vibration=0.95, yaw_rate_vibration=0.013)
"""A sensor cluster on a car with a stiff suspension on a real road: the high-passed
(above ~2 Hz) noise of a measured track drive, 0.95 m/s^2 on a_y and 0.013 rad/s on the
yaw rate, on top of the default white noise and offsets."""

ROAD_BAND = (2.0, 14.0)
"""Road roughness band [Hz]: body and seat modes up to wheel hop."""
ENGINE_ORDERS = ((0.5, 1.0), (1.0, 0.6), (2.0, 0.4))
"""Engine orders (order of the crank speed, relative amplitude) that reach the cluster."""
SENSOR_BANDWIDTH = 20.0
"""Corner of the cluster's first-order output filter [Hz]; nothing passes above 45 Hz
(no aliasing at 100 Hz messages)."""
GEARS = (3.6, 2.2, 1.5, 1.15, 0.92, 0.75)
"""Gearbox ratios [-], with FINAL_DRIVE and WHEEL_RADIUS for the engine speed."""
FINAL_DRIVE = 3.7
WHEEL_RADIUS = 0.33
"""[m]"""


def engine_speed(speed: FloatArray) -> FloatArray:
    """Engine speed [rev/s] of a car at a road speed [m/s]: the highest gear above
    2000 rpm (first gear below), never below 800 rpm idle."""
    wheel = np.abs(speed) / (2.0 * math.pi * WHEEL_RADIUS)
    crank = np.maximum(wheel * GEARS[0] * FINAL_DRIVE, 800.0 / 60.0)  # first gear or idle
    chosen = np.zeros_like(wheel, dtype=bool)
    for ratio in reversed(GEARS):  # the highest gear first
        engine = wheel * ratio * FINAL_DRIVE
        pick = ~chosen & (engine >= 2000.0 / 60.0)
        crank = np.where(pick, engine, crank)
        chosen |= pick
    return crank


def _band_pass(x: FloatArray, dt: float, low: float, high: float) -> FloatArray:
    """Second-order high-pass at ``low`` then second-order low-pass at ``high`` [Hz]
    (bilinear Butterworth sections)."""

    def section(signal: FloatArray, corner: float, highpass: bool) -> FloatArray:
        k = math.tan(math.pi * corner * dt)
        q = math.sqrt(2.0)
        norm = 1.0 / (1.0 + q * k + k * k)
        kk = k * k
        b = (norm, -2.0 * norm, norm) if highpass else (kk * norm, 2.0 * kk * norm, kk * norm)
        a1 = 2.0 * (k * k - 1.0) * norm
        a2 = (1.0 - q * k + k * k) * norm
        out = np.empty_like(signal)
        x1 = x2 = y1 = y2 = 0.0
        for i, value in enumerate(signal.tolist()):
            y = b[0] * value + b[1] * x1 + b[2] * x2 - a1 * y1 - a2 * y2
            x2, x1, y2, y1 = x1, value, y1, y
            out[i] = y
        return out

    return section(section(x, low, True), high, False)


def _unit(signal: FloatArray) -> FloatArray:
    """The signal scaled to an RMS of 1 (unchanged if it is all zero)."""
    power = float(np.mean(signal * signal))
    return signal / math.sqrt(power) if power > 0.0 else signal


def vibration(speed: FloatArray, dt: float, rms: float, rng: np.random.Generator) -> FloatArray:
    """Band-limited vibration [unit of ``rms``] at rows ``dt`` [s] apart for a true road
    speed [m/s] per row, scaled to ``rms`` over the drive.

    Road roughness: white noise band-passed to ROAD_BAND, growing as sqrt(speed) (none
    at standstill). Engine: ENGINE_ORDERS of the engine speed (a gearbox, see
    :func:`engine_speed`) with random phases and slowly wandering amplitudes, through the
    cluster's output filter (SENSOR_BANDWIDTH; orders above 45 Hz do not reach the
    messages). Half of the power from each. Zero mean: no offset, no drift.
    """
    n = len(speed)
    if rms == 0.0 or n == 0:
        return np.zeros(n)
    road = _band_pass(rng.standard_normal(n), dt, *ROAD_BAND)
    road *= np.sqrt(np.clip(np.abs(speed) / 30.0, 0.0, 2.0))
    crank = engine_speed(speed)
    engine = np.zeros(n)
    for order, amplitude in ENGINE_ORDERS:
        frequency = order * crank
        phase = rng.uniform(0.0, 2.0 * math.pi) + 2.0 * math.pi * np.cumsum(frequency) * dt
        wander = 1.0 + 0.3 * _unit(_band_pass(rng.standard_normal(n), dt, 0.05, 0.5))
        gain = np.where(frequency < 45.0, 1.0 / np.sqrt(1.0 + (frequency / SENSOR_BANDWIDTH) ** 2),
                        0.0)
        engine += amplitude * gain * np.clip(wander, 0.2, 2.0) * np.sin(phase)
    mixed = math.sqrt(0.5) * (_unit(road) + _unit(engine))
    return rms * _unit(mixed)
