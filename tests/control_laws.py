"""Two controllers written as ControlLaws, for the tests (named ``control_laws:PD`` and ``control_laws:PID``).

``PD``: a task-space PD with nominal bias and back-EMF compensation (no states, allocates nothing);
``PID``: the paper's outer loop with an integral of the task error (m states) held while the drive limits the
voltages (conditional integration), under the nominal inner loop (eq. 11); with a ``rate``, so it also runs in
continuous time.
"""

import json
import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from edrm.control import ControlLaw, inverse_dynamics_voltages, torque_voltages


class PDParameters(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: float = Field(4000.0, gt=0, description="stiffness, N/m")
    kd: float = Field(120.0, gt=0, description="damping, N s/m")


class PD(ControlLaw):
    Parameters = PDParameters

    @classmethod
    def search_space(cls, kind):
        from edrm.control import SearchSpace, TunedGain

        return SearchSpace(
            kind,
            (
                TunedGain("kp", 500.0, 20000.0, "log", "N/m", key="controller.parameters.kp"),
                TunedGain("kd", 10.0, 1000.0, "log", "N s/m", key="controller.parameters.kd"),
            ),
        )

    @classmethod
    def gains(cls, p, m, n, period):
        return (p.kp, p.kd, np.zeros(n))

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        kp, kd, torque = gains
        m, n = view.h.size, view.qd.size
        for j in range(n):
            torque[j] = 0.0
        for i in range(m):
            f = kp * (reference.position[i] - view.h[i]) + kd * (reference.velocity[i] - view.velocity[i])
            for j in range(n):
                torque[j] += view.jacobian[i, j] * f
        torque_voltages(view, torque, out)


class PIDParameters(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: float = 6400.0
    kd: float = 160.0
    ki: float = 2e4


class PID(ControlLaw):
    Parameters = PIDParameters

    @classmethod
    def state_size(cls, p, m, n):
        return m

    @classmethod
    def gains(cls, p, m, n, period):
        return (p.kp, p.kd, p.ki, np.zeros(m), np.zeros(n))

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        kp, kd, ki, command, qdd = gains
        for i in range(view.h.size):
            command[i] = (
                reference.acceleration[i]
                + kp * (reference.position[i] - view.h[i])
                + kd * (reference.velocity[i] - view.velocity[i])
                - ki * state[i]
            )
        inverse_dynamics_voltages(view, command, qdd, out)

    @staticmethod
    def update(gains, t, period, view, reference, state, voltages, applied, limited, next_state):
        for i in range(state.size):
            next_state[i] = state[i] if limited else state[i] + period * (view.h[i] - reference.position[i])

    @staticmethod
    def rate(gains, t, view, reference, state, voltages, applied, limited, out):
        for i in range(state.size):
            out[i] = 0.0 if limited else view.h[i] - reference.position[i]


class NotALaw:
    """A class that is not a ControlLaw (``control_laws:NotALaw`` is refused)."""


class NoVoltages(ControlLaw):
    """A ControlLaw without its voltages function (refused)."""


class NaNVoltages(ControlLaw):
    """A law whose voltages are NaN (refused before a run or study starts)."""

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        for j in range(out.size):
            out[j] = math.nan


class NotCompilable(ControlLaw):
    """A law numba cannot compile (it calls the json module): fine in Python, refused with numba's summary."""

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        scale = float(len(json.dumps([1.0])))
        for j in range(out.size):
            out[j] = scale * view.qd[j]


class AllocatingPD(PD):
    """``PD`` with its torque array made in every call (a law that allocates: its loop keeps reference counting)."""

    @classmethod
    def gains(cls, p, m, n, period):
        return (p.kp, p.kd)

    @staticmethod
    def voltages(gains, t, view, reference, state, out):
        kp, kd = gains
        force = kp * (reference.position - view.h) + kd * (reference.velocity - view.velocity)
        torque_voltages(view, view.jacobian.T @ force, out)
