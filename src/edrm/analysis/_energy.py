"""Power balance of the electrically driven arm: a physics check of the model and the integrator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edrm.models import ElectricallyDrivenArm


@dataclass(frozen=True, kw_only=True)
class PowerBalance:
    """The terms of ``u . i = R i^2 + friction + load power + dE/dt`` at one instant, all in W.

    Attributes
    ----------
    electrical_input : float
        ``sum_j u_j i_j``.
    copper_loss : float
        ``sum_j R_j i_j^2``.
    friction_loss : float
        Motor viscous friction ``sum_j B_j theta'_j^2`` plus joint friction ``F(q') . q'``.
    load_power : float
        Power delivered to the external load, ``T_l(t) . q'``.
    stored_energy_rate : float
        ``dE/dt`` of kinetic (links, rotors), potential and magnetic energy, from the exact
        state derivative.
    """

    electrical_input: float
    copper_loss: float
    friction_loss: float
    load_power: float
    stored_energy_rate: float

    @property
    def residual(self) -> float:
        """Input minus all outputs; zero for a consistent model."""
        return self.electrical_input - self.copper_loss - self.friction_loss - self.load_power - self.stored_energy_rate


def _stored_energy_gradient(plant: ElectricallyDrivenArm, x: np.ndarray) -> np.ndarray:
    # dE/dx: the q-part of the kinetic energy by a central difference of D(q), the potential part by
    # g(q), the velocity and current parts in closed form.
    n = plant.n_joints
    q, qd, current = plant.split_state(x)
    gradient = np.zeros_like(x)
    eps = 1e-6
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = eps
        d_mass = (plant.arm.mass_matrix(q + dq) - plant.arm.mass_matrix(q - dq)) / (2 * eps)
        gradient[j] = 0.5 * qd @ d_mass @ qd
    gradient[:n] += plant.arm.gravity_torque(q)
    gradient[n : 2 * n] = plant.reflected_inertia(q) @ qd
    if current is not None:
        gradient[2 * n :] = plant.L * current
    return gradient


def power_balance(plant: ElectricallyDrivenArm, t: float, x: np.ndarray, u: np.ndarray) -> PowerBalance:
    """Evaluate the power balance of ``plant`` at state ``x`` (shape (state_size,)) under voltages ``u`` (V).

    The stored-energy rate is ``grad E(x) . f(t, x, u)``; the gradient's inertia term uses a
    central difference of ``D(q)`` (truncation error ~1e-12 relative), everything else is exact.
    """
    _, qd, _ = plant.split_state(x)
    current = plant.current(x, u)
    motor_speed = qd / plant.r
    rate = float(_stored_energy_gradient(plant, x) @ plant.derivative(t, x, u))
    return PowerBalance(
        electrical_input=float(u @ current),
        copper_loss=float(np.sum(plant.R * current**2)),
        friction_loss=float(np.sum(plant.B * motor_speed**2) + plant.friction_torque(qd) @ qd),
        load_power=float(plant.load.torque(t) @ qd),
        stored_energy_rate=rate,
    )
