"""Tests of the controller: uncertainty model, gain design, realisation and the paper's claims.

Evidence, strongest first: closed-form matrices and eigenvalues (docs/design.md section 3), round trips
(designed poles = eigenvalues, LQR gain = the CARE's), an independent linear simulation of the
error system (19) with the realisation, identities between the joint and task forms of the inner
loop (eq. 9-11), and the paper's simulation claims (section 4).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import linear_sum_assignment

import edrm
from edrm.analysis import analyze_axis
from edrm.control import (
    ReferenceSample,
    TaskSpaceRobustController,
    closed_loop_matrix,
    corrective_filter_matrices,
    lqr_gains,
    place_gains,
    uncertainty_model_matrices,
)
from edrm.errors import ConfigError

A0, A1 = 8000.0, 80.0
PAPER_MU = np.array([236.465, 5.6916, 0.0245])
#: eigenvalues of Lambda - Psi mu for the paper's gains (docs/design.md section 3)
PAPER_EIGENVALUES = np.array([-43.59 + 0j, -116.21 + 172.91j, -116.21 - 172.91j])


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _matched_error(computed: np.ndarray, wanted: np.ndarray) -> float:
    """Largest distance between two multisets of complex numbers under the best matching."""
    computed = np.asarray(computed, dtype=complex).ravel()
    wanted = np.asarray(wanted, dtype=complex).ravel()
    assert computed.size == wanted.size
    cost = np.abs(computed[:, None] - wanted[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(np.max(cost[rows, cols]))


def _realisation_matrix(a0: float, a1: float, alpha, mu) -> np.ndarray:
    """State matrix of the error system (19), eta = 0, closed by the realisation of docs/design.md section 3.

    State ``[xi, xi', w]`` (one axis): ``xi'' = -a0 xi - a1 xi' + a0 V'``,
    ``V' = -mu_w1 xi - mu_w2 xi' - [mu_0 .. mu_(p-1)] w``, ``w' = A_f w + B_f xi``.
    """
    a_f, b_f = corrective_filter_matrices(alpha)
    p = a_f.shape[0]
    mu = np.asarray(mu, dtype=float)
    matrix = np.zeros((p + 2, p + 2))
    matrix[0, 1] = 1.0
    matrix[1, 0] = -a0 - a0 * mu[p]
    matrix[1, 1] = -a1 - a0 * mu[p + 1]
    matrix[1, 2:] = -a0 * mu[:p]
    matrix[2:, 0] = b_f
    matrix[2:, 2:] = a_f
    return matrix


def _error_system_response(a0, a1, alpha, mu, eta, t_end, *, corrective=True, t_eval=None):
    """Simulate ``xi'' + a1 xi' + a0 xi = a0 V' + eta(t)`` with the realisation, from rest."""
    if corrective:
        matrix = _realisation_matrix(a0, a1, alpha, mu)
    else:
        p = np.atleast_1d(alpha).size
        matrix = _realisation_matrix(a0, a1, alpha, np.zeros(p + 2))
    size = matrix.shape[0]

    def rhs(t, y):
        dy = matrix @ y
        dy[1] += eta(t)
        return dy

    return solve_ivp(
        rhs, (0.0, t_end), np.zeros(size), method="DOP853", rtol=1e-12, atol=1e-15, t_eval=t_eval, dense_output=False
    )


def _paper_controller(*, alpha=(0.0,), mu=PAPER_MU, corrective: bool = True) -> TaskSpaceRobustController:
    """The paper's controller on the ``paper`` preset's nominal model with any ``alpha`` and ``mu``.

    Built directly, not from a scenario: a scenario refuses gains whose design (eq. 33) is not
    stable, and the algebra checked with these controllers holds for any gains.
    """
    nominal = edrm.scenarios.paper().build().nominal
    return TaskSpaceRobustController(
        model=nominal,
        a0=[A0, A0],
        a1=[A1, A1],
        alpha=list(alpha),
        mu=np.asarray(mu, dtype=float),
        corrective=corrective,
    )


# --------------------------------------------------------------------------------------------
# 1. Lambda and Psi (eq. 30-31)
# --------------------------------------------------------------------------------------------
def test_uncertainty_model_p1_alpha0_is_the_papers():
    lam, psi = uncertainty_model_matrices(A0, A1, [0.0])
    np.testing.assert_array_equal(lam, [[0, 1, 0], [0, 0, 1], [0, -A0, -A1]])
    np.testing.assert_array_equal(psi, [[0], [0], [A0]])
    assert psi.shape == (3, 1)


def test_uncertainty_model_p2_structure():
    # Z = [y, y', wp]; row of y' (the last y row): [alpha_2, alpha_1 | C = (1, 0)]; wp' = A wp + B theta
    a0, a1, alpha1, alpha2 = 500.0, 30.0, 1.5, -7.0
    lam, psi = uncertainty_model_matrices(a0, a1, [alpha1, alpha2])
    expected = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [alpha2, alpha1, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, -a0, -a1],
        ]
    )
    np.testing.assert_array_equal(lam, expected)
    np.testing.assert_array_equal(psi, [[0], [0], [0], [a0]])


def test_uncertainty_model_p3_structure():
    alpha = [2.0, -3.0, 5.0]
    lam, psi = uncertainty_model_matrices(A0, A1, alpha)
    assert lam.shape == (5, 5) and psi.shape == (5, 1)
    np.testing.assert_array_equal(lam[0], [0, 1, 0, 0, 0])
    np.testing.assert_array_equal(lam[1], [0, 0, 1, 0, 0])
    np.testing.assert_array_equal(lam[2], [5.0, -3.0, 2.0, 1.0, 0.0])  # alpha_p .. alpha_1 | C
    np.testing.assert_array_equal(lam[3:, :3], 0.0)
    np.testing.assert_array_equal(lam[3:, 3:], [[0, 1], [-A0, -A1]])
    np.testing.assert_array_equal(psi.ravel(), [0, 0, 0, 0, A0])


def test_lambda_open_loop_polynomial_is_a_times_reference_polynomial():
    # det(sI - Lambda) = a(s) (s^2 + a1 s + a0): the chain of y is driven by C wp through 1/a(s)
    alpha = [1.0, -4.0]
    lam, _ = uncertainty_model_matrices(A0, A1, alpha)
    a_poly = np.concatenate(([1.0], -np.asarray(alpha)))  # s^p - alpha_1 s^(p-1) - ... - alpha_p
    np.testing.assert_allclose(np.poly(lam), np.polymul(a_poly, [1.0, A1, A0]), rtol=1e-9, atol=1e-6)


def test_corrective_filter_is_one_over_a():
    alpha = [0.5, -9.0, 2.0]
    a_f, b_f = corrective_filter_matrices(alpha)
    a_poly = np.concatenate(([1.0], -np.asarray(alpha)))
    np.testing.assert_allclose(np.poly(a_f), a_poly, rtol=1e-12, atol=1e-12)
    # transfer function from xi to w_1 is 1 / a(s): check at a test frequency
    s = 0.3 + 2.0j
    w = np.linalg.solve(s * np.eye(3) - a_f, b_f)
    np.testing.assert_allclose(w[0], 1.0 / np.polyval(a_poly, s), rtol=1e-12)
    np.testing.assert_allclose(w, [s**k / np.polyval(a_poly, s) for k in range(3)], rtol=1e-12)


@pytest.mark.parametrize("alpha", [[], [[0.0]], [np.nan], [np.inf, 0.0]])
def test_bad_alpha_raises(alpha):
    with pytest.raises(ConfigError):
        uncertainty_model_matrices(A0, A1, alpha)


# --------------------------------------------------------------------------------------------
# 2. The paper's gains: eigenvalues, Lyapunov matrix, ultimate bound (eq. 33-37)
# --------------------------------------------------------------------------------------------
def test_paper_gains_eigenvalues():
    eigenvalues = np.linalg.eigvals(closed_loop_matrix(A0, A1, [0.0], PAPER_MU))
    assert _matched_error(eigenvalues, PAPER_EIGENVALUES) < 0.01


def test_closed_loop_matrix_is_lambda_minus_psi_mu():
    lam, psi = uncertainty_model_matrices(A0, A1, [0.0])
    np.testing.assert_array_equal(closed_loop_matrix(A0, A1, [0.0], PAPER_MU), lam - psi @ PAPER_MU[None, :])
    with pytest.raises(ConfigError):
        closed_loop_matrix(A0, A1, [0.0], [1.0, 2.0])


def test_analyze_paper_scenario_both_axes():
    axes = edrm.analyze(edrm.scenarios.paper())
    assert len(axes) == 2
    closed = closed_loop_matrix(A0, A1, [0.0], PAPER_MU)
    for axis in axes:
        assert axis.is_stable
        assert _matched_error(axis.eigenvalues, PAPER_EIGENVALUES) < 0.01
        # sorted by real part
        assert np.all(np.diff(axis.eigenvalues.real) >= 0)
        p = axis.lyapunov_matrix
        np.testing.assert_allclose(p, p.T, rtol=0, atol=0)
        residual = closed.T @ p + p @ closed + np.eye(3)
        scale = np.linalg.norm(closed) * np.linalg.norm(p)
        assert np.linalg.norm(residual) < 1e-12 * scale
        p_eigs = np.linalg.eigvalsh(p)
        assert p_eigs[0] > 0
        np.testing.assert_allclose([axis.p_eigenvalue_min, axis.p_eigenvalue_max], p_eigs[[0, -1]], rtol=1e-12)
        assert axis.q_eigenvalue_min == pytest.approx(1.0)
        assert axis.ultimate_bound_factor == pytest.approx(2.0 * p_eigs[-1] / 1.0, rel=1e-12)
        assert axis.ultimate_bound(0.5) == pytest.approx(0.5 * axis.ultimate_bound_factor, rel=1e-15)


def test_lyapunov_with_custom_q_and_ultimate_bound_factor():
    q = np.diag([2.0, 5.0, 3.0]) + 0.5 * (np.ones((3, 3)) - np.eye(3))
    closed = closed_loop_matrix(A0, A1, [0.0], PAPER_MU)
    axis = analyze_axis(A0, A1, np.array([0.0]), PAPER_MU, q_matrix=q)
    p = axis.lyapunov_matrix
    residual = closed.T @ p + p @ closed + q
    assert np.linalg.norm(residual) < 1e-12 * np.linalg.norm(closed) * np.linalg.norm(p)
    # against scipy's independent solver: solve_continuous_lyapunov(a, q) solves a X + X a^H = q
    reference = scipy.linalg.solve_continuous_lyapunov(closed.T, -q)
    np.testing.assert_allclose(p, reference, rtol=1e-9, atol=1e-12 * np.abs(reference).max())
    assert np.all(np.linalg.eigvalsh(p) > 0)
    q_min = np.linalg.eigvalsh(q)[0]
    assert axis.q_eigenvalue_min == pytest.approx(q_min, rel=1e-12)
    assert axis.ultimate_bound_factor == pytest.approx(2.0 * np.linalg.eigvalsh(p)[-1] / q_min, rel=1e-12)


def test_analyze_edrm_passes_q_matrix():
    q = np.diag([1.0, 4.0, 9.0])
    axes = edrm.analyze(edrm.scenarios.paper(), q_matrix=q)
    for axis in axes:
        assert axis.q_eigenvalue_min == pytest.approx(1.0)
        assert axis.ultimate_bound_factor == pytest.approx(2.0 * axis.p_eigenvalue_max, rel=1e-12)


@pytest.mark.parametrize("mu", [[-236.465, 5.6916, 0.0245], [0.0, 0.0, 0.0], [236.465, -2.0, 0.0245]])
def test_unstable_gains_raise_config_error(mu):
    # mu = 0 leaves the integrator's eigenvalue at 0: not asymptotically stable either
    with pytest.raises(ConfigError):
        analyze_axis(A0, A1, np.array([0.0]), np.array(mu))
    with pytest.raises(ConfigError):
        edrm.analyze(edrm.scenarios.paper().with_({"controller.gains.mu": mu}))


@pytest.mark.parametrize(
    "q", [np.diag([1.0, -1.0, 1.0]), np.eye(2), np.array([[1.0, 2.0, 0], [0, 1.0, 0], [0, 0, 1.0]])]
)
def test_bad_q_matrix_raises(q):
    with pytest.raises(ConfigError):
        analyze_axis(A0, A1, np.array([0.0]), PAPER_MU, q_matrix=q)


# --------------------------------------------------------------------------------------------
# 3. Pole placement round trip
# --------------------------------------------------------------------------------------------
W = 2.0 * np.pi * 2.0  # a sinusoid of 2 Hz

PLACEMENT_CASES = [
    ([0.0], [-40.0, -60.0, -80.0]),
    ([0.0], [-50.0, -100.0 + 80.0j, -100.0 - 80.0j]),
    ([0.0], PAPER_EIGENVALUES),
    ([3.0], [-10.0, -20.0, -30.0]),
    ([0.0, 0.0], [-40.0, -60.0, -80.0, -100.0]),
    ([0.0, -(W**2)], [-40.0, -60.0, -80.0, -100.0]),
    ([0.0, -(W**2)], [-30.0 + 30.0j, -30.0 - 30.0j, -90.0 + 10.0j, -90.0 - 10.0j]),
    ([1.0, 2.0], [-5.0, -15.0, -25.0 + 5.0j, -25.0 - 5.0j]),
    ([0.0, 0.0, 0.0], [-40.0, -55.0, -70.0, -85.0, -100.0]),
    ([2.0, -30.0, 10.0], [-20.0 + 40.0j, -20.0 - 40.0j, -60.0, -90.0 + 5.0j, -90.0 - 5.0j]),
]


@pytest.mark.parametrize(("alpha", "poles"), PLACEMENT_CASES)
def test_place_gains_round_trip(alpha, poles):
    poles = np.asarray(poles, dtype=complex)
    mu = place_gains(A0, A1, alpha, poles=poles)
    assert mu.shape == (len(alpha) + 2,)
    assert np.all(np.isreal(mu))
    closed = closed_loop_matrix(A0, A1, alpha, mu)
    eigenvalues = np.linalg.eigvals(closed)
    assert _matched_error(eigenvalues, poles) < 1e-6 * np.max(np.abs(poles))
    np.testing.assert_allclose(np.poly(closed), np.real(np.poly(poles)), rtol=1e-8)


@pytest.mark.parametrize(
    ("alpha", "poles"),
    [
        ([0.0], [-60.0, -60.0, -60.0]),
        ([0.0], [-30.0, -80.0, -80.0]),
        ([0.0, -(W**2)], [-50.0, -50.0, -50.0, -50.0]),
        ([0.0, 0.0], [-40.0 + 20.0j, -40.0 - 20.0j, -40.0 + 20.0j, -40.0 - 20.0j]),
        ([1.0, 0.0, -2.0], [-70.0] * 5),
    ],
)
def test_place_gains_repeated_poles(alpha, poles):
    # a k-fold eigenvalue of a non-derogatory matrix is only determined to ~eps^(1/k) by the
    # eigensolver, so the characteristic polynomial (well conditioned here) is the sharp check
    poles = np.asarray(poles, dtype=complex)
    mu = place_gains(A0, A1, alpha, poles=poles)
    closed = closed_loop_matrix(A0, A1, alpha, mu)
    np.testing.assert_allclose(np.poly(closed), np.real(np.poly(poles)), rtol=1e-8)
    multiplicity = max(np.sum(np.isclose(poles, pole)) for pole in poles)
    tolerance = 10.0 * np.finfo(float).eps ** (1.0 / multiplicity) * np.max(np.abs(poles))
    assert _matched_error(np.linalg.eigvals(closed), poles) < max(tolerance, 1e-6 * np.max(np.abs(poles)))


@pytest.mark.parametrize("spread", [1e-2, 1e-3, 1e-6])
def test_place_gains_near_repeated_poles(spread):
    """Distinct but close poles: the single-input gain is unique and must still place them.

    The characteristic polynomial of Lambda - Psi mu is a well-conditioned function of mu here
    (Ackermann's formula reproduces it to ~1e-15), so it must match prod(s - pole) closely, and
    the eigenvalues (a triple cluster: sensitive to ~eps^(1/3)) must lie near the cluster.
    """
    poles = np.array([-60.0, -60.0 + spread, -60.0 - spread])
    mu = place_gains(A0, A1, [0.0], poles=poles)
    closed = closed_loop_matrix(A0, A1, [0.0], mu)
    np.testing.assert_allclose(np.poly(closed), np.real(np.poly(poles)), rtol=1e-8)
    assert _matched_error(np.linalg.eigvals(closed), poles) < 1e-2


@st.composite
def _pole_sets(draw):
    p = draw(st.integers(min_value=1, max_value=3))
    size = p + 2
    pairs = draw(st.integers(min_value=0, max_value=size // 2))
    real_part = st.floats(min_value=-150.0, max_value=-5.0, allow_nan=False)
    imag_part = st.floats(min_value=5.0, max_value=150.0, allow_nan=False)
    poles: list[complex] = []
    for _ in range(pairs):
        re, im = draw(real_part), draw(imag_part)
        poles += [complex(re, im), complex(re, -im)]
    poles += [complex(draw(real_part), 0.0) for _ in range(size - 2 * pairs)]
    alpha = draw(st.lists(st.floats(min_value=-100.0, max_value=100.0, allow_nan=False), min_size=p, max_size=p))
    return alpha, np.array(poles)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(_pole_sets())
# a well-separated (>= 5 %) cluster that hypothesis found: the gains returned by place_gains put
# the poles only to ~1e-6 relative (Ackermann's formula gives ~1e-12 for the same set)
@example(([0.0, 0.0, 2.0], np.array([-139.5 + 5.0j, -139.5 - 5.0j, -25.0, -134.0, -145.0])))
def test_place_gains_round_trip_property(case):
    alpha, poles = case
    scale = np.max(np.abs(poles))
    distances = np.abs(poles[:, None] - poles[None, :]) + np.eye(poles.size) * scale
    assume(np.min(distances) > 0.05 * scale)  # well separated: eigenvalues well conditioned
    mu = place_gains(A0, A1, alpha, poles=poles)
    closed = closed_loop_matrix(A0, A1, alpha, mu)
    assert _matched_error(np.linalg.eigvals(closed), poles) < 1e-6 * scale
    np.testing.assert_allclose(np.poly(closed), np.real(np.poly(poles)), rtol=1e-7)


@pytest.mark.parametrize(
    ("alpha", "poles"),
    [
        ([0.0], [-1.0, -2.0]),  # too few
        ([0.0], [-1.0, -2.0, -3.0, -4.0]),  # too many
        ([0.0, 0.0], [-1.0, -2.0, -3.0]),
        ([0.0], [-1.0, -2.0 + 1.0j, -2.0 + 1.0j]),  # no conjugate
        ([0.0], [-1.0, -2.0 + 1.0j, -3.0 - 1.0j]),  # conjugate of the wrong pole
        ([0.0], [-1.0 + 1.0j, -2.0, -3.0]),
    ],
)
def test_place_gains_rejects_bad_poles(alpha, poles):
    with pytest.raises(ConfigError):
        place_gains(A0, A1, alpha, poles=poles)


def test_analyze_uses_each_axis_gains():
    mu_x = place_gains(A0, A1, [0.0], poles=[-40.0, -60.0, -80.0])
    mu_y = place_gains(A0, A1, [0.0], poles=[-50.0, -90.0 + 30.0j, -90.0 - 30.0j])
    axes = edrm.analyze(edrm.scenarios.paper().with_({"controller.gains.mu": [mu_x.tolist(), mu_y.tolist()]}))
    assert _matched_error(axes[0].eigenvalues, [-40.0, -60.0, -80.0]) < 1e-6 * 80
    assert _matched_error(axes[1].eigenvalues, [-50.0, -90.0 + 30.0j, -90.0 - 30.0j]) < 1e-6 * 95


def test_place_gains_through_scenario_config():
    scenario = edrm.scenarios.paper().with_(
        {
            "controller.alpha": [0.0, -(W**2)],
            "controller.gains": {"method": "place", "poles": [[-40, 0], [-60, 0], [-80, 10], [-80, -10]]},
        }
    )
    controller = scenario.build().controller
    assert controller.mu.shape == (2, 4)
    for axis in edrm.analyze(scenario):
        assert _matched_error(axis.eigenvalues, [-40, -60, -80 + 10j, -80 - 10j]) < 1e-6 * 81


# --------------------------------------------------------------------------------------------
# 4. LQR
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("alpha", "q_diagonal", "r_weight"),
    [
        ([0.0], [1e6, 1e2, 1.0], 1.0),
        ([0.0], [1.0, 1.0, 1.0], 1e-3),
        ([0.0, 0.0], [1e8, 1e4, 1.0, 1e-2], 0.5),
        ([0.0, -(W**2)], [1e6, 1e3, 1.0, 0.0], 2.0),
        ([1.0, -2.0, 0.5], [1.0, 2.0, 3.0, 4.0, 5.0], 1.0),
    ],
)
def test_lqr_gains_solve_the_care(alpha, q_diagonal, r_weight):
    mu = lqr_gains(A0, A1, alpha, state_weight=q_diagonal, input_weight=r_weight)
    lam, psi = uncertainty_model_matrices(A0, A1, alpha)
    assert mu.shape == (lam.shape[0],)
    q = np.diag(q_diagonal)
    r = np.array([[r_weight]])
    x = scipy.linalg.solve_continuous_are(lam, psi, q, r)
    expected = (np.linalg.solve(r, psi.T @ x)).ravel()
    np.testing.assert_allclose(mu, expected, rtol=1e-6, atol=1e-9 * np.abs(expected).max())
    closed = closed_loop_matrix(A0, A1, alpha, mu)
    assert np.all(np.linalg.eigvals(closed).real < 0)
    # the CARE itself holds for the gain returned
    care = lam.T @ x + x @ lam - x @ psi @ np.linalg.solve(r, psi.T @ x) + q
    assert np.linalg.norm(care) < 1e-8 * max(np.linalg.norm(q), np.linalg.norm(x @ lam))


@pytest.mark.parametrize(
    ("q_diagonal", "r_weight"),
    [([1.0, 1.0], 1.0), ([1.0, -1.0, 1.0], 1.0), ([1.0, 1.0, 1.0], 0.0), ([1.0, 1.0, 1.0], -1.0)],
)
def test_lqr_gains_reject_bad_weights(q_diagonal, r_weight):
    with pytest.raises(ConfigError):
        lqr_gains(A0, A1, [0.0], state_weight=q_diagonal, input_weight=r_weight)


# --------------------------------------------------------------------------------------------
# 5. The realisation has the eigenvalues of Lambda - Psi mu
# --------------------------------------------------------------------------------------------
REALISATION_CASES = [
    (A0, A1, [0.0], PAPER_MU),
    (A0, A1, [0.0], place_gains(A0, A1, [0.0], poles=[-40.0, -70.0 + 30.0j, -70.0 - 30.0j])),
    (A0, A1, [2.5], place_gains(A0, A1, [2.5], poles=[-20.0, -50.0, -90.0])),
    (A0, A1, [0.0, 0.0], place_gains(A0, A1, [0.0, 0.0], poles=[-40.0, -60.0, -80.0, -100.0])),
    (A0, A1, [0.0, -(W**2)], place_gains(A0, A1, [0.0, -(W**2)], poles=[-40.0, -60.0, -80.0 + 20j, -80.0 - 20j])),
    (400.0, 30.0, [1.0, -3.0], place_gains(400.0, 30.0, [1.0, -3.0], poles=[-5.0, -10.0, -15.0, -20.0])),
    (A0, A1, [0.0], lqr_gains(A0, A1, [0.0], state_weight=[1e6, 1e2, 1.0], input_weight=1.0)),
    # not necessarily stable: the identity of the spectra holds for any gains
    (A0, A1, [0.5, 1.0], np.array([3.0, -1.0, 0.2, 0.01])),
]


@pytest.mark.parametrize(("a0", "a1", "alpha", "mu"), REALISATION_CASES)
def test_realisation_has_the_eigenvalues_of_lambda_minus_psi_mu(a0, a1, alpha, mu):
    realised = _realisation_matrix(a0, a1, alpha, mu)
    designed = closed_loop_matrix(a0, a1, alpha, mu)
    wanted = np.linalg.eigvals(designed)
    assert _matched_error(np.linalg.eigvals(realised), wanted) < 1e-7 * np.max(np.abs(wanted))
    np.testing.assert_allclose(np.poly(realised), np.poly(designed), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("alpha", [[0.0], [0.0, -(W**2)]])
def test_controller_realisation_matches_the_design(alpha):
    """The controller's own V'(xi, xi', w) and w' give the closed loop Lambda - Psi mu on each axis.

    Read off the controller's linear maps with unit vectors (corrective_offset for V', evaluate's
    state rate for w'), assemble the error system (19) and compare its spectrum with the design.
    """
    p = len(alpha)
    poles = ([-40.0, -60.0, -80.0], [-40.0, -60.0, -80.0 + 20j, -80.0 - 20j])[p - 1]
    mu_x = place_gains(A0, A1, alpha, poles=poles)
    mu_y = place_gains(A0, A1, alpha, poles=[pole * 1.3 for pole in poles])
    nominal = edrm.scenarios.paper().build().nominal
    controller = TaskSpaceRobustController(
        model=nominal, a0=[A0, A0], a1=[A1, A1], alpha=alpha, mu=np.array([mu_x, mu_y])
    )
    m = 2
    q = np.array([0.3, 1.2])
    qd = np.zeros(2)
    h = nominal.arm.forward_kinematics(q)
    for axis, mu in enumerate((mu_x, mu_y)):
        size = p + 2
        realised = np.zeros((size, size))
        realised[0, 1] = 1.0
        for column in range(size):
            xi, xi_rate, w = np.zeros(m), np.zeros(m), np.zeros((m, p))
            unit = np.zeros(size)
            unit[column] = 1.0
            xi[axis], xi_rate[axis], w[axis] = unit[0], unit[1], unit[2:]
            offset = controller.corrective_offset(xi, xi_rate, w.ravel())
            realised[1, column] = -A0 * unit[0] - A1 * unit[1] + A0 * offset[axis]
            # filter rate from the controller at a state whose task error is xi
            reference = ReferenceSample(path=h.copy(), position=h - xi, velocity=np.zeros(m))
            evaluation = controller.evaluate(0.0, q, qd, reference, w.ravel())
            np.testing.assert_allclose(evaluation.task_error, xi, atol=1e-15)
            realised[2:, column] = evaluation.state_derivative.reshape(m, p)[axis]
        designed = closed_loop_matrix(A0, A1, alpha, mu)
        np.testing.assert_allclose(realised, _realisation_matrix(A0, A1, alpha, mu), rtol=1e-12, atol=1e-12)
        wanted = np.linalg.eigvals(designed)
        assert _matched_error(np.linalg.eigvals(realised), wanted) < 1e-7 * np.max(np.abs(wanted))


# --------------------------------------------------------------------------------------------
# 6. Disturbance rejection on the linear error system (19)
# --------------------------------------------------------------------------------------------
POLES_P1 = [-40.0, -70.0, -100.0]
POLES_P2 = [-40.0, -60.0, -90.0, -120.0]


def _error_transfer(a0, a1, alpha, mu, s):
    """Xi / eta of the closed error system at the complex frequency s (closed form)."""
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    p = alpha.size
    a = np.polyval(np.concatenate(([1.0], -alpha)), s)
    filter_numerator = sum(mu[k] * s**k for k in range(p))
    return a / (a * (s**2 + a1 * s + a0) + a0 * a * (mu[p] + mu[p + 1] * s) + a0 * filter_numerator)


def test_p1_rejects_a_constant_disturbance():
    eta0 = 100.0
    mu = place_gains(A0, A1, [0.0], poles=POLES_P1)
    uncorrected = _error_system_response(A0, A1, [0.0], mu, lambda t: eta0, 2.0, corrective=False)
    with_p1 = _error_system_response(A0, A1, [0.0], mu, lambda t: eta0, 2.0)
    # without the corrective term the steady-state error is eta / a0
    assert uncorrected.y[0, -1] == pytest.approx(eta0 / A0, rel=1e-8)
    assert abs(with_p1.y[0, -1]) < 1e-8 * eta0 / A0
    # the filter state settles at the value that cancels eta: a0 mu_0 w = eta
    assert with_p1.y[2, -1] == pytest.approx(eta0 / (A0 * mu[0]), rel=1e-8)


def test_p2_rejects_a_ramp_that_p1_does_not():
    c = 200.0  # eta = c t, m/s^3

    def ramp(t):
        return c * t

    t_end = 2.0
    mu1 = place_gains(A0, A1, [0.0], poles=POLES_P1)
    mu2 = place_gains(A0, A1, [0.0, 0.0], poles=POLES_P2)
    p1 = _error_system_response(A0, A1, [0.0], mu1, ramp, t_end)
    p2 = _error_system_response(A0, A1, [0.0, 0.0], mu2, ramp, t_end)
    uncorrected = _error_system_response(A0, A1, [0.0], mu1, ramp, t_end, corrective=False)
    # p = 1: one integrator leaves the constant error c / (a0 mu_0) (final-value theorem)
    p1_error = c / (A0 * mu1[0])
    assert p1.y[0, -1] == pytest.approx(p1_error, rel=1e-7)
    # without correction the error grows like c t / a0
    assert uncorrected.y[0, -1] > 0.5 * c * t_end / A0
    # p = 2, a(s) = s^2: the ramp is in the uncertainty model's span and is rejected
    assert abs(p2.y[0, -1]) < 1e-7 * p1_error


def test_p2_internal_model_rejects_a_sinusoid_of_its_frequency():
    omega = W
    amplitude = 100.0

    def sinusoid(t):
        return amplitude * np.sin(omega * t + 0.3)

    t_end = 2.5
    window = np.linspace(t_end - 1.0, t_end, 2001)  # two full periods of the 2 Hz sinusoid
    alpha2 = [0.0, -(omega**2)]  # a(s) = s^2 + omega^2
    mu1 = place_gains(A0, A1, [0.0], poles=POLES_P1)
    mu2 = place_gains(A0, A1, alpha2, poles=POLES_P2)
    p1 = _error_system_response(A0, A1, [0.0], mu1, sinusoid, t_end, t_eval=window)
    p2 = _error_system_response(A0, A1, alpha2, mu2, sinusoid, t_end, t_eval=window)
    residual_p1 = np.max(np.abs(p1.y[0]))
    # p = 1 leaves the steady-state sinusoid of amplitude |T(i omega)| eta_0
    expected_p1 = amplitude * abs(_error_transfer(A0, A1, [0.0], mu1, 1j * omega))
    assert residual_p1 == pytest.approx(expected_p1, rel=1e-4)
    assert residual_p1 > 1e-6
    assert np.max(np.abs(p2.y[0])) < 1e-6 * residual_p1
    # and the transfer function has a zero at +/- i omega for the internal model
    assert abs(_error_transfer(A0, A1, alpha2, mu2, 1j * omega)) < 1e-12


def test_p2_internal_model_does_not_reject_another_frequency():
    # negative control: the internal model of 2 Hz does not cancel a 5 Hz disturbance
    alpha2 = [0.0, -(W**2)]
    mu2 = place_gains(A0, A1, alpha2, poles=POLES_P2)
    omega = 2.0 * np.pi * 5.0
    window = np.linspace(1.5, 2.5, 2001)
    response = _error_system_response(A0, A1, alpha2, mu2, lambda t: 100.0 * np.sin(omega * t), 2.5, t_eval=window)
    expected = 100.0 * abs(_error_transfer(A0, A1, alpha2, mu2, 1j * omega))
    assert np.max(np.abs(response.y[0])) == pytest.approx(expected, rel=1e-4)
    assert expected > 1e-4


# --------------------------------------------------------------------------------------------
# 7. TaskSpaceRobustController on the real plant
# --------------------------------------------------------------------------------------------
def _max_error(result) -> float:
    return float(np.max(np.linalg.norm(result.task_error, axis=1)))


def test_exact_nominal_model_tracks_hd_up_to_the_zero_order_hold():
    """With an exact nominal model eta = 0 and xi(0) = xi'(0) = 0, so in continuous time xi = 0.

    Sampled data: the voltages are held for a period T while the state moves, so eq. (12) holds
    only at the sampling instants; the error is O(T) (halving T halves it) and does not depend
    on the integrator (more RK4 sub-steps do not change it). Continuous control: what is left is
    the RK4 error, O(step^4): sub-steps of half the length shrink it about 16 times.
    """
    exact = edrm.scenarios.paper().with_({"nominal.factors": {}, "simulation.duration": 0.3})
    sampled = _max_error(edrm.simulate(exact))
    sampled_fine = _max_error(edrm.simulate(exact.with_({"simulation.control_rate": 2000.0})))
    sampled_substeps = _max_error(edrm.simulate(exact.with_({"simulation.substeps": 2})))
    continuous = _max_error(edrm.simulate(exact.with_({"simulation.control_mode": "continuous"})))
    continuous_fine = _max_error(
        edrm.simulate(exact.with_({"simulation.control_mode": "continuous", "simulation.substeps": 2}))
    )
    # the paper's 1 kHz hold: tens of micrometres at most (the circle has radius 0.15 m)
    assert sampled < 5e-5
    assert 1.8 < sampled / sampled_fine < 2.2  # O(T)
    assert sampled_substeps == pytest.approx(sampled, rel=1e-3)  # not an integration error
    # continuous-time control: integration error only
    assert continuous < 1e-7
    assert 12.0 < continuous / continuous_fine < 20.0  # O(step^4)
    assert continuous_fine < 1e-8


def test_exact_nominal_model_full_paper_run_is_far_better_than_with_errors(paper_runs):
    """Eta = 0: what is left over 10 s is the zero-order hold's O(T) error (measured rms 9.59e-7 m,
    max 2.12e-5 m at the start), about 16 times below the run with the paper's 30 % errors.
    """
    exact = edrm.simulate(edrm.scenarios.paper().with_({"nominal.factors": {}})).metrics()
    with_errors = paper_runs[0].metrics()
    assert exact.rms_task_error_m < 1.2e-6
    assert exact.max_task_error_m < 2.5e-5
    assert exact.rms_task_error_m < 0.1 * with_errors.rms_task_error_m


def _random_state(rng):
    q = np.array([rng.uniform(-1.0, 1.0), rng.uniform(0.4, 2.6)])  # away from q2 = 0, pi
    qd = rng.uniform(-2.0, 2.0, 2)
    return q, qd


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("alpha", [[0.0], [0.0, -(W**2)]])
def test_inner_loop_equals_task_space_form(seed, alpha):
    """Evaluate's joint form ``Dbar J^-1 (v' - J' q') + Cbar`` equals ``J^T (Mhat v' + Hhat)`` (eq. 9-11)."""
    rng = np.random.default_rng(seed)
    p = len(alpha)
    mu = rng.uniform(0.1, 2.0, (2, p + 2)) * np.array([100.0] * p + [5.0, 0.02])
    controller = _paper_controller(alpha=alpha, mu=mu)
    nominal = controller.model
    arm = nominal.arm
    q, qd = _random_state(rng)
    state = rng.normal(0.0, 1e-3, 2 * p)
    h = arm.forward_kinematics(q)
    reference = ReferenceSample(
        path=h + rng.normal(0.0, 0.01, 2), position=h + rng.normal(0.0, 0.005, 2), velocity=rng.normal(0.0, 0.1, 2)
    )
    t = float(rng.uniform(0.0, 10.0))
    evaluation = controller.evaluate(t, q, qd, reference, state)

    # by hand, in task space
    jac = arm.jacobian(q)
    velocity = jac @ qd
    xi = h - reference.position
    xi_rate = velocity - reference.velocity
    filter_states = state.reshape(2, p)
    v_offset = -mu[:, p] * xi - mu[:, p + 1] * xi_rate - np.sum(mu[:, :p] * filter_states, axis=1)
    command = reference.path + v_offset
    v_prime = A0 * command - A1 * velocity - A0 * h  # eq. 14
    dynamics = nominal.task_space_dynamics(t, q, qd)
    expected = jac.T @ (dynamics.M @ v_prime + dynamics.H)  # eq. 11, u = J^T v
    np.testing.assert_allclose(evaluation.voltages, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
    np.testing.assert_allclose(evaluation.task_error, xi, rtol=0, atol=1e-15)
    a_f, b_f = corrective_filter_matrices(alpha)
    np.testing.assert_allclose(
        evaluation.state_derivative, (filter_states @ a_f.T + xi[:, None] * b_f[None, :]).ravel(), rtol=1e-14
    )
    # the inner loop linearises: with these voltages the nominal plant's task acceleration is v'
    qdd = nominal.derivative(t, np.concatenate((q, qd)), evaluation.voltages)[2:]
    h_acceleration = jac @ qdd + arm.jacobian_dot(q, qd) @ qd
    np.testing.assert_allclose(h_acceleration, v_prime, rtol=1e-8, atol=1e-8 * np.abs(v_prime).max())


def test_evaluate_does_not_modify_its_arguments():
    controller = _paper_controller()
    q, qd = np.array([0.2, 1.0]), np.array([0.3, -0.4])
    state = np.array([1e-3, -2e-3])
    reference = ReferenceSample(
        np.array([0.5, 0.3]), np.array([0.49, 0.31]), np.array([0.1, 0.0]), np.array([0.2, -0.1])
    )
    copies = [a.copy() for a in (q, qd, state, *reference)]
    controller.evaluate(0.1, q, qd, reference, state)
    for original, copy in zip((q, qd, state, *reference), copies, strict=True):
        np.testing.assert_array_equal(original, copy)


@pytest.mark.parametrize(
    "mu",
    [
        np.zeros(4),  # p + 2 = 3 for p = 1
        np.zeros((2, 2)),
        np.zeros((3, 3)),
        np.zeros((2, 3, 1)),
        np.array([1.0, np.nan, 0.0]),
    ],
)
def test_bad_mu_raises_config_error(mu):
    nominal = edrm.scenarios.paper().build().nominal
    with pytest.raises(ConfigError):
        TaskSpaceRobustController(model=nominal, a0=A0, a1=A1, alpha=[0.0], mu=mu)


def test_bad_mu_in_scenario_raises_config_error():
    with pytest.raises(ConfigError):
        edrm.scenarios.paper().with_({"controller.gains.mu": [1.0, 2.0]})
    with pytest.raises(ConfigError):
        edrm.scenarios.paper().with_({"controller.alpha": [0.0, 0.0]})  # paper's mu has 3 entries, p + 2 = 4


def test_mu_row_broadcasts_to_every_axis():
    controller = edrm.scenarios.paper().build().controller  # the preset gives one row for both axes
    assert controller.mu.shape == (2, 3)
    np.testing.assert_array_equal(controller.mu, [PAPER_MU, PAPER_MU])
    assert controller.n_states == 2 and controller.order == 1
    np.testing.assert_array_equal(controller.initial_state(), [0.0, 0.0])


def test_corrective_off_gives_zero_offset_and_pd_law():
    rng = np.random.default_rng(5)
    off = _paper_controller(corrective=False)
    on = _paper_controller()
    xi, xi_rate, state = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    np.testing.assert_array_equal(off.corrective_offset(xi, xi_rate, state), np.zeros(2))
    assert np.any(on.corrective_offset(xi, xi_rate, state) != 0.0)
    # corrective off = the corrective-on law with V = Vd, i.e. with mu = 0
    zero_mu = _paper_controller(mu=[0.0, 0.0, 0.0])
    q, qd = _random_state(rng)
    h = off.model.arm.forward_kinematics(q)
    reference = ReferenceSample(h + 0.01, h - 0.002, np.array([0.05, -0.1]))
    np.testing.assert_allclose(
        off.evaluate(0.0, q, qd, reference, state).voltages,
        zero_mu.evaluate(0.0, q, qd, reference, state).voltages,
        rtol=1e-15,
    )


@pytest.mark.parametrize("alpha", [[0.0], [0.0, -(W**2)], [1.0, -3.0, 0.5]])
def test_sampled_update_is_the_exact_zoh_discretisation(alpha):
    p = len(alpha)
    controller = _paper_controller(alpha=alpha, mu=[1.0] * (p + 2))
    rng = np.random.default_rng(3)
    state = rng.normal(size=2 * p)
    xi = rng.normal(size=2)
    evaluation = edrm.control.ControlEvaluation(voltages=np.zeros(2), state_derivative=np.zeros(2 * p), task_error=xi)
    period = 1e-3
    updated = controller.sampled_update(state, evaluation, period)
    a_f, b_f = corrective_filter_matrices(alpha)
    for axis in range(2):
        sol = solve_ivp(
            lambda t, w, axis=axis: a_f @ w + b_f * xi[axis],
            (0.0, period),
            state.reshape(2, p)[axis],
            rtol=1e-13,
            atol=1e-16,
            method="DOP853",
        )
        np.testing.assert_allclose(updated.reshape(2, p)[axis], sol.y[:, -1], rtol=1e-10, atol=1e-15)
    if alpha == [0.0]:
        np.testing.assert_allclose(updated, state + period * xi, rtol=1e-14)  # the rectangle sum


# --------------------------------------------------------------------------------------------
# 8. The paper's claims (section 4)
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_runs():
    scenario = edrm.scenarios.paper()
    return edrm.simulate(scenario), edrm.simulate(scenario.with_({"controller.corrective": False}))


#: the table of the paper run in docs/paper.md, to the digits it prints
README_PAPER_METRICS = {
    "rms_task_error_m": 1.492e-5, "max_task_error_m": 2.775e-4, "max_abs_voltage_V": 24.42, "rms_voltage_V": 4.356,
    "voltage_total_variation_V": 226.9,
}  # fmt: skip
README_ABLATION_METRICS = {
    "rms_task_error_m": 6.993e-4, "max_task_error_m": 1.929e-3, "max_abs_voltage_V": 20.99, "rms_voltage_V": 4.35,
    "voltage_total_variation_V": 221.2,
}  # fmt: skip


def test_paper_run_reproduces_the_readme_table(paper_runs):
    for result, table in zip(paper_runs, (README_PAPER_METRICS, README_ABLATION_METRICS), strict=True):
        metrics = result.metrics()
        assert metrics.steps == 10_000 and metrics.final_time_s == pytest.approx(10.0)
        for key, value in table.items():
            assert metrics[key] == pytest.approx(value, rel=2e-3), key  # the table rounds to 4 digits


def test_paper_run_error_is_bounded_and_periodic(paper_runs):
    """After the start-up transient the error is periodic with the circle's period (2 s).

    The error system is linear and exponentially stable (slowest eigenvalue -43.6 1/s, eq. 33) and
    the path is periodic, so a lap after the first repeats the previous one up to e^(-87) of the
    transient: round-off (measured 7e-16 m). The first lap holds the largest error (the start).
    """
    proposed, _ = paper_runs
    laps = np.linalg.norm(proposed.task_error[:10_000], axis=1).reshape(5, 2000)
    assert np.all(laps[1:].max(axis=1) < 0.1 * laps[0].max())
    np.testing.assert_allclose(proposed.task_error[4000:10_001], proposed.task_error[2000:8001], rtol=0, atol=1e-12)


def test_corrective_term_reduces_the_error_tenfold(paper_runs):
    proposed, baseline = paper_runs
    ratio = baseline.metrics().rms_task_error_m / proposed.metrics().rms_task_error_m
    assert ratio >= 10.0
    assert ratio == pytest.approx(47.0, abs=0.5)  # the README's "47 times smaller"
    # and in steady state (after the start-up transient) as well
    steady = proposed.t >= 2.0
    rms = [np.sqrt(np.mean(np.sum(r.task_error[steady] ** 2, axis=1))) for r in paper_runs]
    assert rms[1] >= 10.0 * rms[0]


def test_paper_voltages_are_smooth(paper_runs):
    """Fig. 3's claim: smooth voltages without high-frequency content.

    * spectrum: with the mean removed and a Hann window (the run is not periodic), the band above
      50 Hz (100 times the path's 0.5 Hz) holds less than 1e-8 of the energy of u;
    * per-sample changes: the mean |u[k+1] - u[k]| is below 1 % of the range of u (a chattering
      law would change by a sizeable part of its range every sample), and after the start-up
      transient the second difference stays below 1e-3 of the range.
    """
    proposed, _ = paper_runs
    u = proposed.u
    period = proposed.t[1] - proposed.t[0]
    centred = (u - u.mean(axis=0)) * np.hanning(u.shape[0])[:, None]
    energy = np.abs(np.fft.rfft(centred, axis=0)) ** 2
    frequency = np.fft.rfftfreq(u.shape[0], period)
    fraction_above_50 = energy[frequency > 50.0].sum(axis=0) / energy.sum(axis=0)
    assert np.all(fraction_above_50 < 1e-8)
    spread = np.ptp(u, axis=0)
    assert np.all(spread > 1.0)  # the arm is doing work: the test is not vacuous
    assert np.all(np.mean(np.abs(np.diff(u, axis=0)), axis=0) < 0.01 * spread)
    after_transient = proposed.t[2:] >= 0.2
    second_difference = np.abs(np.diff(u, n=2, axis=0))[after_transient]
    assert np.all(second_difference.max(axis=0) < 1e-3 * spread)
