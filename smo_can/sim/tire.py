"""Tire force model: Pacejka Magic Formula lateral force with a friction ellipse."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TireParameters:
    """Magic Formula lateral tire (per tire)."""

    stiffness_peak: float = 85000.0
    """Largest cornering stiffness over load [N/rad] (at load = stiffness_load)."""
    stiffness_load: float = 7000.0
    """Load at which cornering stiffness peaks [N]."""
    shape: float = 1.3
    """Magic Formula C [-]."""
    curvature: float = -0.6
    """Magic Formula E [-]."""
    load_sensitivity: float = 0.12
    """Drop of the friction coefficient per unit of load above nominal [-]."""
    nominal_load: float = 4000.0
    """Load of the friction coefficient's nominal value [N]."""
    relaxation_length: float = 0.45
    """Lateral relaxation length [m]."""
    low_mu_stiffness_factor: float = 0.35
    """Fraction of cornering stiffness lost going from mu = 1 to mu = 0 [-]."""
    grip: float = 1.0
    """The tire's friction on a road of friction mu, relative to mu [-]: 1 for a road
    tire, about 1.1-1.2 for a performance tire on dry asphalt (the same linear-range
    stiffness, a higher limit)."""

    def cornering_stiffness(self, load: float, mu: float) -> float:
        """Linear-range cornering stiffness [N/rad] at a load [N] on a road of friction mu."""
        k = self.stiffness_peak * math.sin(2.0 * math.atan(load / self.stiffness_load))
        return k * (1.0 - self.low_mu_stiffness_factor * max(0.0, 1.0 - mu))

    def peak_force(self, load: float, mu: float) -> float:
        """Friction limit mu_eff * Fz [N] with load sensitivity."""
        sensitivity = 1.0 - self.load_sensitivity * (load / self.nominal_load - 1.0)
        return self.grip * mu * load * max(0.5, sensitivity)

    def lateral_force(
        self, slip_angle: float, load: float, mu: float, longitudinal_force: float
    ) -> tuple[float, float]:
        """(lateral force, achievable longitudinal force) [N] for a slip angle [rad].

        The longitudinal force is limited to the friction circle and the
        lateral force shrinks with it (friction ellipse), so braking or
        driving in a turn loses lateral grip.
        """
        if load <= 0.0:
            return 0.0, 0.0
        peak = self.peak_force(load, mu)
        stiffness = self.cornering_stiffness(load, mu)
        c = self.shape
        b = stiffness / (c * peak)
        x = b * slip_angle
        force = peak * math.sin(c * math.atan(x - self.curvature * (x - math.atan(x))))
        limit = 0.98 * peak
        fx = limit if longitudinal_force > limit else -limit if longitudinal_force < -limit else (
            longitudinal_force
        )
        ratio = fx / peak
        return force * math.sqrt(max(0.0, 1.0 - ratio * ratio)), fx
