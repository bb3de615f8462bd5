"""The tick: what the daemon's loop and the offline replay both run (pure, no bus, no clock).

``receive()`` feeds frames into the decoder's cache; ``tick(now)`` steps the
estimator with the real elapsed time and returns the output frames that are
due. A stale or failing input role keeps the output frames coming, flagged
invalid with the last values held. A role fails when its frames stop, fail a
check (DLC, CRC, counter, range) or when the sender's status signal says the
values are not usable: then ``inputs_fresh`` is False, the estimator is
stepped with NaN (it holds its values, invalid) and the frames carry
InputFault = 1, EstimateValid = 0, ParametersValid = 0, SMO_Trust's values NotAvailable.
An input whose value sits on an end of its signal's range (clipped by the sender: a
Hyundai's a_y at 10.23 m/s^2) for ``CLIPPED_FRAMES`` frames in a row is lost the same
way while it stays there.

The inputs are also checked against each other (:mod:`smo_can.estimation.consistency`):
once the data say a role is mapped wrong (its sign, its gain, a stuck or swapped signal:
a minute of driving at most; before that, from the first half second of low-passed a_y and
u r no car makes: ``contradiction``), the
estimator goes on but every frame says InputFault = 1, EstimateValid = 0 until they agree
again; :attr:`TickProcessor.mapping_findings` names the role.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from smo_can.can.codec import OutputEncoder
from smo_can.can.config import CanConfig
from smo_can.can.decoder import InputDecoder
from smo_can.estimation.consistency import (
    CONTRADICTED_ROLES,
    Finding,
    MappingConsistency,
    findings,
)
from smo_can.estimation.records import Estimate, Estimator, SensorSample
from smo_can.estimation.roles import SENSOR_ROLES
from smo_can.estimation.vehicle import VehicleParameters

_NAN_SAMPLE = SensorSample(math.nan, math.nan, math.nan, math.nan, math.nan)


@dataclass(slots=True)
class TickOutput:
    """What one tick produced."""

    time: float
    """Tick time [s] on the frames' clock."""
    estimate: Estimate
    frames: list[tuple[int, bytes]]
    """Output frames due at this tick: (arbitration ID, data); SMO_Trust right after
    SMO_Estimate (a capture's decoder pairs them that way)."""
    input_fault: bool
    """True when an input role was stale or never received."""
    valid: bool
    """The EstimateValid bit (estimate valid, inputs OK, every output finite and in range)."""
    sample: SensorSample
    """The decoded inputs used (NaN where stale)."""


@dataclass
class TickCounters:
    """What the tick processor has seen."""

    ticks: int = 0
    estimator_steps: int = 0
    input_fault_ticks: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    frames_out: int = 0
    mapping_fault_ticks: int = 0
    """Ticks flagged invalid because the inputs contradict each other (a mapping found wrong)."""
    clipped: dict[str, int] = field(default_factory=dict)
    """Per input role: ticks it was lost for sitting on an end of its signal's range (clipped
    by the sender) from its ``CLIPPED_FRAMES``-th frame there on
    (:meth:`~smo_can.can.decoder.InputDecoder.clipped`), each an input-fault tick."""


class TickProcessor:
    """Decoder + estimator + encoder, advanced by ``receive`` and ``tick``."""

    def __init__(
        self, config: CanConfig, estimator: Estimator, *, rate: float, minimum_speed: float,
        encode_frames: bool = True,
    ) -> None:
        if not rate > 0.0:
            raise ValueError(f"loop rate must be positive, got {rate} Hz")
        self.config = config
        self.estimator = estimator
        self.period = 1.0 / rate
        self.minimum_speed = minimum_speed
        self.decoder = InputDecoder(config)
        self.encoder = OutputEncoder(config)
        vehicle = getattr(estimator, "vehicle", None)
        self.consistency = (MappingConsistency(vehicle) if isinstance(vehicle, VehicleParameters)
                            else None)
        """The inputs checked against each other (None: an estimator without a vehicle)."""
        self._watch = getattr(estimator, "sensor_watch", None)
        """The estimator's stuck-input watch (None: it has none)."""
        self.mapping_findings: list[Finding] = []
        """What the data say is mapped wrong now (empty: nothing)."""
        self.mapping_revision = 0
        """Counts the changes of :attr:`mapping_findings` (for a caller's events)."""
        self._judge_every = max(1, round(rate))
        self._until_judged = self._judge_every
        self.encode_frames = encode_frames
        """False: the ticks decide validity but encode no output frame (a replay that writes
        no frames: the encoding is a third of its time)."""
        self.counters = TickCounters()
        self._last_tick: float | None = None
        self._next_estimate = -math.inf
        self._next_parameters = -math.inf
        self._next_trust = -math.inf

    def receive(
        self, arbitration_id: int, data: bytes | bytearray, timestamp: float,
        *, is_error_frame: bool = False, is_remote_frame: bool = False,
        is_extended_id: bool = False, is_fd: bool = False,
    ) -> bool:
        """One received frame; True when it updated the input cache (a CAN FD frame only on a
        message the DBC has as FD: else rejected, counted ``fd``)."""
        if is_error_frame:
            self.counters.error_frames += 1
            return False
        if is_remote_frame:
            self.counters.remote_frames += 1
            return False
        return self.decoder.decode(arbitration_id, data, timestamp, is_extended_id, is_fd)

    def bridge(self) -> None:
        """After a discontinuity of the frames' clock: forget the inputs (every role must be
        received again) and restart the step clock; the estimator holds its state, as after
        a silence."""
        self.decoder.reset()
        self._last_tick = None

    def _due(self, now: float, next_due: float, period: float) -> tuple[bool, float]:
        half_tick = 0.5 * self.period
        if now + half_tick < next_due:
            return False, next_due
        # on time: keep the grid; after a gap: restart from now (never a burst)
        return True, next_due + period if now - next_due < period else now + period

    def tick(self, now: float) -> TickOutput:
        """Run one tick at time ``now`` [s] (the frames' clock)."""
        counters = self.counters
        counters.ticks += 1
        previous_tick = self._last_tick
        self._last_tick = now
        decoder = self.decoder
        fresh = decoder.inputs_fresh(now)
        sample = decoder.sample() if fresh else _NAN_SAMPLE
        clipped = decoder.clipped()
        # every tick steps the estimator, with this tick's time (it counts the time it held)
        dt = self.period if previous_tick is None else now - previous_tick
        if clipped and fresh:  # an input on its range's end reads less than the car does:
            # lost, as a stale one (the estimator holds, or with the steering alone propagates v)
            estimate = self.estimator.step(self._without(sample, clipped), dt)
            input_fault = True
            counters.input_fault_ticks += 1
        elif fresh:  # every input received within its staleness limit, so finite
            estimate = self.estimator.step(sample, dt)
            counters.estimator_steps += 1
            watch = self._watch
            input_fault = watch is not None and watch.stuck is not None
            if input_fault:  # a sensor frozen behind fresh frames (counted by the watch)
                counters.input_fault_ticks += 1
            consistency = self.consistency
            if consistency is not None:
                seen = consistency.update(sample, dt, decoder.rear_wheels())
                self._until_judged -= 1
                if self._until_judged <= 0 or seen:
                    self._judge_mapping()
                if self.mapping_findings:  # the inputs contradict each other: not valid
                    if not input_fault:
                        counters.input_fault_ticks += 1
                    input_fault = True
                    counters.mapping_fault_ticks += 1
        else:  # the fresh inputs, NaN for the stale (and the clipped): with the steering angle
            # alone lost the estimator propagates v (degraded, invalid), else it holds
            if self.consistency is not None:
                self.consistency.interrupt()
            fresh_inputs = decoder.fresh_sample(now)
            estimate = self.estimator.step(
                self._without(fresh_inputs, clipped) if clipped else fresh_inputs, dt)
            input_fault = True
            counters.input_fault_ticks += 1
        frames: list[tuple[int, bytes]] = []
        encoder = self.encoder
        valid = estimate.valid and not input_fault and encoder.estimate_ok(estimate)
        if not self.encode_frames:
            return TickOutput(now, estimate, frames, input_fault, valid, sample)
        speed = sample.vehicle_speed
        below = math.isfinite(speed) and speed < self.minimum_speed
        due, self._next_estimate = self._due(now, self._next_estimate, encoder.estimate_period)
        if due:
            frames.append(encoder.estimate_frame(estimate, input_fault, below, valid))
        if encoder.has_trust:
            due, self._next_trust = self._due(now, self._next_trust, encoder.trust_period)
            if due:
                frames.append(encoder.trust_frame(estimate, valid))  # right after SMO_Estimate
        due, self._next_parameters = self._due(now, self._next_parameters,
                                               encoder.parameters_period)
        if due:
            frames.append(encoder.parameters_frame(estimate, valid))
        counters.frames_out += len(frames)
        return TickOutput(now, estimate, frames, input_fault, valid, sample)

    def _without(self, sample: SensorSample, positions: list[int]) -> SensorSample:
        """``sample`` with NaN at ``positions`` (in SENSOR_ROLES order), each counted as
        clipped where it was a value (a stale input, NaN already, is lost for that)."""
        values = [sample.steering_wheel_angle, sample.yaw_rate, sample.lateral_acceleration,
                  sample.longitudinal_acceleration, sample.vehicle_speed]
        clipped = self.counters.clipped
        for position in positions:
            if not math.isnan(values[position]):
                role = SENSOR_ROLES[position]
                clipped[role] = clipped.get(role, 0) + 1
            values[position] = math.nan
        return SensorSample(*values)

    def _judge_mapping(self) -> None:
        """Once a second: what the pairs of inputs say of the mapping now."""
        self._until_judged = self._judge_every
        consistency = self.consistency
        checks = consistency.checks()  # type: ignore[union-attr]
        found = findings(checks)
        contradiction = consistency.confirm(checks)  # type: ignore[union-attr]
        if contradiction is not None and not found:  # before the pairs can judge
            found = [Finding(CONTRADICTED_ROLES, "contradiction", 1.0, contradiction)]
        if [(f.role, f.kind) for f in found] != [(f.role, f.kind)
                                                   for f in self.mapping_findings]:
            self.mapping_revision += 1  # another verdict (not just new numbers behind it)
        self.mapping_findings = found

    def final_frames(self) -> list[tuple[int, bytes]]:
        """The frames to send when stopping: the last values flagged invalid."""
        estimate = self.estimator.step(_NAN_SAMPLE, self.period)
        encoder = self.encoder
        return [
            encoder.estimate_frame(estimate, True, False),
            *([encoder.trust_frame(estimate, False)] if encoder.has_trust else []),
            encoder.parameters_frame(estimate, False),
        ]
