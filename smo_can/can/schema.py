"""The output frames' schema: SMO_Estimate, SMO_Parameters and SMO_Trust, their signals and units.

One place for the names the encoder (:class:`smo_can.can.codec.OutputEncoder`), the
configuration (:mod:`smo_can.can.config`), the capture decoder (log2csv --estimates,
:mod:`smo_can.can.drive_log`) and the demo's live line use. Each value signal carries the
:class:`~smo_can.estimation.records.Estimate` field it holds, the unit on the bus and the
factor from SI to that unit (the DBC, ``dbc/smo_can.dbc``, carries the same units).
"""

from __future__ import annotations

import math
from typing import NamedTuple

ESTIMATE_MESSAGE = "SMO_Estimate"
PARAMETERS_MESSAGE = "SMO_Parameters"
TRUST_MESSAGE = "SMO_Trust"
REQUIRED_OUTPUT_MESSAGES = (ESTIMATE_MESSAGE, PARAMETERS_MESSAGE)
"""Output messages every output DBC must have."""
OPTIONAL_OUTPUT_MESSAGES = (TRUST_MESSAGE,)
"""Output messages sent only when the output DBC has them (an output DBC written before
SMO_Trust existed still loads; the frame is then not sent)."""
OUTPUT_MESSAGES = (*REQUIRED_OUTPUT_MESSAGES, *OPTIONAL_OUTPUT_MESSAGES)

COUNTER_SIGNAL = "AliveCounter"
"""The alive counter of every output frame (4 bits, +1 per frame)."""
CRC_SIGNAL = "Checksum"
"""CRC-8 SAE J1850 over data ID + payload of every output frame (:mod:`smo_can.can.e2e`)."""

DEGREES = 180.0 / math.pi
"""Radians -> degrees: the angles go out in degrees."""
RADIANS = math.pi / 180.0
"""Degrees -> radians: the angles read back."""


class OutputSignal(NamedTuple):
    """A value signal of an output frame."""

    name: str
    """The DBC signal name."""
    quantity: str
    """The Estimate field it carries."""
    unit: str
    """Unit on the bus."""
    factor: float
    """bus value = SI value x factor."""
    to_si: float
    """SI value = bus value x to_si."""


LATERAL_VELOCITY = OutputSignal("LateralVelocity", "lateral_velocity", "m/s", 1.0, 1.0)
BODY_SLIP_ANGLE = OutputSignal("BodySlipAngle", "body_slip_angle", "deg", DEGREES, RADIANS)
REAR_SLIP_ANGLE = OutputSignal("RearSlipAngle", "rear_slip_angle", "deg", DEGREES, RADIANS)
ESTIMATE_SIGNALS = (LATERAL_VELOCITY, BODY_SLIP_ANGLE, REAR_SLIP_ANGLE)
"""SMO_Estimate's values, in this order."""

INPUT_FAULT = "InputFault"
BELOW_MINIMUM_SPEED = "BelowMinimumSpeed"
OUTPUT_CLAMPED = "OutputClamped"
ESTIMATE_VALID = "EstimateValid"
ESTIMATE_FLAGS = (INPUT_FAULT, BELOW_MINIMUM_SPEED, OUTPUT_CLAMPED, ESTIMATE_VALID)
"""SMO_Estimate's flags (0/1)."""

FRONT_CORNERING_STIFFNESS = OutputSignal(
    "FrontCorneringStiffness", "front_cornering_stiffness", "N/rad", 1.0, 1.0)
REAR_CORNERING_STIFFNESS = OutputSignal(
    "RearCorneringStiffness", "rear_cornering_stiffness", "N/rad", 1.0, 1.0)
LATERAL_ACCELERATION_BIAS = OutputSignal(
    "LateralAccelerationBias", "lateral_acceleration_bias", "m/s^2", 1.0, 1.0)
BANK_ANGLE = OutputSignal("BankAngle", "bank_angle", "deg", DEGREES, RADIANS)
PARAMETER_SIGNALS = (FRONT_CORNERING_STIFFNESS, REAR_CORNERING_STIFFNESS,
                     LATERAL_ACCELERATION_BIAS, BANK_ANGLE)
"""SMO_Parameters' values, in this order."""

PARAMETERS_VALID = "ParametersValid"
PARAMETER_FLAGS = (PARAMETERS_VALID,)
"""SMO_Parameters' flags (0/1)."""

REAR_SLIP_ANGLE_BOUND = OutputSignal(
    "RearSlipAngleBound", "rear_slip_angle_bound", "deg", DEGREES, RADIANS)
BODY_SLIP_ANGLE_BOUND = OutputSignal(
    "BodySlipAngleBound", "body_slip_angle_bound", "deg", DEGREES, RADIANS)
ROAD_FRICTION = OutputSignal("RoadFriction", "road_friction", "", 1.0, 1.0)
FRICTION_UTILIZATION = OutputSignal("FrictionUtilization", "friction_utilization", "", 1.0, 1.0)
TRUST_SIGNALS = (REAR_SLIP_ANGLE_BOUND, BODY_SLIP_ANGLE_BOUND, ROAD_FRICTION,
                 FRICTION_UTILIZATION)
"""SMO_Trust's values, in this order; each has a NotAvailable raw value (a VAL_ entry) that
stands for NaN (not computed, not identifiable, or the estimate not valid)."""
TRUST_BOUNDS = (REAR_SLIP_ANGLE_BOUND, BODY_SLIP_ANGLE_BOUND)
"""Of SMO_Trust's values, the bounds: rounded up to the signal's resolution, a bound beyond
the range sent at the range's top (never reported smaller than it is)."""

OUTPUT_SIGNAL_NAMES = {
    ESTIMATE_MESSAGE: (*(s.name for s in ESTIMATE_SIGNALS), *ESTIMATE_FLAGS),
    PARAMETERS_MESSAGE: (*(s.name for s in PARAMETER_SIGNALS), *PARAMETER_FLAGS),
    TRUST_MESSAGE: tuple(s.name for s in TRUST_SIGNALS),
}
"""The signals each output message must have besides its counter and CRC."""
