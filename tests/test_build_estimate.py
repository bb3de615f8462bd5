"""build_estimate: every value in its named Estimate field, keywords only, and a change of
Estimate's fields caught rather than shifting the values."""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any

import pytest

from smo_can.estimation import bicycle
from smo_can.estimation.bicycle import build_estimate
from smo_can.estimation.records import Estimate
from smo_can.estimation.vehicle import GRAVITY
from smo_can.io.vehicle_toml import load_default_vehicle_config

VEHICLE = load_default_vehicle_config().vehicle
VALUES: dict[str, Any] = {
    "lateral_velocity": 0.3, "yaw_rate": 0.2, "road_wheel_angle": 0.05, "speed": 20.0,
    "front_cornering_stiffness": 9e4, "rear_cornering_stiffness": 1.2e5,
    "virtual_lateral_velocity": 0.35, "lateral_acceleration_bias": 0.4, "valid": True,
    "trust": (0.01, 0.02, 0.9, 0.3),
}


def test_each_value_lands_in_its_named_field() -> None:
    estimate = build_estimate(vehicle=VEHICLE, **VALUES)
    v, r, u = 0.3, 0.2, 20.0
    assert estimate == Estimate(
        lateral_velocity=v, yaw_rate=r, body_slip_angle=math.atan2(v, u),
        rear_slip_angle=math.atan2(v - VEHICLE.cg_to_rear_axle * r, u),
        front_slip_angle=0.05 - math.atan2(v + VEHICLE.cg_to_front_axle * r, u),
        front_cornering_stiffness=9e4, rear_cornering_stiffness=1.2e5,
        virtual_lateral_velocity=0.35, lateral_acceleration_bias=0.4,
        bank_angle=math.asin(0.4 / GRAVITY), valid=True, rear_slip_angle_bound=0.01,
        body_slip_angle_bound=0.02, road_friction=0.9, friction_utilization=0.3)


def test_the_trust_outputs_default_to_nan() -> None:
    values = {k: v for k, v in VALUES.items() if k != "trust"}
    estimate = build_estimate(vehicle=VEHICLE, **values)
    assert all(math.isnan(x) for x in estimate[-4:])


def test_its_parameters_are_keyword_only() -> None:
    with pytest.raises(TypeError):
        build_estimate(VEHICLE, *VALUES.values())  # type: ignore[misc]


@pytest.mark.parametrize("missing", sorted(set(VALUES) - {"trust"}))
def test_a_missing_value_raises(missing: str) -> None:
    values = {k: v for k, v in VALUES.items() if k != missing}
    with pytest.raises(TypeError):
        build_estimate(vehicle=VEHICLE, **values)


def test_a_field_added_to_estimate_raises_rather_than_shifting_the_values(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # a field inserted in records.py's Estimate: the values would land one field late
    fields = list(Estimate._fields)
    fields.insert(2, "lateral_acceleration")
    monkeypatch.setattr(bicycle, "Estimate", namedtuple("Estimate", fields))
    with pytest.raises(TypeError):
        build_estimate(vehicle=VEHICLE, **VALUES)
