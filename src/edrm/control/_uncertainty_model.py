"""The uncertainty model (paper eq. 24-33) and the design of the corrective gains ``mu``.

Everything here is per task axis: the paper's ``a0``, ``a1`` and ``mu`` are block diagonal, so
each axis has its own scalar ``a0``, ``a1`` and gain row ``mu = [mu_0 ... mu_(p-1) | mu_w1 mu_w2]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from edrm.errors import ConfigError


def _alpha_vector(alpha: ArrayLike) -> np.ndarray:
    vector = np.atleast_1d(np.asarray(alpha, dtype=float))
    if vector.ndim != 1 or vector.size < 1:
        raise ConfigError(f"controller.alpha: {alpha!r} is not allowed; p >= 1 real coefficients are required")
    if not np.all(np.isfinite(vector)):
        raise ConfigError(f"controller.alpha: {alpha!r} is not allowed; the coefficients must be finite")
    return vector


def uncertainty_model_matrices(a0: float, a1: float, alpha: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``Lambda`` and ``Psi`` of the transformed error system ``Z' = Lambda Z + Psi theta`` (eq. 30-31).

    Parameters
    ----------
    a0, a1 : float
        This axis's outer-loop gains (eq. 14), 1/s^2 and 1/s.
    alpha : sequence of float, length p
        ``alpha_1 ... alpha_p`` of ``a(s) = s^p - alpha_1 s^(p-1) - ... - alpha_p`` (eq. 28).

    Returns
    -------
    Lambda : numpy.ndarray, shape (p + 2, p + 2)
    Psi : numpy.ndarray, shape (p + 2, 1)

    Notes
    -----
    ``Z = [y, y', ..., y^(p-1), wp]`` (eq. 29) with ``wp = a(d/dt) [xi; xi']``; the row of
    ``y^(p-1)`` is ``[alpha_p ... alpha_1 | C]`` (eq. 25) and ``wp' = A wp + B theta`` (eq. 24).
    """
    alphas = _alpha_vector(alpha)
    p = alphas.size
    size = p + 2
    lam = np.zeros((size, size))
    for row in range(p - 1):
        lam[row, row + 1] = 1.0
    lam[p - 1, :p] = alphas[::-1]
    lam[p - 1, p] = 1.0  # C = [1, 0] picks xi from wp
    lam[p:, p:] = [[0.0, 1.0], [-a0, -a1]]
    psi = np.zeros((size, 1))
    psi[-1, 0] = a0
    return lam, psi


def corrective_filter_matrices(alpha: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """State matrices of the filter ``1 / a(s)`` in controllable companion form.

    The realisation of docs/design.md section 3 feeds the task error ``xi`` of one axis into
    ``w' = A_f w + B_f xi``; the corrective term is then
    ``V' = -mu_w1 xi - mu_w2 xi' - [mu_0 ... mu_(p-1)] w``, since
    ``[mu_0 ... mu_(p-1)] w = (mu_0 + mu_1 s + ... + mu_(p-1) s^(p-1)) / a(s) xi``.

    Returns
    -------
    A_f : numpy.ndarray, shape (p, p)
    B_f : numpy.ndarray, shape (p,)
    """
    alphas = _alpha_vector(alpha)
    p = alphas.size
    a_f = np.zeros((p, p))
    for row in range(p - 1):
        a_f[row, row + 1] = 1.0
    a_f[p - 1, :] = alphas[::-1]
    b_f = np.zeros(p)
    b_f[-1] = 1.0
    return a_f, b_f


def closed_loop_matrix(a0: float, a1: float, alpha: ArrayLike, mu: ArrayLike) -> np.ndarray:
    """``Lambda - Psi mu`` of eq. (33), shape (p + 2, p + 2)."""
    lam, psi = uncertainty_model_matrices(a0, a1, alpha)
    gains = np.asarray(mu, dtype=float).reshape(1, -1)
    if gains.shape[1] != lam.shape[0]:
        raise ConfigError(
            f"controller.gains.mu: {np.ravel(mu).tolist()!r} is not allowed; p + 2 = {lam.shape[0]} gains are required"
        )
    return lam - psi @ gains


def _require_controllable(lam: np.ndarray, psi: np.ndarray, alpha: np.ndarray) -> None:
    import control  # python-control loads scipy.signal and matplotlib: only gain design needs it

    if np.linalg.matrix_rank(control.ctrb(lam, psi)) < lam.shape[0]:
        raise ConfigError(
            f"controller.alpha: {alpha.tolist()!r} makes (Lambda, Psi) uncontrollable, so no mu can place all poles"
        )


def lqr_gains(a0: float, a1: float, alpha: ArrayLike, *, state_weight: ArrayLike, input_weight: float) -> np.ndarray:
    """Corrective gains ``mu`` minimising ``integral Z^T Q Z + R theta^2`` (python-control ``lqr``).

    Parameters
    ----------
    a0, a1, alpha
        As in :func:`uncertainty_model_matrices`.
    state_weight : sequence of float, length p + 2
        Diagonal of ``Q`` (>= 0).
    input_weight : float
        ``R`` (> 0).

    Returns
    -------
    numpy.ndarray, shape (p + 2,)
    """
    alphas = _alpha_vector(alpha)
    lam, psi = uncertainty_model_matrices(a0, a1, alphas)
    weights = np.asarray(state_weight, dtype=float)
    if weights.shape != (lam.shape[0],) or np.any(weights < 0) or not np.all(np.isfinite(weights)):
        raise ConfigError(
            f"controller.gains.q_diagonal: {np.ravel(state_weight).tolist()!r} is not allowed; "
            f"p + 2 = {lam.shape[0]} finite values >= 0 are required"
        )
    if not (np.isfinite(input_weight) and input_weight > 0):
        raise ConfigError(f"controller.gains.r_weight: {input_weight!r} is not allowed; it must be > 0")
    _require_controllable(lam, psi, alphas)
    import control

    gain, _, _ = control.lqr(lam, psi, np.diag(weights), np.array([[float(input_weight)]]))
    return np.asarray(gain, dtype=float).ravel()


def place_gains(a0: float, a1: float, alpha: ArrayLike, *, poles: ArrayLike) -> np.ndarray:
    """Corrective gains ``mu`` that put the eigenvalues of ``Lambda - Psi mu`` at ``poles``.

    Parameters
    ----------
    a0, a1, alpha
        As in :func:`uncertainty_model_matrices`.
    poles : sequence of complex, length p + 2
        Desired closed-loop poles, 1/s; complex ones in conjugate pairs.

    Returns
    -------
    numpy.ndarray, shape (p + 2,)
    """
    alphas = _alpha_vector(alpha)
    lam, psi = uncertainty_model_matrices(a0, a1, alphas)
    wanted = np.asarray(poles, dtype=complex).ravel()
    as_pairs = [[float(p.real), float(p.imag)] for p in wanted]  # as a scenario file writes them
    if wanted.size != lam.shape[0]:
        raise ConfigError(
            f"controller.gains.poles: {as_pairs!r} is not allowed; p + 2 = {lam.shape[0]} poles are required"
        )
    if not np.allclose(np.sort_complex(wanted), np.sort_complex(wanted.conj())):
        raise ConfigError(
            f"controller.gains.poles: {as_pairs!r} is not allowed; complex poles must come in conjugate pairs"
        )
    _require_controllable(lam, psi, alphas)
    # Single input: the gain is unique, and Ackermann's formula gives it to round-off for these
    # small systems, also for repeated or clustered poles, where the robust (Tits-Yang) algorithm
    # of control.place refuses or silently loses accuracy.
    import control

    gain = control.acker(lam, psi, wanted)
    return np.asarray(gain, dtype=float).ravel()
