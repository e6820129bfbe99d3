"""The peer a user would write: a lean RK4 loop of an electrically driven URDF arm with Pinocchio called from Python.

The plant is Pinocchio's ABA with the motors' reflected rotor inertia as the model's armature
(``Jm / r^2``) and the motor torque ``Km / r (u - Kb q' / r) / R - B q' / r^2``, integrated by RK4 at the
control period with zero-order hold; the controller is the task-space inverse dynamics of eq. (11) and
(14) with the nominal model (CRBA, non-linear effects, the frame Jacobian, J' q' from the frame's classical
acceleration at q'' = 0) tracking the pose task's reference (no corrective term, no metrics, no checks).
It is a timing peer for ``edrm bench``, not a part of edrm's simulator.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from edrm.config import Scenario


def pinocchio_loop(scenario: Scenario) -> np.ndarray:
    """Run ``scenario`` (a URDF arm with a position or pose task) through the lean loop; returns q at the end.

    The outer loop is eq. (14) with V = V_d (no corrective term): ``h'' = a0 (V_d - h) - a1 h'``, the reference
    model's own dynamics. It assumes the arm's joints in the URDF's order (``arm.joints`` left out).
    """
    if scenario.arm.kind != "urdf" or scenario.arm.joints is not None:
        raise ValueError("the Pinocchio loop peer takes a URDF arm with its joints in the file's order")
    from edrm._rotations import right_jacobian_inverse
    from edrm.models._urdf import import_pinocchio

    pin: Any = import_pinocchio("arm")
    built = scenario.build()
    plant, nominal = built.plant, built.nominal
    options = built.options
    arm: Any = plant.arm
    model, nominal_model = arm._model.copy(), nominal.arm._model.copy()  # type: ignore[attr-defined]
    model.armature = plant.Jm / plant.r**2
    nominal_model.armature = nominal.Jm / nominal.r**2
    data, nominal_data = model.createData(), nominal_model.createData()
    frame = nominal_model.getFrameId(arm.tip_frame)
    n, m = plant.n_joints, arm.n_task
    a0, a1 = built.reference_model.a0, built.reference_model.a1
    period = options.period
    times = np.arange(options.control_periods + 1) * period
    path = built.path.positions(times)
    reference_rotation = np.array(arm.reference_orientation).reshape(3, 3)
    gain, damping = plant.Km / (plant.R * plant.r), plant.B / plant.r**2 + plant.Km * plant.Kb / (plant.R * plant.r**2)
    nominal_gain = nominal.R * nominal.r / nominal.Km
    nominal_velocity = (nominal.R * nominal.B / nominal.Km + nominal.Kb) / nominal.r
    pose = m == 6

    def acceleration(q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        return pin.aba(model, data, q, qd, gain * u - damping * qd)

    x = built.initial_state[: 2 * n].copy()
    for k in range(times.size - 1):
        q, qd = x[:n], x[n:]
        pin.forwardKinematics(nominal_model, nominal_data, q, qd, np.zeros(n))
        pin.updateFramePlacement(nominal_model, nominal_data, frame)
        placement = nominal_data.oMf[frame]
        jacobian = pin.computeFrameJacobian(nominal_model, nominal_data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        drift = pin.getFrameClassicalAcceleration(nominal_model, nominal_data, frame, pin.LOCAL_WORLD_ALIGNED)
        h = placement.translation
        task_jacobian, task_drift = jacobian[:3], drift.linear
        if pose:  # the orientation rows of the analytic Jacobian (drift of J_r^-1 left out: a peer, not a model)
            phi = pin.log3(reference_rotation.T @ placement.rotation)
            body = placement.rotation.T @ jacobian[3:]
            inverse = right_jacobian_inverse(phi)
            h = np.concatenate((h, phi))
            task_jacobian = np.vstack((task_jacobian, inverse @ body))
            task_drift = np.concatenate((task_drift, inverse @ (placement.rotation.T @ drift.angular)))
        velocity = task_jacobian @ qd
        outer = a0 * path[k] - a1 * velocity - a0 * h
        qacc = np.linalg.solve(task_jacobian, outer - task_drift)
        mass = pin.crba(nominal_model, nominal_data, q)
        bias = pin.nonLinearEffects(nominal_model, nominal_data, q, qd)
        u = nominal_gain * (mass @ qacc + nominal.Jm / nominal.r**2 * qacc + bias) + nominal_velocity * qd
        k1 = np.concatenate((qd, acceleration(q, qd, u)))
        y = x + 0.5 * period * k1
        k2 = np.concatenate((y[n:], acceleration(y[:n], y[n:], u)))
        y = x + 0.5 * period * k2
        k3 = np.concatenate((y[n:], acceleration(y[:n], y[n:], u)))
        y = x + period * k3
        k4 = np.concatenate((y[n:], acceleration(y[:n], y[n:], u)))
        x = x + (period / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return x[:n]
