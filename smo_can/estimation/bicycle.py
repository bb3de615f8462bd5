"""Single-track (bicycle) model pieces shared by the estimators and the trust bound: the
linear model's step and the brush (Fiala) axle curve.

Pure float arithmetic: a 2x2 step in CPython is several times faster with
floats than with numpy arrays (see ``tools/bench_step.py``).
"""

from __future__ import annotations

import math

from smo_can.estimation.records import Estimate
from smo_can.estimation.vehicle import GRAVITY, VehicleParameters

_atan2 = math.atan2
_asin = math.asin


def observer_state_step(
    vehicle: VehicleParameters,
    *,
    lateral_velocity: float,
    yaw_rate: float,
    front_cornering_stiffness: float,
    rear_cornering_stiffness: float,
    road_wheel_angle: float,
    speed: float,
    measured_yaw_rate: float,
    yaw_rate_gain: float,
    dt: float,
    lateral_disturbance: float = 0.0,
) -> tuple[float, float]:
    """One backward-Euler step of the bicycle-model observer (paper eq. 1).

    x_hat_dot = W(x_hat) theta + [-u r_hat, 0] + L (r_m - r_hat) with
    L = [-u, yaw_rate_gain]. The first entry makes the kinematic term use
    the measured yaw rate; with it A - L C has trace < 0 and determinant
    c_f c_r (a + b)^2 / (m I u^2) + ... > 0 for every positive stiffness and
    speed, so the observer is stable over the whole stiffness box. Backward
    Euler keeps that for any dt. ``lateral_disturbance`` [m/s^2] is subtracted
    from v_dot (the road bank's g sin(phi), when known). ``speed`` must be
    positive [m/s]; returns
    the new (lateral_velocity [m/s], yaw_rate [rad/s]).
    """
    m = vehicle.mass
    inertia = vehicle.yaw_inertia
    a = vehicle.cg_to_front_axle
    b = vehicle.cg_to_rear_axle
    cf = front_cornering_stiffness
    cr = rear_cornering_stiffness
    mu_ = m * speed
    iu = inertia * speed
    coupling = b * cr - a * cf
    a11 = -(cf + cr) / mu_
    a12 = coupling / mu_  # the -u of A cancels against L[0] = -u
    a21 = coupling / iu
    a22 = -(a * a * cf + b * b * cr) / iu - yaw_rate_gain
    f1 = cf * road_wheel_angle / m - speed * measured_yaw_rate - lateral_disturbance
    f2 = a * cf * road_wheel_angle / inertia + yaw_rate_gain * measured_yaw_rate
    # (I - dt A) x_next = x + dt f
    m11 = 1.0 - dt * a11
    m12 = -dt * a12
    m21 = -dt * a21
    m22 = 1.0 - dt * a22
    rhs1 = lateral_velocity + dt * f1
    rhs2 = yaw_rate + dt * f2
    det = m11 * m22 - m12 * m21
    return (m22 * rhs1 - m12 * rhs2) / det, (m11 * rhs2 - m21 * rhs1) / det


def bank_angle_from_bias(lateral_acceleration_bias: float) -> float:
    """Bank angle [rad] whose gravity component equals the bias [m/s^2]."""
    ratio = lateral_acceleration_bias / GRAVITY
    # max(-1, min(1, ratio)) without the builtins (a tenth of their cost), NaN kept: a NaN
    # bias is no bank (NaN, never a finite 90 deg; the output encoder sends NaN as invalid)
    ratio = 1.0 if ratio > 1.0 else ratio
    return math.asin(-1.0 if ratio < -1.0 else ratio)


def build_estimate(
    *,
    vehicle: VehicleParameters,
    lateral_velocity: float,
    yaw_rate: float,
    road_wheel_angle: float,
    speed: float,
    front_cornering_stiffness: float,
    rear_cornering_stiffness: float,
    virtual_lateral_velocity: float,
    lateral_acceleration_bias: float,
    valid: bool,
    trust: tuple[float, float, float, float] = (math.nan, math.nan, math.nan, math.nan),
) -> Estimate:
    """Derive the slip angles from a state and package an :class:`Estimate`.

    The state: lateral velocity [m/s], yaw rate [rad/s], road wheel angle [rad] and speed
    [m/s]; the stiffnesses [N/rad], the virtual lateral velocity [m/s] and the bias [m/s^2]
    are reported as given, the bank angle [rad] derived from the bias. atan2 keeps every
    angle finite at standstill and when reversing; those cases are flagged invalid by the
    caller. ``trust`` is (rear_slip_angle_bound [rad], body_slip_angle_bound [rad],
    road_friction [-], friction_utilization [-]), NaN where not computed. Keyword-only
    (ten floats in a row are easily swapped); raises TypeError unless :class:`Estimate`
    has exactly the fifteen fields filled here.
    """
    # bank_angle_from_bias inline (a call less: the hot path)
    ratio = lateral_acceleration_bias / GRAVITY
    ratio = 1.0 if ratio > 1.0 else ratio  # (NaN kept: a NaN bank angle, as above)
    # in field order; _make checks the count (a field added to Estimate raises here rather
    # than shift the values; one moved: tests/test_build_estimate.py). Keywords would cost
    # the named tuple's __new__ more per tick (the hot path; docs/decisions/0004,
    # 'hot-path inlining')
    return Estimate._make((
        lateral_velocity,
        yaw_rate,
        _atan2(lateral_velocity, speed),  # body_slip_angle
        _atan2(lateral_velocity - vehicle.cg_to_rear_axle * yaw_rate, speed),  # rear_slip_angle
        road_wheel_angle
        - _atan2(lateral_velocity + vehicle.cg_to_front_axle * yaw_rate, speed),  # front_slip_angle
        front_cornering_stiffness,
        rear_cornering_stiffness,
        virtual_lateral_velocity,
        lateral_acceleration_bias,
        _asin(-1.0 if ratio < -1.0 else ratio),  # bank_angle
        valid,
        trust[0],  # rear_slip_angle_bound
        trust[1],  # body_slip_angle_bound
        trust[2],  # road_friction
        trust[3],  # friction_utilization
    ))


def brush_secant(linear_stiffness: float, friction_force: float, slip_angle: float) -> float:
    """Brush (Fiala) axle curve's secant stiffness F / alpha [N/rad].

    ``linear_stiffness`` C [N/rad], ``friction_force`` mu Fz [N], ``slip_angle`` [rad]: C at
    small slip, mu Fz / |alpha| beyond the full-sliding slip 3 mu Fz / C.
    """
    magnitude = slip_angle if slip_angle >= 0.0 else -slip_angle
    x = linear_stiffness * magnitude / (3.0 * friction_force)
    if x >= 1.0:
        return friction_force / magnitude
    return linear_stiffness * (1.0 - x + x * x / 3.0)


def brush_gradients(
    linear_stiffness: float, friction_force: float, slip_angle: float
) -> tuple[float, float]:
    """The brush curve's (dF/d(mu) / Fz [-], dF/dC [rad]), with the sign of alpha.

    Arguments as :func:`brush_secant`'s; beyond full sliding (0 over C, +-1 over mu).
    """
    magnitude = slip_angle if slip_angle >= 0.0 else -slip_angle
    x = linear_stiffness * magnitude / (3.0 * friction_force)
    sign = 1.0 if slip_angle >= 0.0 else -1.0
    if x >= 1.0:
        return sign, 0.0
    w = 1.0 - x
    ww = w * w
    return sign * (1.0 - ww * w - 3.0 * x * ww), ww * slip_angle
