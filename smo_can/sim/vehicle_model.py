"""Planar two-track vehicle model with nonlinear tires, load transfer and road bank.

States (world X, Y [m], heading psi [rad], body u, v [m/s], yaw rate r
[rad/s], the four lagged tire slip angles [rad] and the filtered body
accelerations ax, ay [m/s^2] that drive load transfer). Integrated with a
fixed-step RK4. Deliberately richer than the observer's bicycle model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from smo_can.estimation.vehicle import GRAVITY, VehicleParameters
from smo_can.sim.tire import TireParameters

WHEELS = ("front_left", "front_right", "rear_left", "rear_right")


@dataclass(frozen=True, slots=True)
class SimVehicleParameters:
    """The simulated car (what an observer never sees in full)."""

    mass: float = 1650.0
    """Mass [kg]."""
    yaw_inertia: float = 2900.0
    """Yaw inertia [kg m^2]."""
    cg_to_front_axle: float = 1.20
    """[m]"""
    cg_to_rear_axle: float = 1.55
    """[m]"""
    track_front: float = 1.58
    """[m]"""
    track_rear: float = 1.58
    """[m]"""
    cg_height: float = 0.55
    """[m]"""
    steering_ratio: float = 16.0
    """[-]"""
    roll_stiffness_front_share: float = 0.55
    """Share of lateral load transfer taken by the front axle [-]."""
    load_transfer_time: float = 0.12
    """Lag of load transfer behind the accelerations (roll/pitch dynamics) [s]."""
    roll_gradient: float = 0.0
    """Body roll per lateral acceleration [rad/(m/s^2)], lagged by ``load_transfer_time``;
    the body-mounted accelerometer picks up g sin(roll). 0: a roll-free (compensated) cluster."""
    accelerometer_x: float = 0.0
    """Accelerometer position ahead of the CG [m]; it reads a_y + x r_dot."""
    drag_coefficient: float = 0.40
    """Aerodynamic drag F = k u^2 [N s^2/m^2]."""
    rolling_resistance: float = 0.012
    """Rolling resistance coefficient [-]."""
    drive: str = "rear"
    """Driven axle: "front", "rear" or "all"."""
    brake_front_share: float = 0.65
    """Front share of brake force [-]."""
    front_tire: TireParameters = field(default_factory=TireParameters)
    rear_tire: TireParameters = field(default_factory=TireParameters)

    def with_tires(self, **changes: float) -> SimVehicleParameters:
        """The same car with these :class:`TireParameters` fields set on both axles' tires."""
        return replace(self, front_tire=replace(self.front_tire, **changes),
                       rear_tire=replace(self.rear_tire, **changes))

    @property
    def wheelbase(self) -> float:
        """[m]"""
        return self.cg_to_front_axle + self.cg_to_rear_axle

    def static_axle_loads(self) -> tuple[float, float]:
        """Static front and rear axle loads [N]."""
        weight = self.mass * GRAVITY
        return weight * self.cg_to_rear_axle / self.wheelbase, weight * (
            self.cg_to_front_axle / self.wheelbase
        )

    def nominal_bicycle(self, mu: float = 1.0) -> VehicleParameters:
        """The bicycle parameters an engineer would put in the vehicle TOML (dry road)."""
        front_load, rear_load = self.static_axle_loads()
        return VehicleParameters(
            mass=self.mass,
            yaw_inertia=self.yaw_inertia,
            cg_to_front_axle=self.cg_to_front_axle,
            cg_to_rear_axle=self.cg_to_rear_axle,
            steering_ratio=self.steering_ratio,
            front_cornering_stiffness=2.0 * self.front_tire.cornering_stiffness(0.5 * front_load, mu),
            rear_cornering_stiffness=2.0 * self.rear_tire.cornering_stiffness(0.5 * rear_load, mu),
            roll_gradient=self.roll_gradient,
            accelerometer_x=self.accelerometer_x,
        )


@dataclass(slots=True)
class VehicleState:
    """The simulated state (see module docstring)."""

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    u: float = 0.0
    v: float = 0.0
    r: float = 0.0
    slip: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    ax: float = 0.0
    ay: float = 0.0

    def as_list(self) -> list[float]:
        """[x, y, heading, u, v, r, slip*4, ax, ay]."""
        return [self.x, self.y, self.heading, self.u, self.v, self.r, *self.slip, self.ax, self.ay]

    @classmethod
    def from_list(cls, values: list[float]) -> VehicleState:
        """Inverse of :meth:`as_list`."""
        x, y, heading, u, v, r = values[:6]
        return cls(x, y, heading, u, v, r, list(values[6:10]), values[10], values[11])


@dataclass(slots=True)
class Outputs:
    """Forces and measured quantities at one instant."""

    specific_force_x: float = 0.0
    """What a body-fixed longitudinal accelerometer measures [m/s^2]."""
    specific_force_y: float = 0.0
    """What a body-fixed lateral accelerometer measures [m/s^2]."""
    wheel_speed_mean: float = 0.0
    """Mean rolling speed of the unsteered rear wheels [m/s] (an ESC's reference speed)."""
    front_axle_force: float = 0.0
    """Front axle lateral force perpendicular to the wheels [N]."""
    rear_axle_force: float = 0.0
    """Rear axle lateral force [N]."""
    front_axle_slip: float = 0.0
    """Bicycle-equivalent front slip angle delta - (v + a r)/u [rad]."""
    rear_axle_slip: float = 0.0
    """Bicycle-equivalent rear slip angle -(v - b r)/u [rad]."""
    front_axle_peak_force: float = 0.0
    """Sum of the front tires' friction limits mu_eff Fz at their loads [N]."""
    rear_axle_peak_force: float = 0.0
    """Sum of the rear tires' friction limits mu_eff Fz at their loads [N]."""
    front_axle_total_force: float = 0.0
    """Sum of the front tires' |force| in the road plane, lateral and longitudinal [N]."""
    rear_axle_total_force: float = 0.0
    """Sum of the rear tires' |force| in the road plane [N]."""


def _ackermann(delta: float, wheelbase: float, track: float) -> tuple[float, float]:
    """Left and right road wheel angles [rad] for a mean angle delta [rad]."""
    if abs(delta) < 1e-9:
        return delta, delta
    t = math.tan(delta)
    return (
        math.atan(wheelbase * t / (wheelbase - 0.5 * track * t)),
        math.atan(wheelbase * t / (wheelbase + 0.5 * track * t)),
    )


class VehicleModel:
    """Two-track model; :meth:`derivative` is the ODE right-hand side."""

    def __init__(self, params: SimVehicleParameters) -> None:
        self.p = params
        a, b = params.cg_to_front_axle, params.cg_to_rear_axle
        self._positions = (
            (a, 0.5 * params.track_front),
            (a, -0.5 * params.track_front),
            (-b, 0.5 * params.track_rear),
            (-b, -0.5 * params.track_rear),
        )

    def _loads(self, ax: float, ay: float, bank: float) -> list[float]:
        p = self.p
        front, rear = p.static_axle_loads()
        cos_bank = math.cos(bank)
        front *= cos_bank
        rear *= cos_bank
        longitudinal = p.mass * ax * p.cg_height / p.wheelbase
        front -= longitudinal
        rear += longitudinal
        lateral = p.mass * ay * p.cg_height
        df = lateral * p.roll_stiffness_front_share / p.track_front
        dr = lateral * (1.0 - p.roll_stiffness_front_share) / p.track_rear
        # a positive (left) ay loads the right wheels
        loads = [0.5 * front - df, 0.5 * front + df, 0.5 * rear - dr, 0.5 * rear + dr]
        return [max(50.0, load) for load in loads]

    def derivative(
        self,
        s: list[float],
        road_wheel_angle: float,
        drive_force: float,
        brake_force: float,
        mu: float,
        bank: float,
        out: Outputs | None = None,
    ) -> list[float]:
        """d/dt of the state list for a road wheel angle [rad], forces [N], mu, bank [rad]."""
        p = self.p
        _, _, heading, u, v, r = s[:6]
        slips = s[6:10]
        ax_f, ay_f = s[10], s[11]
        loads = self._loads(ax_f, ay_f, bank)
        left, right = _ackermann(road_wheel_angle, p.wheelbase, p.track_front)
        angles = (left, right, 0.0, 0.0)
        if p.drive == "front":
            drive = (0.5, 0.5, 0.0, 0.0)
        elif p.drive == "rear":
            drive = (0.0, 0.0, 0.5, 0.5)
        else:
            drive = (0.25, 0.25, 0.25, 0.25)
        bf = p.brake_front_share
        brake_share = (0.5 * bf, 0.5 * bf, 0.5 * (1 - bf), 0.5 * (1 - bf))
        sum_fx = sum_fy = yaw_moment = 0.0
        front_lateral = rear_lateral = 0.0
        front_peak = rear_peak = front_total = rear_total = 0.0
        wheel_speed = 0.0
        d_slip = [0.0, 0.0, 0.0, 0.0]
        for i in range(4):
            x_i, y_i = self._positions[i]
            vx = u - r * y_i
            vy = v + r * x_i
            angle = angles[i]
            c, sn = math.cos(angle), math.sin(angle)
            vx_w = vx * c + vy * sn
            vy_w = -vx * sn + vy * c
            if i >= 2:
                wheel_speed += vx_w
            steady_slip = -math.atan2(vy_w, max(abs(vx_w), 0.5))
            tire = p.front_tire if i < 2 else p.rear_tire
            d_slip[i] = max(abs(vx_w), 1.0) / tire.relaxation_length * (steady_slip - slips[i])
            # brakes oppose the wheel's travel, smoothly through standstill
            fx_cmd = drive[i] * drive_force - brake_share[i] * brake_force * math.tanh(vx_w / 0.2)
            fy_w, fx_w = tire.lateral_force(slips[i], loads[i], mu, fx_cmd)
            fx_b = fx_w * c - fy_w * sn
            fy_b = fx_w * sn + fy_w * c
            sum_fx += fx_b
            sum_fy += fy_b
            yaw_moment += x_i * fy_b - y_i * fx_b
            if i < 2:
                front_lateral += fy_w
            else:
                rear_lateral += fy_w
            if out is not None:
                if i < 2:
                    front_peak += tire.peak_force(loads[i], mu)
                    front_total += math.hypot(fx_w, fy_w)
                else:
                    rear_peak += tire.peak_force(loads[i], mu)
                    rear_total += math.hypot(fx_w, fy_w)
        resistance = p.drag_coefficient * u * abs(u) + p.rolling_resistance * p.mass * GRAVITY * (
            math.tanh(u / 0.3)
        )
        fx_total = sum_fx - resistance
        ax = fx_total / p.mass  # specific force along x (road pitch is zero)
        ay = sum_fy / p.mass  # specific force along y
        du = ax + v * r
        dv = ay - u * r - GRAVITY * math.sin(bank)
        dr = yaw_moment / p.yaw_inertia
        if out is not None:
            out.specific_force_x = ax
            out.specific_force_y = ay
            out.wheel_speed_mean = 0.5 * wheel_speed
            out.front_axle_force = front_lateral
            out.rear_axle_force = rear_lateral
            out.front_axle_peak_force = front_peak
            out.rear_axle_peak_force = rear_peak
            out.front_axle_total_force = front_total
            out.rear_axle_total_force = rear_total
            speed = max(abs(u), 0.5)
            out.front_axle_slip = road_wheel_angle - (v + p.cg_to_front_axle * r) / speed
            out.rear_axle_slip = -(v - p.cg_to_rear_axle * r) / speed
        tau = p.load_transfer_time
        return [
            u * math.cos(heading) - v * math.sin(heading),
            u * math.sin(heading) + v * math.cos(heading),
            r,
            du,
            dv,
            dr,
            *d_slip,
            (ax - ax_f) / tau,
            (ay - ay_f) / tau,
        ]

    def rk4_step(
        self,
        s: list[float],
        h: float,
        road_wheel_angle: float,
        drive_force: float,
        brake_force: float,
        mu: float,
        bank: float,
    ) -> list[float]:
        """One RK4 step of length h [s] with inputs held over the step."""
        args = (road_wheel_angle, drive_force, brake_force, mu, bank)
        k1 = self.derivative(s, *args)
        k2 = self.derivative([x + 0.5 * h * k for x, k in zip(s, k1, strict=True)], *args)
        k3 = self.derivative([x + 0.5 * h * k for x, k in zip(s, k2, strict=True)], *args)
        k4 = self.derivative([x + h * k for x, k in zip(s, k3, strict=True)], *args)
        return [
            x + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
            for x, a, b, c, d in zip(s, k1, k2, k3, k4, strict=True)
        ]
