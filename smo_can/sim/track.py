"""Closed race tracks for lapping drives: a centre line and a speed profile along it.

A track is a sequence of straights and corners (constant-radius arcs entered and left
through clothoids, so that the curvature and the steering are continuous). Two of the
straights are lengthened or shortened so that the lap closes on itself. The speed
profile is the usual lap-time one: each corner at the speed of a chosen lateral
acceleration, braking before it and accelerating out of it within a friction circle
(g-g diagram), so that the car never brakes or drives hard while cornering hard.
SI units: m, rad, m/s, m/s^2; x, y in the world frame, heading from +x, left positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

STATION_STEP = 0.5
"""Spacing of the centre line's points [m]."""


@dataclass(frozen=True, slots=True)
class Straight:
    """A straight of a length [m]."""

    length: float


@dataclass(frozen=True, slots=True)
class Corner:
    """A corner: heading change [rad] (positive: a left-hand corner), radius [m].

    ``transition`` [m] is the length of each clothoid into and out of the arc; the
    heading change includes them.
    """

    angle: float
    radius: float
    transition: float = 40.0


Segment = Straight | Corner


def _curvature_profile(segments: list[Segment]) -> tuple[FloatArray, FloatArray]:
    """Stations [m] and curvature [1/m] of the centre line, STATION_STEP apart."""
    knots_s = [0.0]
    knots_k = [0.0]
    s = 0.0
    for segment in segments:
        if isinstance(segment, Straight):
            if segment.length < 0.0:
                raise ValueError(f"straight of negative length {segment.length:.1f} m")
            s += segment.length
            knots_s.append(s)
            knots_k.append(0.0)
            continue
        kappa = math.copysign(1.0 / segment.radius, segment.angle)
        arc = abs(segment.angle) * segment.radius - segment.transition
        if arc < 0.0:
            raise ValueError(f"corner of {math.degrees(segment.angle):.0f} deg is shorter "
                             f"than its transitions")
        for length, k in ((segment.transition, kappa), (arc, kappa), (segment.transition, 0.0)):
            s += length
            knots_s.append(s)
            knots_k.append(k)
    stations = np.arange(0.0, s, STATION_STEP)
    return stations, np.interp(stations, knots_s, knots_k)


def _integrate(stations: FloatArray, kappa: FloatArray) -> tuple[FloatArray, FloatArray,
                                                                  FloatArray]:
    """Heading [rad] and position [m] along the curvature profile (trapezoidal), from (0, 0)."""
    heading = np.concatenate(([0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(stations))))
    mid = heading[:-1] + 0.5 * np.diff(heading)
    step = np.diff(stations)
    x = np.concatenate(([0.0], np.cumsum(step * np.cos(mid))))
    y = np.concatenate(([0.0], np.cumsum(step * np.sin(mid))))
    return heading, x, y


class Track:
    """A closed centre line with its speed profile; stations wrap around the lap."""

    def __init__(
        self,
        segments: list[Segment],
        closing: tuple[int, int],
        *,
        corner_acceleration: float,
        braking: float = 6.0,
        acceleration: float = 3.0,
        power_speed: float = 50.0,
        top_speed: float = 60.0,
    ) -> None:
        """Segments of one lap; ``closing`` the indices of the two straights that close it.

        ``corner_acceleration`` [m/s^2] sets each corner's speed sqrt(a R); ``braking``
        and ``acceleration`` [m/s^2] are the longitudinal limits of the friction circle
        (acceleration falls as power_speed / u above ``power_speed`` [m/s]: the engine's
        power); ``top_speed`` [m/s] caps the straights.
        """
        turning = sum(s.angle for s in segments if isinstance(s, Corner))
        if abs(turning - 2.0 * math.pi) > 1e-6:
            raise ValueError(f"corners turn {math.degrees(turning):.1f} deg, a lap turns 360")
        segments = self._close(list(segments), closing)
        self.segments = segments
        self.station, self.curvature = _curvature_profile(segments)
        self.heading, self.x, self.y = _integrate(self.station, self.curvature)
        self.length = float(self.station[-1] + STATION_STEP)
        self.corner_acceleration = corner_acceleration
        self.speed = self._speed_profile(corner_acceleration, braking, acceleration, power_speed,
                                         top_speed)
        self.longitudinal_acceleration = self.speed * np.gradient(self.speed, self.station)

    @staticmethod
    def _close(segments: list[Segment], closing: tuple[int, int]) -> list[Segment]:
        """Lengthen the two closing straights so the lap ends where it starts."""
        for index in closing:
            if not isinstance(segments[index], Straight):
                raise ValueError(f"segment {index} is not a straight")

        stations, kappa = _curvature_profile(segments)
        stations = np.append(stations, stations[-1] + STATION_STEP)
        kappa = np.append(kappa, 0.0)
        _, x, y = _integrate(stations, kappa)
        gap = np.array([x[-1], y[-1]])
        # the gap is linear in the straights' lengths, along their headings
        headings = [sum(s.angle for s in segments[:i] if isinstance(s, Corner)) for i in closing]
        directions = np.array([[math.cos(h) for h in headings], [math.sin(h) for h in headings]])
        if abs(float(np.linalg.det(directions))) < 0.1:
            raise ValueError("closing straights must not be (nearly) parallel")
        change = np.linalg.solve(directions, -gap)
        lengths = []
        for index, c in zip(closing, change, strict=True):
            straight = segments[index]
            assert isinstance(straight, Straight)
            lengths.append(STATION_STEP * round((straight.length + float(c)) / STATION_STEP))
        closed = list(segments)
        for index, length in zip(closing, lengths, strict=True):
            if length < 0.0:
                raise ValueError(f"closing straight {index} would be {length:.1f} m long")
            closed[index] = Straight(length)
        return closed

    def _speed_profile(self, corner: float, braking: float, acceleration: float,
                       power_speed: float, top_speed: float) -> FloatArray:
        kappa = np.abs(self.curvature)
        limit = np.minimum(top_speed, np.sqrt(corner / np.maximum(kappa, 1e-9)))
        n = len(limit)
        speed = limit.copy()

        def available(v: float, k: float, longitudinal: float) -> float:
            lateral = v * v * k / corner
            return longitudinal * math.sqrt(max(0.0, 1.0 - lateral * lateral))

        # a forward (accelerating) and a backward (braking) pass, each twice around the lap
        # so that it wraps; braking only lowers speeds where the next one is lower, which
        # never breaks the acceleration limit, so one pair is the whole profile
        for i in range(2 * n):
            j, k = i % n, (i + 1) % n
            v = float(speed[j])
            a = min(acceleration, acceleration * power_speed / max(v, 1.0))
            speed[k] = min(speed[k], math.sqrt(v * v + 2.0 * available(v, kappa[j], a)
                                               * STATION_STEP))
        for i in range(2 * n, 0, -1):
            j, k = i % n, (i - 1) % n
            v = float(speed[j])
            speed[k] = min(speed[k], math.sqrt(v * v + 2.0 * available(v, kappa[j], braking)
                                               * STATION_STEP))
        return speed

    def _index(self, station: float) -> int:
        return round((station % self.length) / STATION_STEP) % len(self.station)

    def curvature_at(self, station: float) -> float:
        """Curvature [1/m] at a station [m] (wrapping around the lap)."""
        return float(self.curvature[self._index(station)])

    def heading_at(self, station: float) -> float:
        """Heading [rad] of the centre line at a station [m]."""
        return float(self.heading[self._index(station)])

    def speed_at(self, station: float) -> tuple[float, float]:
        """Target speed [m/s] and its acceleration along the profile [m/s^2] at a station [m]."""
        i = self._index(station)
        return float(self.speed[i]), float(self.longitudinal_acceleration[i])

    def locate(self, x: float, y: float, hint: float, reach: float = 60.0) -> float:
        """Station [m, unwrapped] of the centre line's point nearest (x, y), within
        ``reach`` [m] of the station ``hint`` (so laps and near passes never get mixed)."""
        steps = int(reach / STATION_STEP)
        base = round(hint / STATION_STEP)
        candidates = np.arange(base - steps, base + steps + 1)
        idx = candidates % len(self.station)
        d2 = (self.x[idx] - x) ** 2 + (self.y[idx] - y) ** 2
        return float(candidates[int(np.argmin(d2))] * STATION_STEP)

    def lateral_error(self, x: float, y: float, station: float) -> float:
        """How far [m] (x, y) lies right of the centre line at its station [m]."""
        i = self._index(station)
        psi = float(self.heading[i])
        return -(-(x - float(self.x[i])) * math.sin(psi) + (y - float(self.y[i])) * math.cos(psi))
