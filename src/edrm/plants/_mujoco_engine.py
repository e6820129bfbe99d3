"""MuJoCo as the true plant: the arm and its motors built as a MuJoCo model, stepped by MuJoCo's RK4.

The model (:mod:`edrm.plants._mujoco_model`) has the arm's bodies, the rotors' reflected inertia as joint
armature, the motors' damping as joint damping and one actuator per motor; MuJoCo integrates it with its own
RK4 at ``period / substeps`` (the substeps of edrm's plant: ``simulation.substeps``, more with inductance).
Everything on the controller's side (the reference model, sensors, delay, saturation) stays edrm's, at the
control rate with the voltages held: the engine only moves the plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from edrm.plants._edrm_engine import substeps_for

if TYPE_CHECKING:
    from edrm.models import ElectricallyDrivenArm
    from edrm.plants._base import StepOptions
    from edrm.plants._mujoco_model import MujocoArm


def mujoco_unsupported_reason(plant: ElectricallyDrivenArm, options: StepOptions) -> str | None:
    """Why the MuJoCo plant cannot represent this run exactly (a sentence naming the option), or None."""
    from edrm.plants._mujoco_model import import_mujoco
    from edrm.plants._mujoco_model import mujoco_unsupported_reason as model_reason

    import_mujoco()  # a missing install is a ConfigError that says how to install it
    if options.control_mode != "sampled":
        return (
            f"simulation.control_mode = {options.control_mode!r} is not allowed with simulation.plant_engine = "
            "'mujoco': the controller runs at the control rate with the voltages held between samples; use 'sampled'"
        )
    return model_reason(plant)  # a URDF MuJoCo cannot import is refused by mujoco_stepper (ConfigError)


@dataclass(eq=False)
class MujocoStepper:
    """One run's MuJoCo model and data; :meth:`advance` writes edrm's state in, steps, and reads it back."""

    arm: MujocoArm
    data: Any  # mujoco.MjData
    substeps: int
    mujoco: Any  # the module

    def advance(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """See :meth:`edrm.plants.PlantStepper.advance`.

        The state is written into MuJoCo's data at every sample (the data hold nothing else that the step
        uses: no contacts, no warm-started constraints), so the engine follows edrm's state exactly. A step
        MuJoCo finds unstable (its bad-acceleration warning, after which MuJoCo would reset the data) gives a
        non-finite state, which the loop reports as divergence at the next sample.
        """
        arm, data, mujoco = self.arm, self.data, self.mujoco
        n = arm.qpos.size
        data.time = t
        data.qpos[arm.qpos] = x[:n]
        data.qvel[arm.dof] = x[n : 2 * n]
        if arm.act.size:
            data.act[arm.act] = x[2 * n :]
        data.ctrl[arm.actuator] = u
        bad = int(mujoco.mjtWarning.mjWARN_BADQACC)
        warnings_before = int(data.warning[bad].number)
        for _ in range(self.substeps):
            mujoco.mj_step(arm.model, data)
        out = np.empty_like(x)
        if int(data.warning[bad].number) != warnings_before:
            out[:] = np.nan
            return out
        out[:n] = data.qpos[arm.qpos]
        out[n : 2 * n] = data.qvel[arm.dof]
        if arm.act.size:
            out[2 * n :] = data.act[arm.act]
        return out


def mujoco_stepper(plant: ElectricallyDrivenArm, options: StepOptions) -> MujocoStepper:
    """The MuJoCo plant of one run (its RK4 step: the control period over edrm's substeps)."""
    from edrm.plants._mujoco_model import build_mujoco_arm, import_mujoco

    mujoco = import_mujoco()
    substeps = substeps_for(plant, options)
    arm = build_mujoco_arm(plant, timestep=options.period / substeps)
    return MujocoStepper(arm=arm, data=mujoco.MjData(arm.model), substeps=substeps, mujoco=mujoco)
