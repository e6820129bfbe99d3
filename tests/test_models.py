"""Tests of the plant models: two-link arm (eq. 38-39), electrically driven arm (eq. 4-5, 9-10),
nominal models, parameter validation and the energy bookkeeping of the plant.

Evidence used, strongest first: closed forms written out here from docs/design.md sections 1-2 (independent
of the source), central finite differences of the source's own functions, physical invariants
(power balance, skew symmetry), and measured convergence (L -> 0).

Finite-difference tolerances: a central difference with step ``eps`` has truncation error
``~ eps^2 |f'''| / 6`` and rounding error ``~ 1e-16 |f| / eps``. With ``eps = 1e-6`` and ``|f|``,
``|f'''|`` of order 1-100 (lengths <= 2 m, masses <= 10 kg, speeds <= 5 rad/s) both are below ~1e-8,
so ``atol ~ 1e-6`` (scaled where the quantity is large) leaves a margin of 100 while an error in a
single term of the source (a wrong sign, a missing factor 2, a swapped cosine) is of order 0.1-10.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.testing as npt
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

import edrm
from edrm.actuators import DCMotor
from edrm.analysis import power_balance
from edrm.errors import ConfigError, EdrmError, WorkspaceError
from edrm.models import (
    PAPER_NOMINAL_FACTORS,
    ElectricallyDrivenArm,
    JointFriction,
    NoLoad,
    SinusoidalLoad,
    StepLoad,
    TwoLinkPlanarArm,
    nominal_model,
    scale_parameters,
)
from edrm.simulation import rk4_step, simulate_closed_loop

HYPOTHESIS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
EPS = 1e-6

angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False, allow_infinity=False)
speeds = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False, allow_infinity=False)
lengths = st.floats(min_value=0.1, max_value=2.0, allow_nan=False, allow_infinity=False)
masses = st.floats(min_value=0.1, max_value=10.0, allow_nan=False, allow_infinity=False)
q_strategy = st.tuples(angles, angles).map(np.array)
qd_strategy = st.tuples(speeds, speeds).map(np.array)
arm_strategy = st.builds(TwoLinkPlanarArm, l1=lengths, l2=lengths, m1=masses, m2=masses)

PAPER_ARM = TwoLinkPlanarArm()


# ---------------------------------------------------------------------------------------------
# Closed forms of the paper's arm (eq. 38, with the J21 typo fixed), written out independently.
# ---------------------------------------------------------------------------------------------
def closed_form_D(arm: TwoLinkPlanarArm, q: np.ndarray) -> np.ndarray:
    l1, l2, m1, m2 = arm.l1, arm.l2, arm.m1, arm.m2
    c2 = math.cos(q[1])
    return np.array(
        [
            [(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2, m2 * l2**2 + m2 * l1 * l2 * c2],
            [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2],
        ]
    )


def closed_form_Cqd(arm: TwoLinkPlanarArm, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    # docs/design.md section 2: C(q, q') q' = [-2 m2 l1 l2 s2 (q1' q2' + q2'^2 / 2), m2 l1 l2 s2 q1'^2]
    k = arm.m2 * arm.l1 * arm.l2 * math.sin(q[1])
    return np.array([-2 * k * (qd[0] * qd[1] + 0.5 * qd[1] ** 2), k * qd[0] ** 2])


def closed_form_g(arm: TwoLinkPlanarArm, q: np.ndarray) -> np.ndarray:
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    g = arm.gravity
    return np.array([(arm.m1 + arm.m2) * g * arm.l1 * c1 + arm.m2 * g * arm.l2 * c12, arm.m2 * g * arm.l2 * c12])


def central_difference(f, x: np.ndarray, eps: float = EPS) -> np.ndarray:
    """Jacobian of f at x by central differences; columns are d f / d x_j."""
    columns = []
    for j in range(x.size):
        dx = np.zeros_like(x)
        dx[j] = eps
        columns.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps))
    return np.stack(columns, axis=-1)


# =============================================================================================
# 1. Kinematics against finite differences
# =============================================================================================
class TestKinematics:
    @HYPOTHESIS
    @given(q=q_strategy)
    def test_forward_kinematics_closed_form(self, q):
        l1, l2 = PAPER_ARM.l1, PAPER_ARM.l2
        expected = [l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]), l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])]
        npt.assert_allclose(PAPER_ARM.forward_kinematics(q), expected, rtol=0, atol=1e-14)

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy)
    def test_jacobian_is_derivative_of_forward_kinematics(self, arm, q):
        numeric = central_difference(arm.forward_kinematics, q)
        # |phi| <= 4 m, |phi'''| <= 4 m: errors ~1e-11 (see module docstring)
        npt.assert_allclose(arm.jacobian(q), numeric, rtol=0, atol=1e-7)

    def test_jacobian_row_2_has_the_typo_fixed(self):
        # J21 = l1 cos q1 + l2 cos(q1 + q2) (the paper prints cos q2): at q1 = 0.3, q2 = 1.1 the two differ by 0.3 m.
        q = np.array([0.3, 1.1])
        J = PAPER_ARM.jacobian(q)
        assert J[1, 0] == pytest.approx(PAPER_ARM.l1 * math.cos(0.3) + PAPER_ARM.l2 * math.cos(1.4), abs=1e-14)
        assert abs(J[1, 0] - (PAPER_ARM.l1 * math.cos(0.3) + PAPER_ARM.l2 * math.cos(1.1))) > 0.1

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy, qd=qd_strategy)
    def test_jacobian_dot_is_time_derivative_along_motion(self, arm, q, qd):
        # d/dt J(q + qd t) at t = 0; third derivative ~ |qd|^3 (l1 + l2) <= 500, so truncation ~1e-10.
        numeric = (arm.jacobian(q + qd * EPS) - arm.jacobian(q - qd * EPS)) / (2 * EPS)
        npt.assert_allclose(arm.jacobian_dot(q, qd), numeric, rtol=0, atol=1e-6)

    @HYPOTHESIS
    @given(q=q_strategy, qd=qd_strategy)
    def test_task_velocity(self, q, qd):
        npt.assert_allclose(PAPER_ARM.task_velocity(q, qd), PAPER_ARM.jacobian(q) @ qd, rtol=0, atol=1e-14)


# =============================================================================================
# 2.-4. Dynamics of the arm (eq. 38)
# =============================================================================================
class TestArmDynamics:
    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy)
    def test_mass_matrix_symmetric_positive_definite(self, arm, q):
        D = arm.mass_matrix(q)
        npt.assert_array_equal(D, D.T)
        eigenvalues = np.linalg.eigvalsh(D)
        assert np.all(eigenvalues > 0), eigenvalues
        # det D = m2 l1^2 l2^2 (m1 + m2 sin^2 q2) > 0 in closed form: checks more than the sign.
        det = arm.m2 * arm.l1**2 * arm.l2**2 * (arm.m1 + arm.m2 * math.sin(q[1]) ** 2)
        npt.assert_allclose(np.linalg.det(D), det, rtol=1e-9)
        npt.assert_allclose(D, closed_form_D(arm, q), rtol=1e-13, atol=1e-13)

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy, qd=qd_strategy)
    def test_kinetic_energy_of_point_masses(self, arm, q, qd):
        # independent: 1/2 m1 |v_elbow|^2 + 1/2 m2 |v_tip|^2 with v from the kinematics
        v_elbow = arm.l1 * qd[0] * np.array([-math.sin(q[0]), math.cos(q[0])])
        v_tip = arm.jacobian(q) @ qd
        expected = 0.5 * arm.m1 * v_elbow @ v_elbow + 0.5 * arm.m2 * v_tip @ v_tip
        npt.assert_allclose(arm.kinetic_energy(q, qd), expected, rtol=1e-12, atol=1e-12)

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy, qd=qd_strategy)
    # q2 near 0: D' is tiny while the FD's rounding error is not (a tolerance scaled by |D'| failed here)
    @example(
        arm=TwoLinkPlanarArm(l1=1.0, l2=1.5, m1=1.0, m2=3.0), q=np.array([0.0, 0.0078125]), qd=np.array([0.0, 4.0])
    )
    def test_D_dot_minus_2C_is_skew_symmetric(self, arm, q, qd):
        # D depends on q2 only (eq. 38): D' = dD/dq2 q2' with dD/dq2 = -m2 l1 l2 sin q2 [[2, 1], [1, 0]]
        D_dot = -arm.m2 * arm.l1 * arm.l2 * math.sin(q[1]) * qd[1] * np.array([[2.0, 1.0], [1.0, 0.0]])
        # the closed form against a central difference of the source's D: the FD's rounding error is
        # ~1e-16 |D| / EPS per unit of |q'| (its truncation error is far smaller), so 1e-8 |D| |q'| has a margin of 100
        numeric = central_difference(arm.mass_matrix, q) @ qd  # dD/dq_j in [..., j]
        D_scale = np.max(np.abs(arm.mass_matrix(q))) * (1.0 + np.sum(np.abs(qd)))
        npt.assert_allclose(numeric, D_dot, rtol=0, atol=1e-8 * D_scale)
        N = D_dot - 2 * arm.coriolis_matrix(q, qd)
        # closed forms on both sides: round-off only
        scale = 1.0 + np.max(np.abs(D_dot))
        npt.assert_allclose(N + N.T, np.zeros((2, 2)), rtol=0, atol=1e-12 * scale)
        # skew symmetry alone would also hold for C = D'/2 + any skew matrix; pin C q' too
        npt.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, closed_form_Cqd(arm, q, qd), rtol=1e-12, atol=1e-10)

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy, qd=qd_strategy)
    def test_coriolis_matches_paper_closed_form(self, arm, q, qd):
        npt.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, closed_form_Cqd(arm, q, qd), rtol=1e-12, atol=1e-10)

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy, qd=qd_strategy)
    def test_coriolis_is_christoffel_form(self, arm, q, qd):
        # Christoffel symbols of the first kind: C_kj = sum_i 1/2 (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) qd_i
        dD = central_difference(arm.mass_matrix, q)
        C = np.zeros((2, 2))
        for k in range(2):
            for j in range(2):
                C[k, j] = sum(0.5 * (dD[k, j, i] + dD[k, i, j] - dD[i, j, k]) * qd[i] for i in range(2))
        npt.assert_allclose(arm.coriolis_matrix(q, qd), C, rtol=0, atol=1e-7 * (1 + np.max(np.abs(C))))

    @HYPOTHESIS
    @given(arm=arm_strategy, q=q_strategy)
    def test_gravity_is_gradient_of_potential(self, arm, q):
        numeric = central_difference(lambda x: arm.potential_energy(x), q)
        # |V| <= 20 kg * 9.81 * 4 m ~ 800 J: rounding 800 * 1e-16 / 1e-6 ~ 1e-7
        npt.assert_allclose(arm.gravity_torque(q), numeric, rtol=0, atol=1e-5)
        npt.assert_allclose(arm.gravity_torque(q), closed_form_g(arm, q), rtol=1e-13, atol=1e-12)

    def test_potential_energy_closed_form(self):
        q = np.array([0.4, -0.9])
        arm = PAPER_ARM
        y1 = arm.l1 * math.sin(0.4)
        y2 = y1 + arm.l2 * math.sin(-0.5)
        assert arm.potential_energy(q) == pytest.approx(9.81 * (3.0 * y1 + 1.0 * y2), rel=1e-14)

    def test_horizontal_arm_has_no_gravity(self):
        arm = TwoLinkPlanarArm(gravity=0.0)
        npt.assert_array_equal(arm.gravity_torque(np.array([0.3, 0.2])), [0.0, 0.0])


# =============================================================================================
# 5. Inverse kinematics
# =============================================================================================
@st.composite
def reachable_points(draw):
    arm = draw(arm_strategy)
    inner, outer = abs(arm.l1 - arm.l2), arm.l1 + arm.l2
    margin = 1e-6 * outer  # keep acos away from +-1, where q2 is ill-conditioned
    fraction = draw(st.floats(min_value=0.0, max_value=1.0))
    radius = inner + margin + fraction * (outer - inner - 2 * margin)
    assume(radius > 1e-3)  # the base itself (l1 = l2) has no unique solution
    angle = draw(angles)
    return arm, np.array([radius * math.cos(angle), radius * math.sin(angle)])


class TestInverseKinematics:
    @HYPOTHESIS
    @given(data=reachable_points())
    def test_both_branches_round_trip(self, data):
        arm, h = data
        positive, negative = arm.inverse_kinematics_branches(h)
        # FK is Lipschitz with constant l1 + l2 <= 4 m/rad and acos is accurate to ~1e-8 near the margin
        npt.assert_allclose(arm.forward_kinematics(positive), h, rtol=0, atol=1e-9)
        npt.assert_allclose(arm.forward_kinematics(negative), h, rtol=0, atol=1e-9)
        assert 0.0 <= positive[1] <= math.pi
        assert -math.pi <= negative[1] <= 0.0
        npt.assert_allclose(positive[1], -negative[1], rtol=0, atol=1e-12)
        npt.assert_array_equal(arm.inverse_kinematics(h), positive)  # default branch
        npt.assert_array_equal(arm.inverse_kinematics(h, elbow="q2-negative"), negative)

    def test_paper_start_point(self):
        # docs/design.md section 4: start at Vd(0) = (0.5, 0.35) with q2 > 0
        q = PAPER_ARM.inverse_kinematics(np.array([0.5, 0.35]))
        assert q[1] > 0
        npt.assert_allclose(PAPER_ARM.forward_kinematics(q), [0.5, 0.35], atol=1e-12)
        built = edrm.scenarios.paper().build()
        npt.assert_allclose(built.initial_state, [q[0], q[1], 0.0, 0.0], atol=1e-15)

    @pytest.mark.parametrize(
        "h",
        [
            [1.0811, 0.0],  # just beyond l1 + l2 = 1.0809
            [0.0, -1.2],
            [0.7, 0.9],
            [0.2, 0.0],  # inside |l1 - l2| = 0.2173
            [0.0, 0.0],
            [-0.1, 0.15],
            [float("nan"), 0.3],
            [float("inf"), 0.3],
        ],
    )
    def test_outside_annulus_raises(self, h):
        with pytest.raises(WorkspaceError):
            PAPER_ARM.inverse_kinematics(np.array(h))

    @HYPOTHESIS
    @given(arm=arm_strategy, angle=angles, excess=st.floats(min_value=1e-6, max_value=10.0))
    def test_outside_annulus_raises_property(self, arm, angle, excess):
        outer = (arm.l1 + arm.l2) * (1 + excess)
        with pytest.raises(WorkspaceError):
            arm.inverse_kinematics(np.array([outer * math.cos(angle), outer * math.sin(angle)]))
        inner = abs(arm.l1 - arm.l2) / (1 + excess)
        assume(abs(arm.l1 - arm.l2) > 1e-3)
        with pytest.raises(WorkspaceError):
            arm.inverse_kinematics(np.array([inner * math.cos(angle), inner * math.sin(angle)]))

    def test_boundary_is_reachable(self):
        arm = TwoLinkPlanarArm(l1=0.5, l2=0.25)  # exactly representable: r = 0.75 and 0.25
        npt.assert_allclose(arm.inverse_kinematics(np.array([0.75, 0.0])), [0.0, 0.0], atol=1e-12)
        npt.assert_allclose(
            arm.forward_kinematics(arm.inverse_kinematics(np.array([0.0, 0.25]))), [0.0, 0.25], atol=1e-12
        )

    @pytest.mark.parametrize("elbow", ["up", "q2-Positive", "", None])
    def test_bad_elbow_name(self, elbow):
        with pytest.raises(EdrmError, match="elbow") as info:
            PAPER_ARM.inverse_kinematics(np.array([0.5, 0.35]), elbow=elbow)
        assert isinstance(info.value, ValueError)
        assert "q2-positive" in str(info.value)  # the message lists what is allowed


# =============================================================================================
# 6. The electrically driven arm (eq. 4-5, 9-10 and docs/design.md section 1)
# =============================================================================================
# Deliberately different motors on the two joints, Km != Kb, so that a swapped index or a
# swapped constant changes the result.
MOTOR_1 = DCMotor(R=1.3, Km=0.035, Kb=0.028, Jm=1.5e-6, B=1.2e-4, r=0.01)
MOTOR_2 = DCMotor(R=0.8, Km=0.025, Kb=0.031, Jm=0.7e-6, B=0.6e-4, r=0.02)
FRICTION = JointFriction(viscous=[0.05, 0.02], coulomb=[0.1, 0.05], velocity_scale=0.05)
LOAD = SinusoidalLoad(amplitude=[0.5, -0.3], frequency=2.0, phase=0.3)


def make_plant(*, L=(0.0, 0.0), friction=FRICTION, load=LOAD) -> ElectricallyDrivenArm:
    motors = (dataclasses.replace(MOTOR_1, L=L[0]), dataclasses.replace(MOTOR_2, L=L[1]))
    return ElectricallyDrivenArm(arm=PAPER_ARM, motors=motors, friction=friction, load=load)


def motor_vectors(plant):
    return {name: np.array([getattr(m, name) for m in plant.motors]) for name in DCMotor.parameter_names()}


def bias_by_hand(plant, t, q, qd):
    """C q' + g + F + T_l from the closed forms (link side, N m)."""
    friction = FRICTION.viscous * qd + FRICTION.coulomb * np.tanh(qd / FRICTION.velocity_scale)
    return closed_form_Cqd(PAPER_ARM, q, qd) + closed_form_g(PAPER_ARM, q) + friction + plant.load.torque(t)


def well_conditioned(q) -> bool:
    return abs(math.sin(q[1])) > 0.2  # away from the J singularity q2 = 0, pi


voltages = st.tuples(*(st.floats(min_value=-24.0, max_value=24.0),) * 2).map(np.array)
times = st.floats(min_value=0.0, max_value=5.0)


class TestElectricallyDrivenArm:
    @HYPOTHESIS
    @given(t=times, q=q_strategy, qd=qd_strategy, u=voltages)
    def test_quasi_static_derivative_matches_joint_side_form(self, t, q, qd, u):
        plant = make_plant()
        p = motor_vectors(plant)
        R, Km, Kb, Jm, B, r = p["R"], p["Km"], p["Kb"], p["Jm"], p["B"], p["r"]
        # (D + Jm/r^2) q'' + (B/r^2 + Km Kb/(R r^2)) q' + C q' + g + F + T_l = (Km/(R r)) u
        inertia = closed_form_D(PAPER_ARM, q) + np.diag(Jm / r**2)
        rhs = Km / (R * r) * u - (B / r**2 + Km * Kb / (R * r**2)) * qd - bias_by_hand(plant, t, q, qd)
        qdd = np.linalg.solve(inertia, rhs)
        x_dot = plant.derivative(t, np.concatenate((q, qd)), u)
        assert x_dot.shape == (4,)
        npt.assert_array_equal(x_dot[:2], qd)
        # |qdd| reaches ~1e4 rad/s^2 (voltage/inertia); relative agreement to 1e-9 is ~1e4 x rounding
        npt.assert_allclose(x_dot[2:], qdd, rtol=1e-9, atol=1e-9 * (1 + np.max(np.abs(qdd))))

    @HYPOTHESIS
    @given(t=times, q=q_strategy, qd=qd_strategy)
    def test_Dbar_and_Cbar_eq5(self, t, q, qd):
        plant = make_plant()
        p = motor_vectors(plant)
        R, Km, Kb, Jm, B, r = p["R"], p["Km"], p["Kb"], p["Jm"], p["B"], p["r"]
        Dbar = np.diag(R / Km) @ (np.diag(Jm / r) + np.diag(r) @ closed_form_D(PAPER_ARM, q))
        Cbar = (R * B / (Km * r) + Kb / r) * qd + R * r / Km * bias_by_hand(plant, t, q, qd)
        npt.assert_allclose(plant.Dbar(q), Dbar, rtol=1e-12, atol=1e-15)
        npt.assert_allclose(plant.Cbar(t, q, qd), Cbar, rtol=1e-11, atol=1e-11)
        # Dbar q'' + Cbar = u with q'' from derivative (eq. 4)
        u = np.array([3.0, -2.0])
        qdd = plant.derivative(t, np.concatenate((q, qd)), u)[2:]
        npt.assert_allclose(Dbar @ qdd + Cbar, u, rtol=0, atol=1e-9)

    @HYPOTHESIS
    @given(t=times, q=q_strategy, qd=qd_strategy, u=voltages, i=st.tuples(speeds, speeds).map(np.array))
    def test_inductive_derivative_matches_design(self, t, q, qd, u, i):
        L = np.array([1e-3, 2e-3])
        plant = make_plant(L=tuple(L))
        p = motor_vectors(plant)
        R, Km, Kb, Jm, B, r = p["R"], p["Km"], p["Kb"], p["Jm"], p["B"], p["r"]
        x_dot = plant.derivative(t, np.concatenate((q, qd, i)), u)
        assert x_dot.shape == (6,)
        # L i' = u - R i - (Kb/r) q';  (D + Jm/r^2) q'' + (B/r^2) q' + C q' + g + F + T_l = (Km/r) i
        i_dot = (u - R * i - Kb / r * qd) / L
        qdd = np.linalg.solve(
            closed_form_D(PAPER_ARM, q) + np.diag(Jm / r**2), Km / r * i - B / r**2 * qd - bias_by_hand(plant, t, q, qd)
        )
        npt.assert_array_equal(x_dot[:2], qd)
        npt.assert_allclose(x_dot[2:4], qdd, rtol=1e-9, atol=1e-9 * (1 + np.max(np.abs(qdd))))
        npt.assert_allclose(x_dot[4:], i_dot, rtol=1e-12, atol=1e-9)

    @HYPOTHESIS
    @given(t=times, q=q_strategy, qd=qd_strategy, u=voltages)
    def test_inductive_model_at_quasi_static_current_has_same_acceleration(self, t, q, qd, u):
        # with i = (u - Kb q'/r) / R the current is in equilibrium (i' = 0) and q'' equals the L = 0 model's
        quasi, inductive = make_plant(), make_plant(L=(1e-3, 1e-3))
        i = quasi.quasi_static_current(qd, u)
        p = motor_vectors(quasi)
        npt.assert_allclose(i, (u - p["Kb"] * qd / p["r"]) / p["R"], rtol=1e-14, atol=1e-12)
        x_dot = inductive.derivative(t, np.concatenate((q, qd, i)), u)
        reference = quasi.derivative(t, np.concatenate((q, qd)), u)
        npt.assert_allclose(x_dot[4:], 0.0, atol=1e-8)  # rounding of (u - R i - ...) / 1e-3
        npt.assert_allclose(x_dot[:4], reference, rtol=1e-9, atol=1e-9 * (1 + np.max(np.abs(reference))))

    @HYPOTHESIS
    @given(t=times, q=q_strategy, qd=qd_strategy, u=voltages)
    def test_task_space_dynamics(self, t, q, qd, u):
        assume(well_conditioned(q))
        plant = make_plant()
        J, J_dot = PAPER_ARM.jacobian(q), PAPER_ARM.jacobian_dot(q, qd)
        qdd = plant.derivative(t, np.concatenate((q, qd)), u)[2:]
        h_ddot = J @ qdd + J_dot @ qd
        M, H = plant.task_space_dynamics(t, q, qd)
        v = np.linalg.solve(J.T, u)
        # cond(J) <= ~30 here, |v| <= ~1e3 V/m: agreement to 1e-8 relative is far above rounding
        npt.assert_allclose(M @ h_ddot + H, v, rtol=1e-8, atol=1e-8 * (1 + np.max(np.abs(v))))
        J_inv = np.linalg.inv(J)
        npt.assert_allclose(M, J_inv.T @ plant.Dbar(q) @ J_inv, rtol=1e-10, atol=0)
        # Dbar = diag(R r / Km) D + diag(R Jm / (Km r)) is symmetric only for identical motors;
        # then M is symmetric positive definite (eq. 9).
        paper_plant = ElectricallyDrivenArm(arm=PAPER_ARM, motors=(DCMotor(), DCMotor()))
        M_paper = paper_plant.task_space_dynamics(t, q, qd).M
        npt.assert_allclose(M_paper, M_paper.T, rtol=1e-10, atol=1e-10 * np.max(np.abs(M_paper)))
        assert np.all(np.linalg.eigvalsh(M_paper) > 0)

    def test_state_layout(self):
        assert make_plant().state_size == 4 and not make_plant().has_inductance
        plant = make_plant(L=(1e-3, 1e-3))
        assert plant.state_size == 6 and plant.has_inductance
        q, qd, i = plant.split_state(np.arange(6.0))
        npt.assert_array_equal(q, [0, 1])
        npt.assert_array_equal(qd, [2, 3])
        npt.assert_array_equal(i, [4, 5])

    @pytest.mark.parametrize("L", [(0.0, 1e-3), (1e-3, 0.0)])
    def test_mixed_inductance_rejected(self, L):
        with pytest.raises(ConfigError, match=r"motors\.L"):
            make_plant(L=L)

    def test_mixed_inductance_rejected_from_scenario(self):
        with pytest.raises(ConfigError, match=r"motors\.L"):
            edrm.scenarios.paper().with_({"motors.L": [0.0, 1e-3]}).build()

    @pytest.mark.parametrize("count", [0, 1, 3])
    def test_wrong_motor_count_rejected(self, count):
        with pytest.raises(ConfigError, match="motors"):
            ElectricallyDrivenArm(arm=PAPER_ARM, motors=tuple(DCMotor() for _ in range(count)))

    def test_wrong_friction_size_rejected(self):
        with pytest.raises(ConfigError, match="friction"):
            ElectricallyDrivenArm(
                arm=PAPER_ARM,
                motors=(DCMotor(), DCMotor()),
                friction=JointFriction(viscous=[0.1, 0.1, 0.1], coulomb=[0, 0, 0]),
            )


# =============================================================================================
# 7. Power balance and energy conservation
# =============================================================================================
def _scenario(changes):
    base = {
        "simulation.duration": 0.3,
        "friction.viscous": [0.05, 0.02],
        "friction.coulomb": [0.1, 0.05],
        "friction.velocity_scale": 0.05,
    }
    return edrm.scenarios.paper().with_({**base, **changes}).build()


def _simulate(built):
    return simulate_closed_loop(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options, name=built.name,
    )  # fmt: skip


LOAD_CASES = {
    "step": {"load": {"kind": "step", "level": [0.5, -0.3]}},
    "sinusoid": {"load": {"kind": "sinusoid", "amplitude": [0.5, -0.3], "frequency": 3.0, "phase": 0.2}},
}


def net_power_by_hand(plant, t, x, u):
    """u.i - R i^2 - (B theta'^2 + F.q') - T_l.q', from the equations of docs/design.md section 1 (W)."""
    n = plant.n_joints
    qd = x[n : 2 * n]
    p = motor_vectors(plant)
    i = x[2 * n :] if plant.has_inductance else (u - p["Kb"] * qd / p["r"]) / p["R"]
    f = plant.friction
    friction = f.viscous * qd + f.coulomb * np.tanh(qd / f.velocity_scale)
    return (
        u @ i - np.sum(p["R"] * i**2) - np.sum(p["B"] * (qd / p["r"]) ** 2) - friction @ qd - plant.load.torque(t) @ qd
    )


def stored_energy_by_hand(plant, x):
    n = plant.n_joints
    q, qd = x[:n], x[n : 2 * n]
    p = motor_vectors(plant)
    energy = 0.5 * qd @ closed_form_D(PAPER_ARM, q) @ qd + PAPER_ARM.potential_energy(q)
    energy += 0.5 * np.sum(p["Jm"] * (qd / p["r"]) ** 2)
    if plant.has_inductance:
        energy += 0.5 * np.sum(p["L"] * x[2 * n :] ** 2)
    return energy


@pytest.mark.parametrize("L", [0.0, 1e-3], ids=["L0", "L1e-3"])
@pytest.mark.parametrize("load", sorted(LOAD_CASES))
def test_power_balance_along_closed_loop_trajectory(L, load):
    built = _scenario({"motors.L": L, **LOAD_CASES[load]})
    plant = built.plant
    assert not plant.friction.is_zero and not plant.load.is_zero
    result = _simulate(built)
    assert result.t.size == 301
    checked = 0
    for k in range(0, result.t.size, 10):
        parts = [result.q[k], result.qd[k]] + ([result.currents[k]] if plant.has_inductance else [])
        x, u, t = np.concatenate(parts), result.u[k], float(result.t[k])
        balance = power_balance(plant, t, x, u)
        scale = abs(balance.electrical_input) + balance.copper_loss + abs(balance.stored_energy_rate) + 1e-3
        # the residual's only approximation is an FD of D(q) (error ~1e-10 W); 1e-8 relative is tight
        assert abs(balance.residual) <= 1e-8 * scale, (t, balance)
        # the terms themselves, independently of the source's bookkeeping
        x_dot = plant.derivative(t, x, u)
        eps = 1e-7 / (1.0 + np.max(np.abs(x_dot)))
        rate = (stored_energy_by_hand(plant, x + eps * x_dot) - stored_energy_by_hand(plant, x - eps * x_dot)) / (
            2 * eps
        )
        assert balance.stored_energy_rate == pytest.approx(rate, rel=1e-5, abs=1e-6 * scale)
        net = balance.electrical_input - balance.copper_loss - balance.friction_loss - balance.load_power
        assert net == pytest.approx(net_power_by_hand(plant, t, x, u), rel=1e-10, abs=1e-10 * scale)
        assert plant.stored_energy(x) == pytest.approx(stored_energy_by_hand(plant, x), rel=1e-12, abs=1e-12)
        checked += 1
    assert checked == 31


@pytest.mark.parametrize(
    ("L", "load"), [(0.0, "step"), (0.0, "sinusoid"), (1e-3, "step"), (1e-3, "sinusoid")], ids=lambda v: str(v)
)
def test_stored_energy_change_equals_integrated_net_power(L, load):
    """E(x(T)) - E(x(0)) = integral of (u.i - copper - friction - load power), RK4 over 0.2 s.

    The mismatch must be RK4 discretisation error: small, and falling ~16x when the step halves
    (a modelling inconsistency, e.g. a missing loss term, would give a step-independent mismatch).
    """
    built = _scenario({"motors.L": L, **LOAD_CASES[load]})
    plant = built.plant
    u = np.array([4.0, -2.5])  # fixed voltages: the arm moves against gravity, friction and load
    size = plant.state_size
    p = motor_vectors(plant)
    f = plant.friction

    def augmented(t, y):
        x = y[:size]
        qd = x[2:4]
        i = plant.current(x, u)
        electrical, copper = u @ i, np.sum(p["R"] * i**2)
        friction = (
            np.sum(p["B"] * (qd / p["r"]) ** 2) + (f.viscous * qd + f.coulomb * np.tanh(qd / f.velocity_scale)) @ qd
        )
        load_power = plant.load.torque(t) @ qd
        net = electrical - copper - friction - load_power
        return np.concatenate((plant.derivative(t, x, u), [net, abs(electrical), friction, load_power]))

    def integrate(step):
        y = np.concatenate((built.initial_state, np.zeros(4)))
        for k in range(int(round(0.2 / step))):
            y = rk4_step(augmented, k * step, y, step)
        return y

    e0 = plant.stored_energy(built.initial_state)
    mismatches = []
    for step in (4e-4, 2e-4):  # h / (L/R) = 0.4 and 0.2 for L = 1e-3: RK4 stable and in its asymptotic range
        y = integrate(step)
        x_end = y[:size]
        work, input_energy, friction_energy, load_energy = y[size:]
        mismatches.append(plant.stored_energy(x_end) - e0 - work)
    assert np.max(np.abs(x_end[2:4])) > 0.5  # it really moved
    # measured at h = 2e-4: ~1e-12 relative (L = 0), ~1.2e-7 relative (L = 1e-3, the current transient)
    tolerance = 1e-6 * input_energy
    # the check is sensitive: friction and load work are each far above the tolerance
    assert friction_energy > 1e3 * tolerance and abs(load_energy) > 1e3 * tolerance
    assert abs(mismatches[1]) <= tolerance, mismatches
    # fourth order: measured ratios 16.0 (L = 0) and 18.2 (L = 1e-3)
    ratio = mismatches[0] / mismatches[1]
    assert 12.0 < ratio < 24.0, mismatches


# =============================================================================================
# 8. L -> 0 recovers the quasi-static model (eq. 4)
# =============================================================================================
def test_inductive_model_converges_to_quasi_static_linearly_in_L():
    duration = 0.2  # L = 1e-5 needs 200 RK4 sub-steps per 1 ms period: ~8 s of the test's ~10 s
    reference = _simulate(edrm.scenarios.paper().with_({"simulation.duration": duration}).build())
    inductances = [1e-3, 1e-4, 1e-5]
    differences = []
    for L in inductances:
        built = edrm.scenarios.paper().with_({"simulation.duration": duration, "motors.L": L}).build()
        result = _simulate(built)
        npt.assert_array_equal(result.t, reference.t)
        differences.append(float(np.max(np.abs(result.q - reference.q))))
        if L == inductances[-1]:
            # the currents approach the quasi-static value of the held voltage: (u - Kb q'/r) / R
            quasi = (result.u[:-1] - 0.03 * result.qd[1:] / 0.01) / 1.0
            npt.assert_allclose(result.currents[1:], quasi, rtol=0, atol=1e-2 * np.max(np.abs(quasi)))
    differences = np.array(differences)
    assert np.all(np.diff(differences) < 0), differences
    ratios = differences[:-1] / differences[1:]
    # first order in L: each decade of L gives a decade of difference (measured 10.8 and 10.0)
    assert np.all((ratios > 6.0) & (ratios < 16.0)), ratios
    per_L = differences / np.array(inductances)
    assert per_L.max() / per_L.min() < 1.5, per_L
    assert differences[-1] < 1e-5  # L = 1e-5 H: within 10 urad of the quasi-static run


# =============================================================================================
# 9. Nominal model
# =============================================================================================
class TestNominalModel:
    def test_paper_factors(self):
        assert dict(PAPER_NOMINAL_FACTORS) == {
            "m1": 0.7,
            "m2": 0.7,
            "B": 0.7,
            "R": 0.7,
            "Jm": 0.7,
            "Km": 0.7,
            "Kb": 0.7,
        }

    def test_nominal_model_scales_exactly_the_named_parameters(self):
        plant = make_plant(L=(1e-3, 2e-3))
        nominal = nominal_model(plant, PAPER_NOMINAL_FACTORS)
        arm, true_arm = nominal.arm, plant.arm
        assert arm.m1 == true_arm.m1 * 0.7 and arm.m2 == true_arm.m2 * 0.7
        assert (arm.l1, arm.l2, arm.gravity) == (true_arm.l1, true_arm.l2, true_arm.gravity)
        for motor, true_motor in zip(nominal.motors, plant.motors, strict=True):
            for name in ("B", "R", "Jm", "Km", "Kb"):
                assert getattr(motor, name) == getattr(true_motor, name) * 0.7, name
            assert motor.r == true_motor.r
            assert motor.L == 0.0
        assert not nominal.has_inductance and nominal.state_size == 4
        assert nominal.friction.is_zero
        npt.assert_array_equal(nominal.friction.torque(np.array([1.0, -1.0])), [0.0, 0.0])
        assert nominal.load.is_zero
        npt.assert_array_equal(nominal.load.torque(1.0), [0.0, 0.0])
        # the true plant is untouched
        assert plant.arm.m1 == 3.0 and plant.motors[0] == MOTOR_1.__class__(
            **{**dataclasses.asdict(MOTOR_1), "L": 1e-3}
        )
        assert not plant.friction.is_zero and not plant.load.is_zero

    def test_nominal_dynamics_use_scaled_parameters(self):
        # Dbar = R Km^-1 (Jm r^-1 + r D): with R, Km, Jm and the masses all x0.7, Dbar is x0.7 exactly
        plant = make_plant()
        nominal = nominal_model(plant, PAPER_NOMINAL_FACTORS)
        q = np.array([0.3, 1.2])
        npt.assert_allclose(nominal.Dbar(q), 0.7 * plant.Dbar(q), rtol=1e-13)

    def test_scale_parameters_keeps_electrics_friction_load(self):
        plant = make_plant(L=(1e-3, 2e-3))
        scaled = scale_parameters(plant, {"L": 2.0, "l1": 1.5, "r": 0.5, "gravity": 0.5})
        assert [m.L for m in scaled.motors] == [2e-3, 4e-3]
        assert [m.r for m in scaled.motors] == [0.005, 0.01]
        assert scaled.arm.l1 == plant.arm.l1 * 1.5 and scaled.arm.l2 == plant.arm.l2
        assert scaled.arm.gravity == 9.81 * 0.5
        assert [m.R for m in scaled.motors] == [m.R for m in plant.motors]
        assert scaled.friction is plant.friction and scaled.load is plant.load

    def test_scale_parameters_empty_is_identity(self):
        plant = make_plant()
        scaled = scale_parameters(plant, {})
        assert scaled.arm == plant.arm and scaled.motors == plant.motors

    def test_built_scenario_nominal(self):
        built = edrm.scenarios.paper().build()
        assert built.nominal.arm.m1 == pytest.approx(2.1, rel=1e-15)
        assert built.nominal.motors[1].Km == pytest.approx(0.021, rel=1e-15)
        assert built.nominal.motors[0].r == 0.01

    @pytest.mark.parametrize("name", ["mass", "M1", "l3", "friction", ""])
    def test_unknown_name_rejected(self, name):
        with pytest.raises(ConfigError) as info:
            nominal_model(make_plant(), {name: 0.7})
        assert f"factors.{name}" in str(info.value)
        with pytest.raises(ConfigError):
            scale_parameters(make_plant(), {name: 0.7})

    @pytest.mark.parametrize("factor", [0.0, -0.7, float("nan"), float("inf"), "0.7", None])
    def test_bad_factor_rejected(self, factor):
        with pytest.raises(ConfigError, match=r"factors\.m1"):
            scale_parameters(make_plant(), {"m1": factor})


# =============================================================================================
# 10. Parameter validation
# =============================================================================================
BAD_POSITIVE = [-1.0, 0.0, float("nan"), float("inf"), -float("inf")]
BAD_NON_NEGATIVE = [-1e-9, float("nan"), float("inf")]


class TestParameterValidation:
    @pytest.mark.parametrize("value", BAD_POSITIVE)
    @pytest.mark.parametrize("name", ["R", "Km", "Kb", "r"])
    def test_motor_positive_fields(self, name, value):
        with pytest.raises(ConfigError, match=f"motors.{name}:"):
            DCMotor(**{name: value})

    @pytest.mark.parametrize("value", BAD_NON_NEGATIVE)
    @pytest.mark.parametrize("name", ["L", "Jm", "B"])
    def test_motor_non_negative_fields(self, name, value):
        with pytest.raises(ConfigError, match=f"motors.{name}:"):
            DCMotor(**{name: value})

    @pytest.mark.parametrize("name", ["L", "Jm", "B"])
    def test_motor_zero_allowed_where_documented(self, name):
        assert getattr(DCMotor(**{name: 0.0}), name) == 0.0

    @pytest.mark.parametrize("value", BAD_POSITIVE)
    @pytest.mark.parametrize("name", ["l1", "l2", "m1", "m2"])
    def test_arm_positive_fields(self, name, value):
        with pytest.raises(ConfigError, match=f"arm.{name}:"):
            TwoLinkPlanarArm(**{name: value})

    @pytest.mark.parametrize("value", BAD_NON_NEGATIVE)
    def test_arm_gravity(self, value):
        with pytest.raises(ConfigError, match=r"arm\.gravity:"):
            TwoLinkPlanarArm(gravity=value)

    @pytest.mark.parametrize("value", ["abc", None, [1.0]])
    def test_non_numbers_rejected(self, value):
        with pytest.raises(ConfigError, match=r"motors\.R:"):
            DCMotor(R=value)

    @pytest.mark.parametrize(
        ("kwargs", "field"),
        [
            ({"viscous": [-0.1, 0.0]}, "friction.viscous"),
            ({"coulomb": [0.0, float("nan")], "viscous": [0.0, 0.0]}, "friction.coulomb"),
            ({"viscous": [0.0, 0.0], "coulomb": [0.0, 0.0], "velocity_scale": 0.0}, "friction.velocity_scale"),
        ],
    )
    def test_friction(self, kwargs, field):
        with pytest.raises(ConfigError, match=field):
            JointFriction(**kwargs)

    def test_loads(self):
        with pytest.raises(ConfigError, match=r"load\.level"):
            StepLoad(level=[0.5, float("inf")])
        with pytest.raises(ConfigError, match=r"load\.start_time"):
            StepLoad(level=[0.5, 0.1], start_time=-1.0)
        with pytest.raises(ConfigError, match=r"load\.amplitude"):
            SinusoidalLoad(amplitude=[float("nan"), 0.0], frequency=1.0)
        with pytest.raises(ConfigError, match=r"load\.frequency"):
            SinusoidalLoad(amplitude=[0.1, 0.0], frequency=-1.0)
        npt.assert_array_equal(NoLoad(n_joints=3).torque(0.0), np.zeros(3))

    @pytest.mark.parametrize(
        ("key", "value"),
        [("motors.R", -1.0), ("motors.Km", float("nan")), ("motors.Jm", float("inf")), ("motors.L", -1e-3),
         ("arm.l1", 0.0), ("arm.m2", float("nan")), ("arm.gravity", -9.81), ("motors.B", [1e-4, -1e-4])],
    )  # fmt: skip
    def test_scenario_names_the_field(self, key, value):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            edrm.scenarios.paper().with_({key: value}).build()

    def test_parameter_objects_are_frozen(self):
        with pytest.raises(dataclasses.FrozenInstanceError):
            DCMotor().R = 2.0  # type: ignore[misc]
        with pytest.raises(dataclasses.FrozenInstanceError):
            PAPER_ARM.m1 = 2.0  # type: ignore[misc]
