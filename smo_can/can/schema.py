"""The output frames' schema: SMO_Estimate and SMO_Parameters, their signals and units.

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
OUTPUT_MESSAGES = (ESTIMATE_MESSAGE, PARAMETERS_MESSAGE)

COUNTER_SIGNAL = "AliveCounter"
"""The alive counter of both output frames (4 bits, +1 per frame)."""
CRC_SIGNAL = "Checksum"
"""CRC-8 SAE J1850 over data ID + payload of both output frames (:mod:`smo_can.can.e2e`)."""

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
