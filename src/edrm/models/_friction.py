"""Joint friction ``F(q')`` (folded into Cbar in the paper's eq. 5)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from edrm._validation import as_vector, require_positive


@dataclass(frozen=True, kw_only=True)
class JointFriction:
    """Viscous plus (smoothed) Coulomb friction at the joints, link side.

    ``F(q') = viscous * q' + coulomb * tanh(q' / velocity_scale)``

    The Coulomb term is smoothed by ``tanh`` because a fixed-step integrator cannot resolve a
    discontinuous sign function; ``velocity_scale`` sets the width of the transition.

    Parameters
    ----------
    viscous : array_like, shape (n,)
        Viscous coefficients, N m s/rad (>= 0). Default: zero (off).
    coulomb : array_like, shape (n,)
        Coulomb friction levels, N m (>= 0). Default: zero (off).
    velocity_scale : float
        Smoothing speed of the Coulomb term, rad/s (> 0).
    """

    viscous: np.ndarray = field(default_factory=lambda: np.zeros(2))
    coulomb: np.ndarray = field(default_factory=lambda: np.zeros(2))
    velocity_scale: float = 0.01

    def __post_init__(self) -> None:
        n = np.size(self.viscous)
        object.__setattr__(self, "viscous", as_vector("friction.viscous", self.viscous, n, non_negative=True))
        object.__setattr__(self, "coulomb", as_vector("friction.coulomb", self.coulomb, n, non_negative=True))
        object.__setattr__(self, "velocity_scale", require_positive("friction.velocity_scale", self.velocity_scale))

    @property
    def is_zero(self) -> bool:
        """True when both coefficients vanish (friction off)."""
        return not (np.any(self.viscous) or np.any(self.coulomb))

    def torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque, shape ``(n,)``, N m, opposing ``q'`` (rad/s)."""
        return self.viscous * qd + self.coulomb * np.tanh(qd / self.velocity_scale)

    @classmethod
    def none(cls, n_joints: int) -> JointFriction:
        """Friction switched off for ``n_joints`` joints."""
        return cls(viscous=np.zeros(n_joints), coulomb=np.zeros(n_joints))
