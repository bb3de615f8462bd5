"""The estimator's roles and their SI units: what it reads, what a reference measures, what
it estimates.

One list for every edge: the logged-drive CSV's columns (:mod:`smo_can.io.drive_csv`), the
CAN configuration's roles (:mod:`smo_can.can.config`) and the estimate trace and CSV
(:mod:`smo_can.io.estimate_csv`) all take their names and units from here.
"""

from __future__ import annotations

SENSOR_ROLES = (
    "steering_wheel_angle",
    "yaw_rate",
    "lateral_acceleration",
    "longitudinal_acceleration",
    "vehicle_speed",
)
"""Roles the estimator needs, in :class:`~smo_can.estimation.records.SensorSample` order."""

WHEEL_ROLES = (
    "wheel_speed_front_left",
    "wheel_speed_front_right",
    "wheel_speed_rear_left",
    "wheel_speed_rear_right",
)
"""Alternative to vehicle_speed on CAN: the rear two are required, the fronts are optional."""

REFERENCE_ROLES = ("lateral_velocity", "body_slip_angle", "rear_slip_angle", "bank_angle")
"""What a reference sensor (an optical sensor, the simulator's truth) measures."""

ESTIMATE_ROLES = (
    "lateral_velocity",
    "body_slip_angle",
    "rear_slip_angle",
    "front_slip_angle",
    "front_cornering_stiffness",
    "rear_cornering_stiffness",
    "virtual_lateral_velocity",
    "lateral_acceleration_bias",
    "bank_angle",
    "rear_slip_angle_bound",
    "body_slip_angle_bound",
    "road_friction",
    "friction_utilization",
)
"""The estimator's outputs, as fields of :class:`~smo_can.estimation.records.Estimate`."""

ROLE_UNITS = {
    "steering_wheel_angle": "rad",
    "yaw_rate": "rad/s",
    "lateral_acceleration": "m/s^2",
    "longitudinal_acceleration": "m/s^2",
    "vehicle_speed": "m/s",
    "lateral_velocity": "m/s",
    "body_slip_angle": "rad",
    "rear_slip_angle": "rad",
    "bank_angle": "rad",
    **{role: "m/s" for role in WHEEL_ROLES},
}
"""SI unit of each sensor, wheel and reference role."""

ESTIMATE_UNITS = {
    "lateral_velocity": "m/s",
    "body_slip_angle": "rad",
    "rear_slip_angle": "rad",
    "front_slip_angle": "rad",
    "front_cornering_stiffness": "N/rad",
    "rear_cornering_stiffness": "N/rad",
    "virtual_lateral_velocity": "m/s",
    "lateral_acceleration_bias": "m/s^2",
    "bank_angle": "rad",
    "rear_slip_angle_bound": "rad",
    "body_slip_angle_bound": "rad",
    "road_friction": "-",
    "friction_utilization": "-",
}
"""SI unit of each estimated quantity."""
