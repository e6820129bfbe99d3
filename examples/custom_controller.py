"""A controller class of your own, run on the readable simulation path.

``TaskSpacePDGravity`` is a task-space PD law with gravity and back-EMF compensation on the
controller's nominal model (a Jacobian-transpose controller; Takegaki & Arimoto 1981), written
against the :class:`edrm.control.Controller` contract: it is an immutable object with no state
of its own, and :meth:`~TaskSpacePDGravity.evaluate` maps the measured joints and the reference
sample to armature voltages. It runs on the ``paper`` preset's plant, path, reference model and
nominal model with :func:`edrm.simulation.simulate_closed_loop` (a user's controller runs on the
readable Python path), and its metrics are printed next to the paper's controller's.

Run::

    python examples/custom_controller.py                   # 10 s, into out/example-controller
    python examples/custom_controller.py --duration 0.3 --out /tmp/controller
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np

import edrm
from edrm.control import ControlEvaluation, Controller, ReferenceSample, task_state
from edrm.models import ElectricallyDrivenArm
from edrm.simulation import simulate_closed_loop


@dataclass(frozen=True, kw_only=True, eq=False)
class TaskSpacePDGravity(Controller):
    """Jacobian-transpose PD in task space with gravity and back-EMF compensation.

    Joint torque ``tau = J^T (kp (hd - h) + kd (hd' - h')) + g_hat(q)``, turned into voltages with
    the nominal motor model at L = 0 (eq. 2-5): ``u = (R r / Km) tau + ((R B / Km + Kb) / r) q'``.
    The errors of the nominal model, and the missing feedforward of ``hd''``, are left to the PD
    loop, so its tracking error is larger than the paper's controller's.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The controller's (nominal) model.
    kp : float
        Task-space stiffness, N/m.
    kd : float
        Task-space damping, N s/m.
    """

    model: ElectricallyDrivenArm
    kp: float = 4000.0
    kd: float = 120.0

    @property
    def n_states(self) -> int:
        """No internal states: the law is static."""
        return 0

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        """Voltages at time ``t`` (s) from the measured ``q`` (rad), ``q'`` (rad/s) and the reference."""
        position, velocity, jacobian = task_state(self.model, q, qd)  # h, h', J with the nominal kinematics
        force = self.kp * (reference.position - position) + self.kd * (reference.velocity - velocity)
        torque = jacobian.T @ force + self.model.arm.gravity_torque(q)
        m = self.model
        voltages = (m.R * m.r / m.Km) * torque + ((m.R * m.B / m.Km + m.Kb) / m.r) * qd
        return ControlEvaluation(
            voltages=voltages, state_derivative=np.zeros(0), task_error=position - reference.position
        )


def main(argv: list[str] | None = None) -> None:
    """Parse the options, simulate both controllers on the same scenario, print and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--out", type=Path, default=Path("out/example-controller"), help="output folder")
    parser.add_argument("--kp", type=float, default=4000.0, help="task-space stiffness, N/m")
    parser.add_argument("--kd", type=float, default=120.0, help="task-space damping, N s/m")
    args = parser.parse_args(argv)
    matplotlib.use("Agg")

    scenario = edrm.scenarios.paper().with_({"simulation.duration": args.duration})
    built = scenario.build()  # plant, nominal model, path, reference model, initial state, options
    controller = TaskSpacePDGravity(model=built.nominal, kp=args.kp, kd=args.kd)
    result = simulate_closed_loop(
        plant=built.plant,
        controller=controller,
        path=built.path,
        reference_model=built.reference_model,
        initial_state=built.initial_state,
        options=built.options,
        name="pd-gravity",
        engine="readable",  # "auto" would choose it too, with a notice saying why
    )
    proposed = edrm.simulate(scenario)

    mine, paper = result.metrics(), proposed.metrics()
    print(f"{'metric':<28}{'pd-gravity':>14}{'proposed':>14}")
    for key in ("rms_task_error_m", "max_task_error_m", "max_abs_voltage_V", "rms_voltage_V"):
        print(f"{key:<28}{mine[key]:>14.4g}{paper[key]:>14.4g}")

    args.out.mkdir(parents=True, exist_ok=True)
    figure = result.plot_task_error()
    figure.savefig(args.out / "fig2_task_error.png")
    (args.out / "metrics.json").write_text(json.dumps(mine.as_dict(), indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out / 'fig2_task_error.png'} and {args.out / 'metrics.json'}")


if __name__ == "__main__":
    main()
