"""Geared permanent-magnet DC motor (paper eq. 2-3)."""

from __future__ import annotations

from dataclasses import dataclass, fields

from edrm._validation import require_non_negative, require_positive


@dataclass(frozen=True, kw_only=True)
class DCMotor:
    """A geared permanent-magnet DC motor driving one joint.

    Electrical and mechanical equations (motor side, transmission ``q' = r theta'``, eq. 3)::

        L i' + R i + Kb theta' = u
        Km i = Jm theta'' + B theta' + r tau_l

    ``L = 0`` gives the paper's quasi-static model (eq. 2); ``L > 0`` makes the armature
    current a state.

    Parameters
    ----------
    R : float
        Armature resistance, ohm (> 0).
    L : float
        Armature inductance, H (>= 0; the paper takes 0).
    Km : float
        Torque constant, N m/A (> 0).
    Kb : float
        Back-EMF constant, V s/rad (> 0).
    Jm : float
        Rotor (plus gear) inertia, kg m^2 (>= 0).
    B : float
        Motor-side viscous friction, N m s/rad (>= 0).
    r : float
        Transmission ratio ``q' / theta'`` (> 0; 0.01 is a 100:1 reduction).

    Notes
    -----
    In SI units an ideal machine has ``Km = Kb`` (the same flux linkage makes torque and
    back-EMF); with ``Km != Kb`` the model is not energy-conserving, which the power-balance
    check would show. Defaults are the paper's motor data (section 4): R = 1 ohm, Jm = 1e-6 kg m^2,
    Km = Kb = 0.03, B = 1e-4 N m s/rad, r = 0.01, L = 0.
    """

    R: float = 1.0
    L: float = 0.0
    Km: float = 0.03
    Kb: float = 0.03
    Jm: float = 1e-6
    B: float = 1e-4
    r: float = 0.01

    def __post_init__(self) -> None:
        for name in ("R", "Km", "Kb", "r"):
            object.__setattr__(self, name, require_positive(f"motors.{name}", getattr(self, name)))
        for name in ("L", "Jm", "B"):
            object.__setattr__(self, name, require_non_negative(f"motors.{name}", getattr(self, name)))

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the scalar parameters that a nominal-model factor may scale."""
        return tuple(f.name for f in fields(cls))

    @property
    def electrical_time_constant(self) -> float:
        """``L / R``, s (0 for the quasi-static model)."""
        return self.L / self.R
