"""Vehicle parameters and estimator tuning, validated from a parsed TOML document.

A vehicle needs only its ``[vehicle]`` table. The tuning defaults are fixed values, the
same for every car (chosen on the simulator's drives: docs/observer.md, "Defaults"); the
observer scales its gains by the vehicle's nominal stiffness, mass and inertia, so one set
serves any car.
Optional tables: ``[stiffness_bounds]``, ``[observer]`` and ``[bank_estimator]``.
All values are SI: kg, m, kg m^2, N/rad, s, rad.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from smo_can.errors import ConfigError, toml_literal

LOGGER = logging.getLogger(__name__)

GRAVITY = 9.80665
"""Standard gravity [m/s^2]."""
MINIMUM_LEARNING_TIME = 0.01
"""Shortest learning time constant [s] a TOML may give (0 turns a learner off): one observer
step; shorter ones only overflow the learner's rate."""


def _spec(unit: str, doc: str, *, limits: tuple[float, float] | None = None,
          positive: bool = True, signed: bool = False) -> dict[str, Any]:
    """A field's metadata: its unit, what it is, its sign rule and its physical range
    ``limits`` (min, max) in that unit, refused outside at load (a mass of 1e300 kg or a
    steering ratio of 1e-300 is a typo or an attack, never a car); None for a switch."""
    return {"unit": unit, "doc": doc, "limits": limits, "positive": positive and not signed,
            "signed": signed}


def physical_range(cls: type, name: str) -> tuple[float, float]:
    """The physical range (min, max) of numeric field ``name`` of tuning record ``cls``."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    limits: tuple[float, float] | None = fields[name].metadata["limits"]
    if limits is None:
        raise KeyError(f"{cls.__name__}.{name} has no physical range (not a number)")
    return limits


@dataclass(frozen=True, slots=True)
class VehicleParameters:
    """The bicycle-model parameters of one vehicle (the ``[vehicle]`` table)."""

    mass: float = field(metadata=_spec("kg", "vehicle mass", limits=(100.0, 1e5)))
    yaw_inertia: float = field(metadata=_spec("kg m^2", "yaw moment of inertia", limits=(10.0, 1e7)))
    cg_to_front_axle: float = field(metadata=_spec("m", "distance from CG to front axle", limits=(0.1, 10.0)))
    cg_to_rear_axle: float = field(metadata=_spec("m", "distance from CG to rear axle", limits=(0.1, 10.0)))
    steering_ratio: float = field(metadata=_spec("-", "steering wheel to road wheel ratio",
        limits=(1.0, 50.0)))
    front_cornering_stiffness: float = field(
        metadata=_spec("N/rad", "nominal front axle cornering stiffness", limits=(1000.0, 5e6))
    )
    rear_cornering_stiffness: float = field(
        metadata=_spec("N/rad", "nominal rear axle cornering stiffness", limits=(1000.0, 5e6))
    )
    roll_gradient: float = field(
        default=0.0,
        metadata=_spec(
            "rad/(m/s^2)",
            "body roll per lateral acceleration (4 deg/g = 0.00712); the body-mounted "
            "accelerometer's g sin(roll) pick-up is taken out of a_y (0: none)",
            positive=False, limits=(0.0, 0.02)),
    )
    accelerometer_x: float = field(
        default=0.0,
        metadata=_spec(
            "m",
            "accelerometer position ahead of the CG (negative: behind); the x r_dot it "
            "reads on top of the CG's a_y is taken out (0: at the CG)",
            signed=True, limits=(-5.0, 5.0)),
    )

    @property
    def roll_pickup(self) -> float:
        """Accelerometer gain error from body roll, g * roll_gradient [-]: a_y_m = (1 + k) a_y."""
        return GRAVITY * self.roll_gradient

    @property
    def wheelbase(self) -> float:
        """Wheelbase [m]."""
        return self.cg_to_front_axle + self.cg_to_rear_axle

    @property
    def understeer_gradient(self) -> float:
        """Linear understeer gradient K_us [rad/(m/s^2)] at nominal stiffness."""
        return (self.mass / self.wheelbase) * (
            self.cg_to_rear_axle / self.front_cornering_stiffness
            - self.cg_to_front_axle / self.rear_cornering_stiffness
        )

    def steady_state_yaw_rate(self, road_wheel_angle: float, speed: float) -> float:
        """Linear steady-state yaw rate [rad/s] for a road wheel angle [rad] at speed [m/s]."""
        return steady_state_yaw_rate(self.wheelbase, self.understeer_gradient, road_wheel_angle,
                                     speed)


def steady_state_yaw_rate(
    wheelbase: float, understeer_gradient: float, road_wheel_angle: float, speed: float
) -> float:
    """Linear steady-state yaw rate [rad/s] of a car with ``wheelbase`` [m] and
    ``understeer_gradient`` [rad/(m/s^2)] for a road wheel angle [rad] at speed [m/s] (the
    hot paths keep the two constants instead of recomputing them from the parameters)."""
    denominator = wheelbase + understeer_gradient * speed * speed
    if denominator < 0.2 * wheelbase:  # beyond the critical speed of an oversteerer
        denominator = 0.2 * wheelbase
    return speed * road_wheel_angle / denominator


@dataclass(frozen=True, slots=True)
class StiffnessBounds:
    """Projection boxes of the adapted stiffnesses, as fractions of the nominal values.

    With saturating tires (the default) the secant stiffness follows from the tire
    curve and only the linear-range stiffness is adapted, within
    ``[linear_min_fraction, max_fraction]``. With ``saturating_tires = false`` (the
    paper's two free secant stiffnesses) the box is ``[min_fraction, max_fraction]``:
    ``min_fraction`` must admit the secant stiffness of a saturated axle on snow or
    ice (around 0.1 of nominal).
    """

    min_fraction: float = field(
        default=0.03, metadata=_spec("-", "lower bound of a free secant stiffness (paper mode)",
            limits=(0.001, 10.0))
    )
    max_fraction: float = field(
        default=1.5, metadata=_spec("-", "upper bound as a fraction of nominal stiffness",
            limits=(0.001, 10.0))
    )
    linear_min_fraction: float = field(
        default=0.6, metadata=_spec("-", "lower bound of the learned linear-range stiffness",
            limits=(0.01, 10.0))
    )


@dataclass(frozen=True, slots=True)
class ObserverTuning:
    """Tuning of the sliding-mode observer (the ``[observer]`` table).

    Gains are dimensionless or in 1/s and are scaled internally by the
    vehicle's nominal stiffness, mass and inertia, so one set serves any car.
    """

    virtual_measurement_bandwidth: float = field(
        default=2.0, metadata=_spec("1/s", "lambda of the virtual measurement filter", limits=(0.01, 100.0))
    )
    saturating_tires: bool = field(
        default=True,
        metadata=_spec("-", "true: a brush tire per axle with an adapted friction coefficient and "
                            "a slowly learned linear-range stiffness; false: the paper's two free "
                            "secant stiffnesses"),
    )
    adaptation_rate: float = field(
        default=6.0,
        metadata=_spec("1/s", "normalized adaptation rate gamma of the free secant stiffnesses "
                              "(saturating_tires = false)", limits=(1e-4, 1000.0)),
    )
    friction_adaptation_rate: float = field(
        default=60.0, metadata=_spec("1/s", "normalized adaptation rate of the axle friction",
            limits=(1e-6, 1e4))
    )
    linear_stiffness_adaptation_rate: float = field(
        default=1.5,
        metadata=_spec("1/s", "normalized adaptation rate of the linear-range stiffness factor",
            limits=(1e-6, 1000.0)),
    )
    initial_friction: float = field(
        default=0.6,
        metadata=_spec("-", "axle friction coefficient at start and after a reset (the road is "
                            "not known yet: between snow and dry asphalt; a dry road's forces "
                            "lift it through the friction floor)", limits=(0.01, 3.0)),
    )
    dry_road_friction: float = field(
        default=1.0,
        metadata=_spec("-", "a dry road's friction coefficient: what friction_utilization is "
                            "measured against while no friction is identified", limits=(0.01, 3.0)),
    )
    minimum_friction: float = field(
        default=0.05, metadata=_spec("-", "lower bound of the axle friction coefficient", limits=(0.01, 3.0))
    )
    maximum_friction: float = field(
        default=1.6, metadata=_spec("-", "upper bound of the axle friction coefficient (keep "
                                         "1.6 on race tires too: docs/observer.md, Projection)",
                                    limits=(0.01, 3.0))
    )
    friction_floor_margin: float = field(
        default=0.9,
        metadata=_spec("-", "the friction is kept above this share of the measured axle "
                            "force / axle load (0: no floor)", positive=False, limits=(0.0, 1.0)),
    )
    linear_friction_margin: float = field(
        default=1.6,
        metadata=_spec("-", "without yaw-rate evidence of saturation, an axle carrying a "
                            "force coefficient of linear_margin_full_force or more keeps its "
                            "friction above this multiple of it (a dry tire in linear "
                            "handling is far from its limit); at most friction_floor_margin: "
                            "only that",
                       positive=False, limits=(0.0, 5.0)),
    )
    linear_margin_onset_force: float = field(
        default=0.4,
        metadata=_spec("-", "measured axle force / axle load below which "
                            "linear_friction_margin does not apply (low-mu roads); also where "
                            "the trust bound stops widening on a friction the road has not "
                            "shown", limits=(0.01, 3.0)),
    )
    linear_margin_full_force: float = field(
        default=0.6,
        metadata=_spec("-", "measured axle force / axle load from which "
                            "linear_friction_margin applies in full", limits=(0.01, 3.0)),
    )
    linear_stiffness_dead_zone: float = field(
        default=0.1,
        metadata=_spec("m/s", "virtual measurement error |z| below which the linear-range "
                            "stiffness does not adapt while an axle carries a dry road's force "
                            "(ramped in like linear_friction_margin); a steady offset (an "
                            "accelerometer gain or bias error) settles z at error / lambda, a "
                            "wrong stiffness shows as a larger transient (0: off)",
                       positive=False, limits=(0.0, 5.0)),
    )
    linear_stiffness_grip_exponent: float = field(
        default=3.0,
        metadata=_spec("-", "the linear-range stiffness adapts at (1 - |F| / (mu Fz))^this of "
                            "its rate, with |F| the measured axle force and mu the adapted "
                            "friction: near the limit the force is set by mu, and k, confounded "
                            "with it, walks on any offset (0: off)", positive=False, limits=(0.0, 10.0)),
    )
    axle_force_time: float = field(
        default=0.1, metadata=_spec("s", "low-pass time constant of the measured axle forces",
            limits=(0.001, 10.0))
    )
    excitation_acceleration: float = field(
        default=0.5,
        metadata=_spec("m/s^2", "|a_y - u r - bias| (low-passed) at which adaptation runs at "
                                "full rate (0: always full rate)", positive=False, limits=(0.0, 50.0)),
    )
    excitation_yaw_acceleration: float = field(
        default=0.1,
        metadata=_spec("rad/s^2", "|d r_m / dt| (low-passed) at which adaptation runs at full "
                                  "rate; the friction, in linear handling below a dry road's "
                                  "force, on this excitation only (0: no yaw excitation and "
                                  "no such gate)", positive=False, limits=(0.0, 20.0)),
    )
    linear_handling_rate_share: float = field(
        default=0.7,
        metadata=_spec("-", "share of the adaptation rates while the yaw rate follows the linear "
                            "model (no evidence of saturation)", positive=False, limits=(0.0, 1.0)),
    )
    residual_bias_time: float = field(
        default=5.0,
        metadata=_spec("s", "time constant of the residual bias learned from the virtual "
                            "measurement while the car handles linearly (0: off)", positive=False,
            limits=(0.0, 1e4)),
    )
    dry_residual_bias_time: float = field(
        default=1.0,
        metadata=_spec("s", "time constant of the residual bias while the road has shown a dry "
                            "road's force (the larger axle force coefficient ramped in from "
                            "linear_margin_onset_force to linear_margin_full_force, forgotten "
                            "with a 3 s time constant) and both axles use little of their "
                            "adapted friction (full below 0.3, none from 0.6); 1 / time is "
                            "blended by both from 1 / residual_bias_time: the model is trusted "
                            "most there (0: residual_bias_time everywhere; no effect with "
                            "residual_bias_time = 0 or saturating_tires = false)",
                       positive=False, limits=(0.0, 1e4)),
    )
    accelerometer_gain_time: float = field(
        default=20.0,
        metadata=_spec("s", "time constant of the lateral accelerometer's gain error learned "
                            "like the residual bias (at 5 m/s^2; 0: off)", positive=False, limits=(0.0, 1e4)),
    )
    accelerometer_gain_limit: float = field(
        default=0.1, metadata=_spec("-", "largest learned accelerometer gain error magnitude",
            limits=(1e-4, 0.5))
    )
    excitation_time: float = field(
        default=0.2, metadata=_spec("s", "low-pass time constant of the excitation signals",
            limits=(0.001, 10.0))
    )
    yaw_rate_weight: float = field(
        default=1.0,
        metadata=_spec("-", "weight of the yaw rate error against the virtual error", positive=False,
            limits=(0.0, 100.0)),
    )
    yaw_rate_gain: float = field(
        default=40.0, metadata=_spec("1/s", "observer gain l2 on the yaw rate error", limits=(0.1, 1e4))
    )
    adaptation_slip_dead_zone: float = field(
        default=0.01,
        metadata=_spec("rad", "slip angle below which adaptation fades out (smooth dead zone)",
                       positive=False, limits=(0.0, 0.5)),
    )
    bias_in_model: float = field(
        default=1.0,
        metadata=_spec("-", "share of the estimated bias treated as road bank in the model",
                       positive=False, limits=(0.0, 1.0)),
    )
    boundary_layer: float = field(
        default=0.03,
        metadata=_spec(
            "m/s", "boundary layer of sat() in place of sign(); 0 selects sign()", positive=False,
            limits=(0.0, 10.0)),
    )
    minimum_speed: float = field(
        default=4.0, metadata=_spec("m/s", "speed below which adaptation is frozen", limits=(0.5, 50.0))
    )
    low_speed_decay_time: float = field(
        default=0.5, metadata=_spec("s", "time constant of the state decay below minimum speed",
            limits=(0.01, 100.0))
    )
    standstill_yaw_rate_offset_limit: float = field(
        default=0.05,
        metadata=_spec("rad/s", "largest yaw-rate sensor offset learned at standstill; 0 turns "
                       "the learning off", positive=False, limits=(0.0, 0.2)),
    )
    standstill_learning_time: float = field(
        default=2.0,
        metadata=_spec("s", "time constant of the yaw-rate offset learned at standstill",
            limits=(0.3, 1000.0)),
    )


@dataclass(frozen=True, slots=True)
class BankEstimatorTuning:
    """Tuning of the bank / lateral-acceleration bias estimator (``[bank_estimator]``)."""

    time_constant: float = field(
        default=0.3, metadata=_spec("s", "low-pass time constant while quasi-steady", limits=(0.01, 100.0))
    )
    averaging_time: float = field(
        default=2.0, metadata=_spec("s", "averaging time of the output while the bank is steady",
            limits=(0.01, 1000.0))
    )
    change_threshold: float = field(
        default=0.05, metadata=_spec("m/s^2", "fast-slow difference that means the bank changes",
            limits=(1e-4, 5.0))
    )
    cornering_acceleration: float = field(
        default=1.0,
        metadata=_spec("m/s^2", "u r at which learning is twice as slow as when driving straight",
            limits=(0.01, 50.0)),
    )
    yaw_rate_tolerance: float = field(
        default=0.02, metadata=_spec("rad/s", "allowed |r_m - r_ref| (plus 10% of |r_ref|)",
            limits=(1e-4, 1.0))
    )
    yaw_acceleration_limit: float = field(
        default=0.05, metadata=_spec("rad/s^2", "allowed |d r_m / dt| (filtered)", limits=(1e-4, 10.0))
    )
    steering_rate_limit: float = field(
        default=0.15, metadata=_spec("rad/s", "allowed |d swa / dt| of the steering wheel",
            limits=(1e-4, 20.0))
    )
    lateral_acceleration_limit: float = field(
        default=4.0, metadata=_spec("m/s^2", "allowed |a_y| for the linear region", limits=(0.1, 20.0))
    )
    maximum_bias: float = field(
        default=2.0, metadata=_spec("m/s^2", "clamp of the bias estimate (about 12 deg bank)",
            limits=(0.01, 10.0))
    )
    settle_time: float = field(
        default=0.1, metadata=_spec("s", "how long conditions must hold before and after a learned sample",
            limits=(0.001, 10.0))
    )


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """Everything an estimator needs: the vehicle and the (derived or given) tuning."""

    vehicle: VehicleParameters
    name: str = "vehicle"
    stiffness_bounds: StiffnessBounds = StiffnessBounds()
    observer: ObserverTuning = ObserverTuning()
    bank_estimator: BankEstimatorTuning = BankEstimatorTuning()


_T = TypeVar("_T")


def _parse_table(cls: type[_T], table: object, table_name: str, source: str) -> _T:
    """Build dataclass ``cls`` from a TOML table, naming any bad key and its unit."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: [{table_name}] must be a table, got {type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: [{table_name}] unknown key(s) {', '.join(map(repr, unknown))}; "
            f"expected: {', '.join(fields)}"
        )
    values: dict[str, float | bool] = {}
    for name, f in fields.items():
        unit = f.metadata["unit"]
        doc = f.metadata["doc"]
        if name not in table:
            if f.default is dataclasses.MISSING:
                raise ConfigError(
                    f"{source}: [{table_name}] missing key '{name}' ({doc}, in {unit})"
                )
            continue
        raw = table[name]
        given = f"{source}: [{table_name}] {name} = {toml_literal(raw)}"
        if isinstance(f.default, bool):
            if not isinstance(raw, bool):
                raise ConfigError(
                    f"{given}: expected true or false ({doc})"
                )
            values[name] = raw
            continue
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(
                f"{given}: expected a number in {unit} ({doc})"
            )
        value = float(raw)
        if not math.isfinite(value):
            raise ConfigError(f"{given}: must be finite ({unit})")
        if f.metadata["positive"] and value <= 0.0:
            raise ConfigError(
                f"{given}: expected a positive number in {unit}"
            )
        if value < 0.0 and not f.metadata["signed"]:
            raise ConfigError(
                f"{given}: expected a non-negative number in {unit}"
            )
        limits = f.metadata["limits"]
        if limits is not None and not limits[0] <= value <= limits[1]:
            raise ConfigError(
                f"{given}: outside its physical range "
                f"{limits[0]:g} to {limits[1]:g} {unit} ({doc})"
            )
        values[name] = value
    return cls(**values)


_TABLES = ("vehicle", "stiffness_bounds", "observer", "bank_estimator")


def parse_vehicle_config(document: Mapping[str, Any], source: str = "<config>") -> VehicleConfig:
    """Validate a parsed TOML document into a :class:`VehicleConfig`."""
    if "vehicle" not in document:
        raise ConfigError(f"{source}: missing table [vehicle] (mass, yaw_inertia, ...)")
    unknown = sorted(set(document) - set(_TABLES) - {"name"})
    if unknown:  # other tools' data beside ours (e.g. [tires]) is not an error
        LOGGER.warning("%s: ignoring unknown table(s) %s (smo-can reads %s)", source,
                       ", ".join(map(repr, unknown)), ", ".join(_TABLES))
    vehicle_table = dict(document["vehicle"]) if isinstance(document["vehicle"], Mapping) else None
    if vehicle_table is None:
        raise ConfigError(f"{source}: [vehicle] must be a table")
    name = vehicle_table.pop("name", document.get("name", "vehicle"))
    if not isinstance(name, str) or not name.isprintable() or len(name) > 200:
        # (a control character in it split replay's summary line and the daemon's log)
        raise ConfigError(f"{source}: [vehicle] name = {toml_literal(name)}: expected a string "
                          "of printable characters, at most 200")
    # A vehicle file written by another tool may describe more of the car (track,
    # CG height, ...): extra keys are ignored with a warning, the observer's are checked.
    fields = dataclasses.fields(VehicleParameters)
    known = [f.name for f in fields]
    extra = sorted(set(vehicle_table) - set(known))
    missing = [f.name for f in fields
               if f.name not in vehicle_table and f.default is dataclasses.MISSING]
    if extra and missing:  # else _parse_table names a missing key; here both, side by side
        raise ConfigError(
            f"{source}: [vehicle] missing key(s) {', '.join(map(repr, missing))}; unknown "
            f"key(s) {', '.join(map(repr, extra))} (a misspelling?); expected: {', '.join(known)}"
        )
    if extra:
        LOGGER.warning("%s: [vehicle] ignoring key(s) the observer does not use: %s", source,
                       ", ".join(map(repr, extra)))
    vehicle = _parse_table(VehicleParameters, {k: v for k, v in vehicle_table.items() if k in known},
                           "vehicle", source)
    bounds = _parse_table(StiffnessBounds, document.get("stiffness_bounds", {}),
                          "stiffness_bounds", source)
    if not (bounds.min_fraction < 1.0 < bounds.max_fraction
            and bounds.linear_min_fraction < 1.0):
        raise ConfigError(
            f"{source}: [stiffness_bounds] expected min_fraction < 1 < max_fraction and "
            f"linear_min_fraction < 1, got {bounds.min_fraction}, {bounds.max_fraction} and "
            f"{bounds.linear_min_fraction}"
        )
    observer = _parse_table(ObserverTuning, document.get("observer", {}), "observer", source)
    for key in ("initial_friction", "dry_road_friction"):  # frictions within the adapted box
        value = getattr(observer, key)
        if not observer.minimum_friction <= value <= observer.maximum_friction:
            default = ObserverTuning.__dataclass_fields__[key].default
            raise ConfigError(
                f"{source}: [observer] expected minimum_friction <= {key} <= "
                f"maximum_friction, got {observer.minimum_friction}, {value} "
                f"and {observer.maximum_friction} ({key} defaults to {default})"
            )
    for key in ("residual_bias_time", "dry_residual_bias_time", "accelerometer_gain_time"):
        value = getattr(observer, key)
        if 0.0 < value < MINIMUM_LEARNING_TIME:
            raise ConfigError(
                f"{source}: [observer] expected {key} = 0 (off) or at least "
                f"{MINIMUM_LEARNING_TIME} s, got {value}"
            )
    if not observer.linear_margin_onset_force < observer.linear_margin_full_force:
        raise ConfigError(
            f"{source}: [observer] expected linear_margin_onset_force < "
            f"linear_margin_full_force, got {observer.linear_margin_onset_force} and "
            f"{observer.linear_margin_full_force}"
        )
    bank = _parse_table(
        BankEstimatorTuning, document.get("bank_estimator", {}), "bank_estimator", source
    )
    return VehicleConfig(vehicle, name, bounds, observer, bank)
