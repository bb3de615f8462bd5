"""A yaw-rate offset that walks while driving, seen against steering and a_y on near-straights.

In steady state with linear tyres the bicycle model ties the yaw rate to the road wheel
angle and the *measured* lateral acceleration whatever the road's bank:

    delta = L r / u + K_us a_y_m   so   r_ref = (u / L) (delta - K_us a_y_m)

(on a bank the tyres carry the gravity's side share, the accelerometer reads it and the
driver steers it: both terms move together, so r_ref stays 0 on a banked straight). The
check follows the residual ``r - r_ref`` (``r_ref`` lagged by :data:`REFERENCE_LAG`, as
the car's yaw lags its steering) on near-straight samples, a slow weave's too: a fast
low-pass of it against a baseline learned slowly over the drive (a steering-angle offset,
the understeer's error and a constant yaw offset sit in the baseline). A yaw-rate offset
that walks (a gyro warming up, a sensor failing) moves the fast filter away from the
baseline; beyond :data:`LIMIT` the yaw rate is drifting. The fault ends when the residual
is back within half the limit (a standstill that learns the new offset repairs it).

Where it cannot see: a drive without near-straights (a J-turn on snow, a steady circle)
never qualifies, and a walk slower than the baseline's time constant is followed by it
(docs/decisions/0001-yaw-rate-drift-on-near-straights.md). Pure numerics: samples
in, a verdict out.
"""

from __future__ import annotations

import math

from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.state import YawDriftState

MINIMUM_SPEED = 10.0
"""[m/s] below which no sample qualifies (the offset's share of v_dot, u times it, is small
there, and a_y / u noisy)."""
STEERING_RATE_LIMIT = 0.5
"""[rad/s] of the steering wheel (29 deg/s), low-passed: above it the yaw rate's lag behind
the steering is more than a first-order lag of :data:`REFERENCE_LAG` describes."""
STEERING_RATE_FILTER_TIME = 0.2
"""[s] low-pass time constant of the steering wheel rate."""
REFERENCE_RATE_SPEED = 5.0
"""[m/s^3] speed times the largest low-passed rate of change of the lagged reference of a
qualifying sample (0.25 rad/s^2 at 20 m/s, 0.1 at 50): the car's yaw lag is not the
reference's and the difference grows with speed; its error is that difference times the
rate (docs/decisions/0004, 'REFERENCE_RATE_SPEED')."""
REFERENCE_LAG = 0.15
"""[s] first-order lag of the steady-state yaw rate, as the car's yaw response lags the
steering (the observer's linearity check lags its reference alike): with it a sample may
steer at up to :data:`STEERING_RATE_LIMIT`."""
UNDERSTEER_TERM_LIMIT = math.radians(1.0)
"""[rad/s] largest ``|K_us a_y u / L|`` of a qualifying sample: the understeer gradient's
error moves the residual by its share of this (docs/decisions/0004,
'UNDERSTEER_TERM_LIMIT')."""
LATERAL_LIMIT = 2.0
"""[m/s^2] largest |a_y| of a qualifying sample: two thirds of what snow carries, where the
friction estimate may not have learned the road yet."""
LONGITUDINAL_LIMIT = 2.0
"""[m/s^2] largest |a_x| of a qualifying sample that corners (|a_y| above
:data:`STRAIGHT_LATERAL_LIMIT`): braking and traction move load between the axles and so
the understeer (docs/decisions/0004, 'LONGITUDINAL_LIMIT')."""
STRAIGHT_LATERAL_LIMIT = 0.5
"""[m/s^2] |a_y| below which a sample is straight-line driving, whatever its a_x."""
FAULTED_LATERAL_LIMIT = 1.0
"""[m/s^2] largest |a_y| of a sample that may end a fault (the observer's own linearity flag
is frozen while the estimate is held)."""
FAST_TIME = 1.0
"""[s] (of qualifying samples) low-pass time constant of the residual that is judged."""
BASELINE_TIME = 30.0
"""[s] (of qualifying samples) time constant of the baseline: sensor offsets that stay."""
LEARNING_TIME = 3.0
"""[s] of qualifying samples before a verdict (the baseline is their mean until then)."""
OFFSET_LIMIT = math.radians(1.0)
"""[rad/s] (1 deg/s) a constant offset beyond which the yaw rate is faulted like a drifting
one: the baseline (against the steering) and the kinematic mean (against a_y / u) both
beyond it, same sign. Either alone is something else: a steering offset moves only the
first, a bank only the second. A probe's 2-3 deg/s mapped wrong on a drive without a stop,
where the observer learns none: valid estimates 5-9 deg RMS off."""
LIMIT = math.radians(0.7)
"""[rad/s] (0.7 deg/s) the fast residual may leave the baseline: above what clean drives
show, below the walk at which an offset puts the estimate 1 deg off (docs/decisions/0001;
docs/decisions/0004, 'yaw_drift.LIMIT')."""


@mypyc_attr(serializable=True)
class YawRateDriftCheck:
    """The residual's baseline and fast filter, and the verdict (:attr:`drifting`)."""

    __slots__ = ("_gain_understeer", "_ratio", "_wheelbase", "baseline", "drifting", "fast",
                 "kinematic", "learned", "offset", "reference", "reference_rate", "steering",
                 "steering_rate", "ticks")

    def __init__(self, wheelbase: float, understeer_gradient: float, steering_ratio: float
                 ) -> None:
        self._wheelbase = wheelbase
        self._gain_understeer = understeer_gradient
        self._ratio = steering_ratio
        self.ticks = 0
        """Samples judged drifting, since construction."""
        self.reset()

    def reset(self) -> None:
        """Start over: nothing learned, not drifting."""
        self.baseline = 0.0
        """[rad/s] the residual's slow mean."""
        self.kinematic = 0.0
        """[rad/s] the slow mean of ``r - a_y / u`` on the same samples (:data:`OFFSET_LIMIT`)."""
        self.fast = 0.0
        """[rad/s] the residual's fast mean."""
        self.learned = 0.0
        """[s] qualifying time seen."""
        self.steering = math.nan
        """[rad] steering wheel angle of the last sample (NaN after a gap)."""
        self.steering_rate = math.inf
        """[rad/s] low-passed steering wheel rate (infinite until one is known)."""
        self.reference = math.nan
        """[rad/s] the steady-state yaw rate, lagged (NaN until one is known)."""
        self.reference_rate = math.inf
        """[rad/s^2] its low-passed rate of change (infinite until one is known)."""
        self.drifting = False
        self.offset = 0.0
        """[rad/s] the yaw-rate offset taken out of the last sample."""

    def snapshot(self) -> YawDriftState:
        """The check's state as a frozen record (:meth:`restore` continues from it)."""
        return YawDriftState(self.baseline, self.fast, self.learned, self.steering,
                             self.steering_rate, self.offset, self.drifting, self.ticks,
                             self.reference, self.reference_rate, self.kinematic)

    def restore(self, state: YawDriftState) -> None:
        """Continue from ``state``."""
        (self.baseline, self.fast, self.learned, self.steering, self.steering_rate,
         self.offset, self.drifting, self.ticks, self.reference, self.reference_rate,
         self.kinematic) = (
            state.baseline, state.fast, state.learned, state.steering, state.steering_rate,
            state.offset, state.drifting, state.ticks, state.reference, state.reference_rate,
            state.kinematic)

    def seen_offset(self) -> float:
        """[rad/s] the residual's baseline once :data:`LEARNING_TIME` of qualifying samples
        has passed, else 0: a yaw-rate or steering offset that nothing has taken out (a
        constant one never counts as drifting; the trust bound widens on it)."""
        return self.baseline if self.learned >= LEARNING_TIME else 0.0

    def interrupt(self) -> None:
        """Frames were lost: the steering rate and the lagged reference start over, what was
        learned stays."""
        self.steering = math.nan
        self.steering_rate = math.inf
        self.reference = math.nan
        self.reference_rate = math.inf

    def update(self, yaw_rate: float, offset: float, lateral_acceleration: float,
               longitudinal_acceleration: float, speed: float, steering_wheel_angle: float,
               linear: bool, dt: float) -> bool:
        """One sample (SI, ISO 8855; ``yaw_rate`` with ``offset`` taken out; ``linear``: the
        tyres are far from the friction the observer has learned): True while drifting."""
        if offset != self.offset:  # re-learned at a standstill
            # a residual that was fine stays so, a drifting one is left to show the repair;
            # a constant offset's repair is this re-learning (its witnesses follow it)
            if not self.drifting or self._offset_seen():
                self.baseline -= offset - self.offset
                self.fast -= offset - self.offset
            self.kinematic -= offset - self.offset
            self.offset = offset
        previous = self.steering
        self.steering = steering_wheel_angle
        if previous != previous:  # (NaN after a gap) the steering's rate is unknown
            return self.drifting
        rate = abs(steering_wheel_angle - previous) / dt
        k = dt / (STEERING_RATE_FILTER_TIME + dt)  # (the two rates' low-pass)
        steering_rate = self.steering_rate
        steering_rate = rate if steering_rate == math.inf else (  # (inf: the first since a gap)
            steering_rate + k * (rate - steering_rate))
        self.steering_rate = steering_rate
        per_wheelbase = speed / self._wheelbase
        understeer = self._gain_understeer * lateral_acceleration * per_wheelbase
        steady = per_wheelbase * steering_wheel_angle / self._ratio - understeer
        reference = self.reference
        if reference != reference:  # (NaN: the first since a gap)
            self.reference = steady
            return self.drifting
        change = dt / (REFERENCE_LAG + dt) * (steady - reference)
        reference += change
        self.reference = reference
        change = abs(change) / dt
        reference_rate = self.reference_rate
        reference_rate = change if reference_rate == math.inf else (
            reference_rate + k * (change - reference_rate))
        self.reference_rate = reference_rate
        if (speed < MINIMUM_SPEED or steering_rate > STEERING_RATE_LIMIT
                or speed * reference_rate > REFERENCE_RATE_SPEED
                or abs(lateral_acceleration) > LATERAL_LIMIT
                or (abs(longitudinal_acceleration) > LONGITUDINAL_LIMIT
                    and abs(lateral_acceleration) > STRAIGHT_LATERAL_LIMIT)):
            return self.drifting
        if abs(understeer) > UNDERSTEER_TERM_LIMIT:
            return self.drifting
        if self.drifting:
            if abs(lateral_acceleration) > FAULTED_LATERAL_LIMIT:
                self.ticks += 1
                return True
        elif not linear:
            return False
        self._learn(yaw_rate - reference, yaw_rate - lateral_acceleration / speed, dt)
        if self.learned >= LEARNING_TIME:
            deviation = abs(self.fast - self.baseline)
            self.drifting = deviation > (0.5 * LIMIT if self.drifting else LIMIT) or (
                self._offset_seen())
        if self.drifting:
            self.ticks += 1
        return self.drifting

    def _offset_seen(self) -> bool:
        """True when both witnesses see one constant offset beyond :data:`OFFSET_LIMIT` (a
        fault ends at half of it, as a drifting one does)."""
        limit = 0.5 * OFFSET_LIMIT if self.drifting else OFFSET_LIMIT
        baseline, kinematic = self.baseline, self.kinematic
        return baseline * kinematic > 0.0 and min(abs(baseline), abs(kinematic)) > limit

    def _learn(self, residual: float, kinematic: float, dt: float) -> None:
        """Both filters take ``residual`` [rad/s], the baseline frozen while drifting; the
        kinematic mean takes ``kinematic`` (``r - a_y / u`` [rad/s]) as the baseline would."""
        learned = self.learned + dt
        # all are the plain mean until their time constant has passed
        self.fast += dt / min(learned, FAST_TIME) * (residual - self.fast)
        # the mean of the learning time, then a slow follower (a baseline that kept the mean
        # of all the drive so far would take in a walk that starts early)
        span = learned if learned <= LEARNING_TIME else BASELINE_TIME
        if not self.drifting:
            self.baseline += dt / span * (residual - self.baseline)
        self.kinematic += dt / span * (kinematic - self.kinematic)
        self.learned = learned
