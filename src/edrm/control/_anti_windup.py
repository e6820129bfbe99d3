"""Anti-windup: what the controllers' integrating and estimating states do while the drive saturates.

Saturation acts per motor, on the voltages ``u``; the controllers' states live per task axis. Every
controller here commands a task acceleration ``v'`` through the nominal inner loop (eq. 11),
``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat``, so the voltages the drive actually applied, ``u_s``,
correspond to the task acceleration

    v'_s = v'_c + J Dbar_hat^-1 (u_s - u_c)

(the inner loop read backwards; ``u_c``, ``v'_c`` the commanded ones). The shortfall ``v'_s - v'_c`` (m/s^2,
per task axis) is what the states are told, in the form each one understands (``docs/concepts/anti-windup.md``):

``"back-calculation"``
    An integrating filter is driven back towards the command the drive achieved, at the rate ``1 / T_t``
    (``tracking_time`` ``T_t``); for an observer or an estimator, the achieved input replaces the commanded one.
``"conditional"``
    An integrating state keeps its value on an axis whose command the drive did not achieve whenever its update
    would move the command further from what was achieved (conditional integration, "clamping"); an observer or
    an estimator takes the achieved input, as with back-calculation.
``"none"``
    The states run on as if the commanded voltages had been applied (the paper's controller as published).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from edrm.errors import ConfigError
from edrm.models import ElectricallyDrivenArm

AntiWindupMode = Literal["none", "conditional", "back-calculation"]
#: The allowed names, in the order the docs list them.
ANTI_WINDUP_MODES: tuple[str, ...] = ("back-calculation", "conditional", "none")
#: The default of ``controller.anti_windup`` (the reasons: ``docs/concepts/anti-windup.md``).
DEFAULT_ANTI_WINDUP: AntiWindupMode = "back-calculation"
#: The default tracking time ``T_t`` of back-calculation, s.
DEFAULT_TRACKING_TIME = 0.01
#: The modes as the laws' numeric functions take them (``windup`` arguments): NONE also on a sample the limits did
#: not change and for a controller with no state that can wind up.
WINDUP_NONE, WINDUP_BACK_CALCULATION, WINDUP_CONDITIONAL = 0, 1, 2


@dataclass(frozen=True)
class AntiWindup:
    """How a controller's states react to saturation of the drive.

    Attributes
    ----------
    mode : str
        ``"back-calculation"``, ``"conditional"`` or ``"none"`` (see the module docstring).
    tracking_time : float
        ``T_t`` of back-calculation, s (> 0): the time constant with which an integrating state is pulled
        back to what the drive achieved (its poles under saturation are all at ``-1 / T_t``).
    """

    mode: AntiWindupMode = DEFAULT_ANTI_WINDUP
    tracking_time: float = DEFAULT_TRACKING_TIME

    def __post_init__(self) -> None:
        if self.mode not in ANTI_WINDUP_MODES:
            raise ConfigError(
                f"controller.anti_windup: {self.mode!r} is not allowed; use one of "
                f"{', '.join(repr(m) for m in ANTI_WINDUP_MODES)}"
            )
        time = self.tracking_time
        if isinstance(time, bool) or not isinstance(time, (int, float)) or not (np.isfinite(time) and time > 0):
            raise ConfigError(
                f"controller.anti_windup_time: {time!r} is not allowed; a time constant in s, finite and > 0, is "
                "required"
            )

    @property
    def active(self) -> bool:
        return self.mode != "none"


class InnerLoopState(NamedTuple):
    """What the inner loop (eq. 11) was evaluated at: what reading it backwards needs.

    Attributes
    ----------
    t : float
        Time, s.
    q, qd : numpy.ndarray, shape (n,)
        The measured joint angles (rad) and speeds (rad/s) the controller used.
    jacobian : numpy.ndarray, shape (m, n)
        ``J(q)`` of the nominal model.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    jacobian: np.ndarray


def task_acceleration_shortfall(
    model: ElectricallyDrivenArm, inner: InnerLoopState | None, commanded: np.ndarray, applied: np.ndarray
) -> np.ndarray:
    """``v'_s - v'_c = J Dbar_hat^-1 (u_s - u_c)``, shape (m,), m/s^2: the task acceleration the drive fell short by.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal model of the inner loop.
    inner : InnerLoopState
        Where the controller evaluated it (``ControlEvaluation.inner``).
    commanded, applied : numpy.ndarray, shape (n,)
        ``u_c`` and ``u_s``, V.
    """
    if inner is None:
        raise ConfigError(
            "controller: this controller's evaluation carries no inner-loop state, which anti-windup needs; "
            "set controller.anti_windup = 'none'"
        )
    return inner.jacobian @ np.linalg.solve(model.Dbar(inner.q), applied - commanded)


def back_calculation_gains(filter_matrix: np.ndarray, output_gains: np.ndarray, tracking_time: float) -> np.ndarray:
    """``K`` (shape (p,)) that puts every eigenvalue of ``A_f - K mu_f`` at ``-1 / T_t``.

    Under a saturation that does not depend on the filter's states, back-calculation makes the filter
    ``w' = A_f w + B_f xi - K (V'_s - V'_c)`` with ``V'_c = ... - mu_f w``, i.e. ``w' = (A_f - K mu_f) w + ...``:
    a designed, stable matrix whatever ``a(s)`` is, also when the uncertainty model (28) is itself unstable
    (``alpha_1 > 0``), so the states stay bounded for bounded inputs. ``K`` is the observer-form pole placement
    (Ackermann's formula on ``(A_f^T, mu_f^T)``).

    Parameters
    ----------
    filter_matrix : numpy.ndarray, shape (p, p)
        ``A_f`` of the filter ``1 / a(s)`` (companion form).
    output_gains : numpy.ndarray, shape (p,)
        ``mu_f = [mu_0 ... mu_(p-1)]``, how the filter's states enter ``V'`` (with a minus sign).
    tracking_time : float
        ``T_t``, s.

    Raises
    ------
    ConfigError
        When ``(A_f, mu_f)`` is not observable (``mu_0 + mu_1 s + ... + mu_(p-1) s^(p-1)`` and ``a(s)`` share a root,
        e.g. all of ``mu_f`` zero): then no ``K`` moves every pole, and conditional integration is the choice.
    """
    p = filter_matrix.shape[0]
    observability = np.vstack([output_gains @ np.linalg.matrix_power(filter_matrix, k) for k in range(p)])
    scale = max(1.0, float(np.max(np.abs(observability))))
    if np.linalg.matrix_rank(observability, tol=1e-12 * scale) < p:
        raise ConfigError(
            f"controller.anti_windup: 'back-calculation' cannot move the corrective filter's poles: its gains "
            f"mu_0 .. mu_(p-1) = {output_gains.tolist()!r} do not observe every state of 1 / a(s); use "
            "controller.anti_windup = 'conditional'"
        )
    # Ackermann (dual form): K = phi(A_f) O^-1 e_p, phi(s) = (s + 1 / T_t)^p, O the observability matrix
    pole = -1.0 / tracking_time
    coefficients = np.poly(np.full(p, pole))  # s^p + c_1 s^(p-1) + ... + c_p
    phi = sum(c * np.linalg.matrix_power(filter_matrix, p - k) for k, c in enumerate(coefficients))
    unit = np.zeros(p)
    unit[-1] = 1.0
    return np.asarray(phi @ np.linalg.solve(observability, unit), dtype=float)


def holds(shortfall: np.ndarray, command_change: np.ndarray) -> np.ndarray:
    """Conditional integration: per axis, whether the states keep their value (shape (m,), bool).

    An axis holds when the drive did not achieve its command (``shortfall != 0``) and the states' update would
    change the command away from what was achieved (``command_change`` of the opposite sign).
    """
    return (shortfall != 0.0) & (command_change * shortfall < 0.0)
