"""Do the inputs agree with each other? Signs and gains of a CAN mapping, from the data.

A mapping with one sign wrong gives estimates as plausible as the right one: a flipped
a_y makes the virtual measurement ``a_y - u r`` twice the lateral acceleration, and nothing
else notices. But the car's own physics ties the inputs together, whatever the road:

- ``lateral_acceleration``: low-passed, a_y equals u r (v_dot averages out; slope 1);
- ``steering_yaw``: in linear handling the yaw rate follows the steering's steady-state yaw
  rate u delta / (L + K u^2) (same sign; the slope is the model's, near 1);
- ``longitudinal_acceleration``: low-passed, a_x equals du/dt (plus the grade; slope 1);
- ``wheel_yaw``: the rear wheel-speed difference divided by the rear track width is the yaw
  rate (without the track width: the slope is 1/track, in 1/m).

Each pair is accumulated as weighted moments over the driving time that excites it
(``memory``: exponential forgetting, inf for a whole log), and judged by its correlation
once it has ``MINIMUM_TIME`` of excitation. Which role is wrong follows from the pairs
together (:func:`findings`): a flipped yaw rate contradicts both the steering and a_y, a
flipped steering only the first, a flipped a_y only the second; the wheel speeds, where
present, are a third witness. Beyond signs: a_y that does not follow u r at all (a stuck
input, or a_x and a_y swapped) and slopes off by a unit's factor, named by the input the off
pairs share. Pure numerics: samples in, verdicts out.

The pairs need 10-20 s of excited driving; until a_y's pair has agreed, one contradiction
no car makes is enough (:attr:`MappingConsistency.contradiction`): a_y and u r low-passed
over FAST_FILTER_TIME, alike in magnitude but of opposite signs, for FAST_TIME: a flipped
yaw rate or a_y (their difference is v_dot: 2.5 m/s^2 of it or more held for 0.3 s with a_y
mirroring u r is no car's motion); or a factor APART_RATIO apart while the yaw rate follows
the steering, for APART_TIME: a unit (a_y in g read as m/s^2). Both above FAST_SPEED only.
A flipped yaw rate, and a_y in g, gave valid estimates 7 and 26 deg off from the first
corner on, before the pairs had judged.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.records import SensorSample
from smo_can.estimation.vehicle import VehicleParameters, steady_state_yaw_rate

FILTER_TIME = 0.5
"""Low-pass time constant [s] of every compared signal (noise, vibration and v_dot out)."""
SAMPLE_PERIOD = 0.04
"""The pairs take a sample at most this often [s] (the one that completes the period):
filtered over 0.5 s and judged over tens of seconds, 25 Hz tells as much as 100 Hz, at a
quarter of the cost on the tick."""
MINIMUM_SPEED = 5.0
"""Samples below this speed [m/s] are not compared (standstill, parking, reversing)."""
LINEAR_TOLERANCE = 0.3
"""A pair is compared only where the magnitudes of its two sides agree within this share of
the larger, whatever their signs: the steering and the yaw rate in linear handling (a
saturated car on snow, or a drift that countersteers, does not follow the steering), a_y
and u r where v_dot is small (a slide on ice is all v_dot). A flipped sign keeps the
magnitudes: it is seen; a car doing something else is not taken for one."""
MINIMUM_TIME = 10.0
"""Excited driving time [s] a pair needs before it is judged."""
AGREEMENT = 0.5
"""|correlation| beyond which a pair agrees (+) or contradicts (-)."""
GAIN_LIMITS = (0.7, 1.43)
"""A clear agreement (correlation >= GAIN_CORRELATION) over FOLLOW_TIME whose slope lies
outside these is a gain error (a unit: g for m/s^2, km/h or mph for m/s, deg for rad). Not
tighter: in a drift a_x = du/dt - r v and a_y = dv/dt + u r part ways (docs/decisions/0004,
'GAIN_LIMITS')."""
GAIN_CORRELATION = 0.9
"""How clear [-]: a slide on ice, a_y held by the friction, correlates less and its slope
is no gain error (docs/decisions/0004, 'GAIN_CORRELATION')."""
FOLLOW_TIME = 20.0
"""Driving time [s] with a_y or u r excited after which a_y must follow u r at all (a
correlation of FOLLOW_CORRELATION at least, which slides on ice and snow keep;
docs/decisions/0004, 'FOLLOW_TIME')."""
FOLLOW_CORRELATION = 0.3
FOLLOW_EXCITATION = 1.0
"""Standard deviation [m/s^2] of a_y or of u r that a drive must have for the follow check."""
FAST_LEVEL = 1.5
"""The mirror: the larger of |a_y| and |u r| [m/s^2], low-passed, at least this, their
magnitudes alike within LINEAR_TOLERANCE and their signs opposite (so |v_dot| >= 2.5
m/s^2), for FAST_TIME."""
FAST_TIME = 0.3
"""How long [s of samples in a row] the mirror must last where the rear wheels say the yaw
rate is the flipped one (their speed difference against it)."""
FAST_TIME_ALONE = 0.5
"""How long without the wheels' word: the exit of a wet drift (30-40 deg rear slip) mirrors
for up to 0.38 s (an attacker's 48 runs)."""
FAST_WHEELS = 0.02
"""|rear wheel-speed difference| [rad/s, or m/s without a track width] below which the
wheels say nothing."""
FAST_SPEED = 7.0
"""Low-passed speed [m/s] above which the fast checks run: a speed signal without its sign
reads a reversing turn as a mirror, and cars seldom reverse at 25 km/h (a flipped yaw rate
at 9.5 m/s in town was missed by a first 10 m/s)."""
APART_LEVEL = 3.0
"""A unit apart: the larger of |a_y| and |u r| [m/s^2] at least this, APART_RATIO times the
smaller or more (the same sign or not), while the yaw rate follows the steering's
steady-state yaw rate (same sign, within LINEAR_TOLERANCE, at least APART_STEADY), for
APART_TIME: a_y in g read as m/s^2 (9.8x), a speed in km/h read as m/s. Without the
steering's word a slide on snow holds u r at 3-5x a_y for most of a second; with it the
library's drives hold it 0.19 s at most (tools/contradiction_benchmark.py). A bank of 20
deg and more at its design speed (a proving ground's bowl) reads so too."""
APART_RATIO = 3.0
APART_TIME = 0.5
APART_STEADY = 0.05
"""[rad/s]"""
FAST_FILTER_TIME = 0.1
"""Low-pass time constant [s] of a_y and u r for the fast contradiction (FILTER_TIME's
0.5 s lagged a flipped yaw rate's first corner by 0.8 s, its error 4 deg by then)."""
FLAT = {"lateral_acceleration": 0.05, "yaw_rate": 0.005, "longitudinal_acceleration": 0.05}
"""Standard deviation [SI] below which a low-passed input that its pair excites is stuck."""
_EXCITATION = {"steering_yaw": 0.03, "lateral_acceleration": 0.5,
               "longitudinal_acceleration": 0.3, "wheel_yaw": 0.03, "lateral_gain": 0.5,
               "steering_gain": 0.03}
"""Smallest standard deviation of a pair's reference [its unit] that tells anything."""
_EITHER_SIDE = frozenset({"lateral_gain", "steering_gain"})
"""The gain pairs, judged when either side varies that much (both sides in one unit): an
input read in the wrong unit (a yaw rate in deg/s read as rad/s, 57x small) leaves its side,
or the reference it makes, all but flat."""


def _excited(name: str, excitation: float, spread: float) -> bool:
    """The pair ``name`` varies enough to tell anything (reference std ``excitation``,
    input std ``spread``, in their units)."""
    need = _EXCITATION[name]
    return excitation >= need or (name in _EITHER_SIDE and spread >= need)


_WHAT = {
    "steering_yaw": ("yaw rate", "the steering's steady-state yaw rate"),
    "lateral_acceleration": ("low-passed a_y", "u r"),
    "longitudinal_acceleration": ("low-passed a_x", "du/dt"),
    "wheel_yaw": ("yaw rate", "the rear wheel-speed difference"),
    "lateral_gain": ("low-passed a_y", "u r (every sample)"),
    "steering_gain": ("yaw rate", "the steering's steady-state yaw rate (every sample)"),
}
"""Per pair: (the input judged, what it is compared with; wheel_yaw's: in m/s, or divided by
the rear track width where it is known, :meth:`PairCheck.describe`)."""
def _agree(a: float, b: float) -> bool:
    """The magnitudes of ``a`` and ``b`` agree within LINEAR_TOLERANCE (signs aside)."""
    return abs(abs(a) - abs(b)) <= LINEAR_TOLERANCE * max(abs(a), abs(b))


@mypyc_attr(serializable=True)
class _Moments:
    """Weighted, exponentially forgotten moments of one (reference x, input y) pair."""

    __slots__ = ("sw", "sx", "sxx", "sxy", "sy", "syy")

    def __init__(self) -> None:
        self.sw = self.sx = self.sy = self.sxx = self.syy = self.sxy = 0.0

    def add(self, x: float, y: float, weight: float, keep: float) -> None:
        self.sw = self.sw * keep + weight
        self.sx = self.sx * keep + weight * x
        self.sy = self.sy * keep + weight * y
        self.sxx = self.sxx * keep + weight * x * x
        self.syy = self.syy * keep + weight * y * y
        self.sxy = self.sxy * keep + weight * x * y

    def spread(self) -> tuple[float, float, float]:
        """(var x, var y, cov xy) about the means."""
        w = self.sw
        if w <= 0.0:
            return 0.0, 0.0, 0.0
        mx, my = self.sx / w, self.sy / w
        return (max(self.sxx / w - mx * mx, 0.0), max(self.syy / w - my * my, 0.0),
                self.sxy / w - mx * my)


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class PairCheck:
    """One pair's verdict."""

    name: str
    """``steering_yaw``, ``lateral_acceleration``, ``longitudinal_acceleration``,
    ``wheel_yaw`` or ``lateral_gain``."""
    time: float
    """Excited driving time [s] in the window."""
    excitation: float
    """Standard deviation of the reference [its unit] in the window."""
    correlation: float
    slope: float
    """Input per unit of reference (least squares about the means); wheel_yaw's without a
    ``track_width``: 1/track [1/m] (yaw rate [rad/s] per m/s of wheel-speed difference)."""
    spread: float
    """Standard deviation of the input [its unit] in the window."""
    verdict: int
    """+1 agrees, -1 contradicts, 0 not judged (too little excitation or time, or unclear)."""
    track_width: float | None = None
    """wheel_yaw: the rear track width [m] the wheel-speed difference was divided by (None:
    not known, the difference taken in m/s)."""

    def describe(self) -> str:
        """``low-passed a_y against u r: correlation -0.87, slope -1.06 over 41 s``; the
        wheel speeds' without a track width: ``..., slope 1/track = +0.625 1/m (track width
        1.60 m) over 41 s``."""
        judged, reference = _WHAT[self.name]
        wheels = self.name == "wheel_yaw"
        if wheels and self.track_width is not None:
            reference += f" divided by the rear track width ({self.track_width:.2f} m)"
        if self.verdict == 0 and self.time < MINIMUM_TIME:
            return (f"{judged} against {reference}: not judged ({self.time:.0f} s of driving "
                    f"that excites it, {MINIMUM_TIME:.0f} s needed)")
        if self.verdict == 0 and not _excited(self.name, self.excitation, self.spread):
            return (f"{judged} against {reference}: not judged ({reference} hardly varies "
                    f"over {self.time:.0f} s: standard deviation {self.excitation:.3g}, "
                    f"{_EXCITATION[self.name]:.3g} needed)")
        slope = (self._per_track() if wheels and self.track_width is None
                 else f"{self.slope:+.3f}")
        return (f"{judged} against {reference}: correlation {self.correlation:+.2f}, slope "
                f"{slope} over {self.time:.0f} s")

    def _per_track(self) -> str:
        """wheel_yaw's slope without a track width: 1/track [1/m], and the track it gives."""
        width = f" (track width {1.0 / self.slope:.2f} m)" if self.slope > 0.0 else ""
        return f"1/track = {self.slope:+.3f} 1/m{width}"


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class Finding:
    """A role the data say is mapped wrong."""

    role: str
    """The role, or two joined by `` or `` when the pairs cannot tell which."""
    kind: str
    """``sign`` or ``gain``."""
    factor: float
    """What its scale must be multiplied by: -1 for a sign, 1/slope for a gain."""
    evidence: str
    """The pair(s) that say so (:meth:`PairCheck.describe`)."""
    alternatives: tuple[tuple[str, ...], ...] = ()
    """Where the pairs cannot tell which: each set of roles that explains them alone (two
    flipped together: steering and a_y, or yaw rate and the rear wheel speeds); empty: the
    roles of ``role``, one each."""

    def roles(self) -> tuple[str, ...]:
        """Every role the finding names."""
        return tuple(sorted({r for a in self.alternatives for r in a})) if (
            self.alternatives) else tuple(self.role.split(" or "))


def _judge(name: str, moments: _Moments, track_width: float | None = None) -> PairCheck:
    """A pair's verdict from its moments (``track_width`` [m]: wheel_yaw's, or None)."""
    time = moments.sw  # the weights are the samples' dt: the (forgotten) excited time
    var_x, var_y, cov = moments.spread()
    excitation = math.sqrt(var_x)
    correlation = cov / math.sqrt(var_x * var_y) if var_x > 0.0 and var_y > 0.0 else 0.0
    slope = cov / var_x if var_x > 0.0 else 0.0
    verdict = 0
    if time >= MINIMUM_TIME and _excited(name, excitation, math.sqrt(var_y)):
        verdict = 1 if correlation >= AGREEMENT else -1 if correlation <= -AGREEMENT else 0
    return PairCheck(name, time, excitation, correlation, slope, math.sqrt(var_y), verdict,
                     track_width if name == "wheel_yaw" else None)


@mypyc_attr(serializable=True)
class MappingConsistency:
    """Accumulates the pairs from samples and judges them (:meth:`checks`).

    ``memory`` [s of excited driving]: the exponential forgetting of each pair (math.inf:
    everything counts, for a whole log). ``track_width`` [m]: the rear track width the
    rear wheel-speed difference is divided by for the wheel-speed yaw rate (None: not known;
    that pair judges the sign, its slope is 1/track [1/m]).
    """

    def __init__(self, vehicle: VehicleParameters, *, memory: float = 60.0,
                 track_width: float | None = None) -> None:
        self._wheelbase = vehicle.wheelbase
        self._understeer = vehicle.understeer_gradient
        self._ratio = vehicle.steering_ratio
        self._memory = memory
        self._track_width = track_width or None
        self._track = track_width or 1.0
        self._moments = {name: _Moments() for name in _EXCITATION}
        self._keep = (math.nan, 1.0)
        """(dt, exp(-dt / memory)) of the latest step (a fixed rate computes it once)."""
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new mapping)."""
        self._moments = {name: _Moments() for name in _EXCITATION}
        self._filtered: tuple[float, ...] | None = None
        self._pending = 0.0
        self._against = 0.0
        self._apart = 0.0
        self._quick: tuple[float, float] | None = None
        self._confirmed = False
        self.contradiction: str | None = None
        """What the fast check saw (evidence), held until a_y's pair agrees; None: nothing
        (or the pair agreed: the mapping is confirmed and the fast check is over)."""

    def _fast(self, lateral: float, centripetal: float, dt: float, linear: bool,
              wheels: float) -> bool:
        """The fast contradictions of low-passed a_y and u r [m/s^2] after ``dt`` [s]
        (``linear``: the yaw rate follows the steering; ``wheels``: the rear wheel-speed
        difference low-passed, NaN without one or near 0); True when one has just been
        seen."""
        small, large = sorted((abs(lateral), abs(centripetal)))
        mirrored = (lateral * centripetal < 0.0 and large >= FAST_LEVEL
                    and _agree(lateral, centripetal)
                    and not wheels * centripetal > 0.0)  # (NaN: no word from the wheels)
        self._against = self._against + dt if mirrored else 0.0
        needed = FAST_TIME if wheels == wheels else FAST_TIME_ALONE
        apart = linear and large >= APART_LEVEL and small * APART_RATIO <= large
        self._apart = self._apart + dt if apart else 0.0
        if self.contradiction is not None:
            return False
        where = f"low-passed a_y {lateral:+.1f} m/s^2 against u r {centripetal:+.1f} m/s^2 for "
        if self._against >= needed:
            self.contradiction = (f"{where}{self._against:.1f} s: mirrored, a v_dot of "
                                  f"{abs(lateral - centripetal):.1f} m/s^2 no car holds")
        elif self._apart >= APART_TIME:
            self.contradiction = (f"{where}{self._apart:.1f} s while the yaw rate follows the "
                                  "steering: a unit apart")
        return self.contradiction is not None

    def interrupt(self) -> None:
        """Inputs lost for a while (stale, a silence): the fast checks start over."""
        self._quick = None
        self._against = self._apart = 0.0

    def confirm(self, checks: dict[str, PairCheck]) -> str | None:
        """:attr:`contradiction`, given the pairs now: over for good once a_y's pair and its
        gain agree (a spin after that is the car's, not the mapping's)."""
        lateral, gain = checks["lateral_acceleration"], checks["lateral_gain"]
        if not self._confirmed and lateral.verdict > 0 and not _off(gain):
            self._confirmed = True
            self.contradiction = None
        return self.contradiction

    def update(self, sample: SensorSample, dt: float,
               rear_wheels: tuple[float, float] | None = None) -> bool:
        """One sample (SI, ISO 8855) after ``dt`` [s]; ``rear_wheels``: (left, right) [m/s]
        where mapped; taken once SAMPLE_PERIOD has passed since the last one taken. A
        non-finite sample or dt restarts the filters. True when the fast contradiction has
        just been seen (:attr:`contradiction`)."""
        pending = self._pending + dt
        if pending < SAMPLE_PERIOD:  # (also NaN: not counted)
            self._pending = pending if pending == pending else 0.0
            return False
        self._pending = 0.0
        dt = pending
        speed = sample.vehicle_speed
        yaw = sample.yaw_rate
        steering = sample.steering_wheel_angle
        total = speed + yaw + steering + sample.lateral_acceleration + (
            sample.longitudinal_acceleration) + dt
        if total - total != 0.0 or not dt > 0.0:  # NaN or inf somewhere (or a sum overflow)
            self._filtered = None
            self.interrupt()
            return False
        steady = (steady_state_yaw_rate(self._wheelbase, self._understeer,
                                        steering / self._ratio, speed) if speed > 0.0 else 0.0)
        wheel = (math.nan if rear_wheels is None
                 else (rear_wheels[1] - rear_wheels[0]) / self._track)
        raw = (yaw, sample.lateral_acceleration, speed * yaw,
               sample.longitudinal_acceleration, speed, steady, wheel)
        previous = self._filtered
        if previous is None:
            self._filtered = raw
            return False
        k = dt / (FILTER_TIME + dt)
        y0, a0, c0, x0, u0, s0, w0 = previous
        now = (y0 + k * (yaw - y0), a0 + k * (raw[1] - a0), c0 + k * (raw[2] - c0),
               x0 + k * (raw[3] - x0), u0 + k * (speed - u0), s0 + k * (steady - s0),
               w0 + k * (wheel - w0) if w0 == w0 else wheel)
        self._filtered = now
        yaw_f, lateral, centripetal, longitudinal, low_speed, steady_f, wheel_f = now
        if low_speed < MINIMUM_SPEED:
            self.interrupt()
            return False
        last_dt, keep = self._keep
        if dt != last_dt:
            keep = math.exp(-dt / self._memory) if self._memory != math.inf else 1.0
            self._keep = (dt, keep)
        moments = self._moments
        if _agree(lateral, centripetal):
            moments["lateral_acceleration"].add(centripetal, lateral, dt, keep)
        moments["lateral_gain"].add(centripetal, lateral, dt, keep)
        moments["longitudinal_acceleration"].add((low_speed - u0) / dt, longitudinal, dt, keep)
        if _agree(yaw_f, steady_f):
            moments["steering_yaw"].add(steady_f, yaw_f, dt, keep)
        moments["steering_gain"].add(steady_f, yaw_f, dt, keep)
        if wheel_f == wheel_f:
            moments["wheel_yaw"].add(wheel_f, yaw_f, dt, keep)
        if self._confirmed:
            return False
        quick = self._quick
        if quick is None:
            self._quick = (raw[1], raw[2])
            return False
        q = dt / (FAST_FILTER_TIME + dt)
        self._quick = quick = (quick[0] + q * (raw[1] - quick[0]),
                               quick[1] + q * (raw[2] - quick[1]))
        if low_speed < FAST_SPEED:
            self._against = self._apart = 0.0
            return False
        linear = (abs(steady_f) >= APART_STEADY and yaw_f * steady_f > 0.0
                  and _agree(yaw_f, steady_f))
        # (the rear wheels, where mapped, say whether the yaw rate is the flipped one: a bowl
        # below its neutral speed, a drift's exit, mirror a_y too, with the wheels agreeing)
        wheels = wheel_f if wheel_f == wheel_f and abs(wheel_f) >= FAST_WHEELS else math.nan
        return self._fast(quick[0], quick[1], dt, linear, wheels)

    def checks(self) -> dict[str, PairCheck]:
        """Every pair's verdict now."""
        return {name: _judge(name, moments, self._track_width)
                for name, moments in self._moments.items()}


CONTRADICTED_ROLES = "lateral_acceleration or yaw_rate"
"""The roles of a fast contradiction (:attr:`MappingConsistency.contradiction`): a_y, or the
yaw rate in u r (a speed off by a unit is seen by the unit check too, but a_y in g is the
likelier; a flipped speed never gets above MINIMUM_SPEED)."""
WHEELS = "rear wheel speeds"
"""What a finding calls the rear wheel speeds (left and right swapped, or one of them wrong)."""
_WITNESSES = (("steering_yaw", "steering_wheel_angle"), ("lateral_acceleration",
                                                         "lateral_acceleration"),
              ("wheel_yaw", WHEELS))
"""The pairs that compare something with the yaw rate, and that something."""


def _flips(verdicts: dict[str, int]) -> list[frozenset[str]]:
    """The fewest flipped roles that explain the verdicts of the yaw-rate pairs (a pair
    agrees unless exactly one of its two sides is flipped); [] when none is needed."""
    roles = ["yaw_rate", *(role for name, role in _WITNESSES if verdicts[name] != 0)]
    for size in range(1, 3):
        found = []
        for flipped in itertools.combinations(roles, size):
            yaw = -1 if "yaw_rate" in flipped else 1
            if all(verdicts[name] == (-1 if role in flipped else 1) * yaw
                   for name, role in _WITNESSES if verdicts[name] != 0):
                found.append(frozenset(flipped))
        if found:
            return found
    return []


def findings(checks: dict[str, PairCheck]) -> list[Finding]:
    """The roles the pairs say are mapped wrong (none when they all agree or say nothing).

    The steering, a_y and the rear wheel speeds are each compared with the yaw rate: the
    fewest flipped signs that explain every verdict are the finding (a flipped yaw rate
    contradicts all three; one of the others only its own pair). Several explanations of
    one flip give one finding naming both ("lateral_acceleration or yaw_rate")."""
    longitudinal = checks["longitudinal_acceleration"]
    witnesses = sign_witnesses(checks)
    verdicts = {name: check.verdict for name, check in witnesses.items()}
    found = []
    if any(v < 0 for v in verdicts.values()):
        explanations = _flips(verdicts)
        evidence = "; ".join(check.describe() for check in witnesses.values()
                             if check.verdict != 0)
        if len(explanations) == 1:
            found += [Finding(role, "sign", -1.0, evidence) for role in sorted(explanations[0])]
        elif explanations and max(len(e) for e in explanations) == 1:
            roles = sorted({role for flipped in explanations for role in flipped})
            found.append(Finding(" or ".join(roles), "sign", -1.0, evidence))
        elif explanations:  # two flipped together, more than one way
            alternatives = tuple(sorted(tuple(sorted(e)) for e in explanations))
            found.append(Finding(", or ".join(" and ".join(a) for a in alternatives), "sign",
                                 -1.0, evidence, alternatives))
    if longitudinal.verdict < 0:
        found.append(Finding("longitudinal_acceleration", "sign", -1.0, longitudinal.describe()))
    signs = {part for f in found for part in f.roles()}
    return _merged(found + _unfollowed(checks, signs), _gains(checks))


_GAIN_PAIRS = {"steering_yaw": "steering_gain", "lateral_acceleration": "lateral_gain"}
"""The every-sample pair of each sign pair that takes only samples whose sides agree in
magnitude."""


def _clear(check: PairCheck) -> bool:
    """A gain pair that says clearly how its sides go together (either sign)."""
    return (check.verdict != 0 and abs(check.correlation) >= GAIN_CORRELATION
            and check.time >= FOLLOW_TIME)


def sign_witnesses(checks: dict[str, PairCheck]) -> dict[str, PairCheck]:
    """The pair that tells each witness's sign: the sign pair, or where it is not judged
    because a gain off by a unit keeps its sides from ever agreeing in magnitude (a yaw rate
    in rad/s read as deg/s), its every-sample gain pair where that says so (clear, and off:
    never in place of a sign pair that lacks linear handling only, as in a drift)."""
    chosen = {}
    for name, _ in _WITNESSES:
        check = checks[name]
        gain = checks.get(_GAIN_PAIRS.get(name, ""))
        chosen[name] = gain if check.verdict == 0 and gain is not None and _off(gain) else check
    return chosen


def _merged(found: list[Finding], gains: list[Finding]) -> list[Finding]:
    """The findings with each gain error of a role whose sign is flipped too made one: its
    factor negative (a_y in g and positive right: one scale fixes both)."""
    signs = {f.role: f for f in found if f.kind == "sign"}
    merged = [Finding(g.role, "gain", -g.factor, f"{g.evidence}; {signs[g.role].evidence}")
              if g.role in signs else g for g in gains]
    both = {g.role for g in gains if g.role in signs}
    return [f for f in found if not (f.kind == "sign" and f.role in both)] + merged


def _unfollowed(checks: dict[str, PairCheck], signs: set[str]) -> list[Finding]:
    """a_y that does not follow u r at all over FOLLOW_TIME of excited driving: a stuck or
    wrong signal (a_x mapped as a_y), or a stuck yaw rate. Which one: an input that stays
    flat while its pair is excited is stuck; else the steering tells whether the yaw rate
    follows the car."""
    lateral, steering = checks["lateral_gain"], checks["steering_gain"]
    longitudinal = checks["longitudinal_acceleration"]
    found = []
    if (longitudinal.time >= FOLLOW_TIME and longitudinal.excitation >= 0.5
            and abs(longitudinal.correlation) < FOLLOW_CORRELATION and not signs):
        kind = "stuck" if longitudinal.spread < FLAT["longitudinal_acceleration"] else (
            "unrelated")
        found.append(Finding("longitudinal_acceleration", kind, 1.0, longitudinal.describe()))
    yaw_flat = (steering.excitation >= _EXCITATION["steering_gain"]
                and steering.spread < FLAT["yaw_rate"])
    if (yaw_flat and steering.time >= FOLLOW_TIME and lateral.spread >= FOLLOW_EXCITATION
            and abs(steering.correlation) < FOLLOW_CORRELATION):  # (not rad/s read as deg/s)
        # (the steering and a_y both move, the yaw rate does not: stuck, whatever a_y's
        # correlation with u r, which a constant r leaves to the speed: a Ford's constant
        # yaw request mapped as the yaw rate correlated -0.62 and was not judged)
        return [*found, Finding("yaw_rate", "stuck", 1.0, (
            f"the yaw rate low-passed varies by {steering.spread:.2g} rad/s (std) where the "
            f"steering's steady-state yaw rate varies by {steering.excitation:.2g} rad/s and "
            f"a_y by {lateral.spread:.2g} m/s^2, over {steering.time:.0f} s"))]
    if (lateral.time < FOLLOW_TIME or max(lateral.excitation, lateral.spread) < FOLLOW_EXCITATION
            or abs(lateral.correlation) >= FOLLOW_CORRELATION or signs):
        return found
    evidence = f"{lateral.describe()}; {steering.describe()}"
    if yaw_flat:
        return [*found, Finding("yaw_rate", "stuck", 1.0, evidence)]
    if lateral.excitation >= FOLLOW_EXCITATION and lateral.spread < FLAT["lateral_acceleration"]:
        return [*found, Finding("lateral_acceleration", "stuck", 1.0, evidence)]
    if steering.verdict > 0:  # the yaw rate follows the steering: a_y is the odd one out
        return [*found, Finding("lateral_acceleration", "unrelated", 1.0, evidence)]
    return [*found, Finding("lateral_acceleration or yaw_rate", "unrelated", 1.0, evidence)]


def _off(check: PairCheck) -> bool:
    """A clear gain pair (either sign) whose slope's magnitude is beyond GAIN_LIMITS."""
    low, high = GAIN_LIMITS
    return _clear(check) and not low <= abs(check.slope) <= high


def _gains(checks: dict[str, PairCheck]) -> list[Finding]:
    """Gain errors (factors > 0: the magnitude; a sign beside it is the sign findings'), by
    the input the off slopes share: the speed is in both u r and du/dt (both slopes off
    alike); the yaw rate in u r and against the steering (slopes off reciprocally); else
    a_y's or a_x's own scale."""
    lateral, longitudinal = checks["lateral_gain"], checks["longitudinal_acceleration"]
    steering = checks["steering_gain"]
    if _off(lateral) and _off(longitudinal) and 0.85 <= abs(lateral.slope / longitudinal.slope) <= (
            1.0 / 0.85):
        return [Finding("vehicle_speed", "gain", abs(lateral.slope),
                        f"{lateral.describe()}; {longitudinal.describe()}")]
    found = []
    if _off(lateral):
        if (steering.verdict != 0 and not 0.5 <= abs(steering.slope) <= 2.0
                and 0.5 <= abs(steering.slope * lateral.slope) <= 2.0):
            found.append(Finding("yaw_rate", "gain", abs(lateral.slope),
                                 f"{lateral.describe()}; {steering.describe()}"))
        else:
            found.append(Finding("lateral_acceleration", "gain", 1.0 / abs(lateral.slope),
                                 lateral.describe()))
    if _off(longitudinal):
        found.append(Finding("longitudinal_acceleration", "gain", 1.0 / abs(longitudinal.slope),
                             longitudinal.describe()))
    agrees = [c for c in (lateral, steering) if _clear(c) and not _off(c)]
    if not agrees and not any(f.role in ("yaw_rate", "lateral_acceleration") for f in found):
        # (a yaw rate that a_y or the steering agrees with is right: wheel speeds off
        # against it are the wheels' scale or the track, never the yaw rate's)
        found += _wheel_gain(checks["wheel_yaw"])
    if (not found and _clear(steering) and lateral.verdict != 0
            and not 0.5 <= abs(steering.slope) <= 2.0):
        # the yaw rate agrees with a_y (a lateral gain judged, and not off): the steering's
        # scale, or the vehicle TOML's steering ratio, is off
        found.append(Finding("steering_wheel_angle", "gain", abs(steering.slope),
                             f"{steering.describe()} (or the vehicle's steering_ratio)"))
    return found


TRACK_LIMITS = (0.8, 2.6)
"""Rear track widths [m] a car has (a city car 1.2, a truck 2.1): a wheel-speed difference
per yaw rate beyond them, with no track width given, is a yaw rate (or wheel speeds) off by
a unit."""
TYPICAL_TRACK = 1.6
"""The rear track [m] a gain from the wheel speeds is told against when none is given and no
unit conversion gives a car's track."""
YAW_RATE_UNIT_GAINS = (math.pi / 180.0, 180.0 / math.pi)
"""The gains [-] a yaw rate read in the other angle unit is off by (deg/s read as rad/s and
back): the factor a wheel-speed track beyond TRACK_LIMITS is told as where one of them puts
the track within UNIT_TRACK_LIMITS (a 1.2 m car's 57x read 43x against TYPICAL_TRACK)."""
UNIT_TRACK_LIMITS = (1.1, 2.1)
"""Rear tracks [m] (a city car's to a pick-up's) within which a deg/rad gain is taken as the
wheel speeds' reading; narrower than TRACK_LIMITS, since any gain within their 3.25x would
pass: a yaw rate 100x off on a 1.6 m car implies a 0.92 m track at 57x, and is told as
100x. The evidence gives both readings."""


def _wheel_gain(wheels: PairCheck) -> list[Finding]:
    """A yaw-rate gain the rear wheel speeds alone tell (a drive too short for the a_y pair,
    as a J-turn on snow; consulted only when neither a_y nor the steering agrees with the
    yaw rate): the yaw rate against their difference with a clear correlation
    (either sign) and a slope beyond GAIN_LIMITS with the track given, or a track beyond
    TRACK_LIMITS without it (then the factor is the deg/rad gain that gives a track within
    UNIT_TRACK_LIMITS, else told against TYPICAL_TRACK)."""
    if wheels.verdict == 0 or abs(wheels.correlation) < GAIN_CORRELATION or wheels.slope == 0.0:
        return []
    low, high = GAIN_LIMITS
    if wheels.track_width is not None:
        off, factor = not low <= abs(wheels.slope) <= high, 1.0 / abs(wheels.slope)
        told = ""
    else:
        track = 1.0 / abs(wheels.slope)
        off, factor = not TRACK_LIMITS[0] <= track <= TRACK_LIMITS[1], track / TYPICAL_TRACK
        told = f" (told against a {TYPICAL_TRACK} m track)"
        for gain in YAW_RATE_UNIT_GAINS:
            if UNIT_TRACK_LIMITS[0] <= track / gain <= UNIT_TRACK_LIMITS[1]:
                told = (f" (a {track / gain:.2f} m track at that factor; {factor:.3g}x against "
                        f"a {TYPICAL_TRACK} m track)")
                factor = gain
    return [Finding("yaw_rate", "gain", factor, wheels.describe() + told)] if off else []
