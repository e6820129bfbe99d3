"""A controller of your own, written as an ``edrm.control.ControlLaw``: task-space PD with bias compensation.

``TaskSpacePDGravity`` is a Jacobian-transpose PD law (Takegaki & Arimoto 1981) on the controller's nominal
model: a force ``f = kp (hd - h) + kd (hd' - h')`` per task axis, the joint torque ``J^T f`` on top of the
nominal bias (gravity, Coriolis, friction and load torques), and the motors' damping and back EMF compensated
(:func:`edrm.control.torque_voltages`). It is a ``ControlLaw``: typed parameters (``[controller.parameters]``
in a scenario), no state of its own, and one plain ``voltages`` function that edrm compiles into its closed
loop on URDF arms (the first run compiles it, in minutes; later runs load it from the cache).

It runs on the ``paper-urdf`` preset (the paper's two-link arm from its URDF) and on ``ur5-position``
(three UR5 joints, tool0's position), with each preset's plant, path, reference model and nominal model,
and its metrics are printed next to the paper's controller's. It writes ``fig2_task_error.png`` and
``metrics.json`` for ``paper-urdf`` into the output folder, and the same two files for ``ur5-position`` into
its ``ur5-position/`` subfolder.

In a scenario the same law is named by its module (importable: installed, or on PYTHONPATH)::

    [controller]
    kind = "custom_controller:TaskSpacePDGravity"

    [controller.parameters]
    kp = 4000.0
    kd = 120.0

Run::

    python examples/custom_controller.py                   # 10 s, into out/example-controller
    python examples/custom_controller.py --duration 0.3 --out /tmp/controller
    python examples/custom_controller.py --duration 0.3 --engine readable   # no compile, plain Python
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Literal

import matplotlib
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

import edrm
from edrm.control import ControlLaw, Controller, LawController, SearchSpace, TunedGain, torque_voltages
from edrm.plotting import plot_task_error
from edrm.simulation import SimulationResult, simulate_closed_loop

#: The two simulation paths a run may take (``--engine``).
Engine = Literal["compiled", "readable"]

#: The presets it runs on: the first one's files go into the output folder, the others' into subfolders.
PRESETS = ("paper-urdf", "ur5-position")


class TaskSpacePDGravity(ControlLaw):
    """Jacobian-transpose PD in task space with nominal bias and back-EMF compensation.

    With n joints and m = n task coordinates, per sample::

        f   = kp (hd - h) + kd (hd' - h')                       (m,)  N (N m for an orientation axis)
        tau = J^T f                                             (n,)  N m
        u   = R r / Km (tau + bias) + (R B / Km + Kb) / r q'    (n,)  V   (torque_voltages, eq. 2-5 at L = 0)

    ``bias`` is the nominal model's ``C(q, q') q' + g(q)`` plus its friction and load torques. The rotors'
    inertia, the nominal model's errors and the missing feedforward of ``hd''`` are left to the PD loop, so it
    tracks far less closely than the paper's controller. No internal state.
    """

    class Parameters(BaseModel):
        """``[controller.parameters]`` of :class:`TaskSpacePDGravity`."""

        model_config = ConfigDict(extra="forbid", frozen=True)

        kp: float = Field(4000.0, gt=0.0, description="task-space stiffness, N/m (per task axis)")
        kd: float = Field(120.0, gt=0.0, description="task-space damping, N s/m (per task axis)")

    colour = "tab:brown"

    @classmethod
    def gains(cls, parameters: Parameters, m: int, n: int, period: float) -> tuple:
        """``(kp, kd, torque)``: the gains (N/m, N s/m) and a work array of n joint torques (N m), made once per run."""
        return (float(parameters.kp), float(parameters.kd), np.zeros(n))

    @classmethod
    def search_space(cls, kind: str) -> SearchSpace:
        """What ``edrm tune`` may change: ``kp`` and ``kd``, each on a log scale."""
        return SearchSpace(
            kind,
            (
                TunedGain("kp", 500.0, 20000.0, "log", "N/m", key="controller.parameters.kp"),
                TunedGain("kd", 10.0, 1000.0, "log", "N s/m", key="controller.parameters.kd"),
            ),
        )

    @staticmethod
    def voltages(gains, t, view, reference, state, out):  # type: ignore[no-untyped-def]
        """Write the armature voltages (n, V) into ``out``; allocates nothing.

        ``gains`` is :meth:`gains`' tuple, ``t`` the time (s), ``view`` the nominal model at the measured joints
        (:class:`edrm.control.NominalView`), ``reference`` the reference at t (:class:`edrm.control.ReferenceView`),
        ``state`` empty (no internal state).
        """
        kp, kd, torque = gains
        m, n = view.jacobian.shape
        for i in range(m):  # the task-space force f (m), kept in `out` until the torques are known (m = n)
            out[i] = kp * (reference.position[i] - view.h[i]) + kd * (reference.velocity[i] - view.velocity[i])
        for j in range(n):  # tau = J^T f
            total = 0.0
            for i in range(m):
                total += view.jacobian[i, j] * out[i]
            torque[j] = total
        torque_voltages(view, torque, out)  # u = R r / Km (tau + bias) + (R B / Km + Kb) / r q'


def run(
    preset: str, parameters: TaskSpacePDGravity.Parameters, duration: float, engine: Engine
) -> tuple[SimulationResult, SimulationResult]:
    """``(pd-gravity result, proposed result)`` on ``preset`` for ``duration`` s, both on ``engine``."""
    scenario = edrm.scenarios.preset(preset).with_({"simulation.duration": duration})
    built = scenario.build()  # plant, nominal model, the paper's controller, path, reference model, options
    controller = LawController(
        law=TaskSpacePDGravity, kind="pd-gravity", parameters=parameters, model=built.nominal,
        period=built.options.period,
    )  # fmt: skip

    def closed_loop(closing: Controller, name: str) -> SimulationResult:
        return simulate_closed_loop(
            plant=built.plant, controller=closing, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, name=name, engine=engine,
        )  # fmt: skip

    return closed_loop(controller, "pd-gravity"), closed_loop(built.controller, "proposed")


def main(argv: list[str] | None = None) -> None:
    """Parse the options, simulate both controllers on each preset, print and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--out", type=Path, default=Path("out/example-controller"), help="output folder")
    parser.add_argument("--kp", type=float, default=4000.0, help="task-space stiffness, N/m")
    parser.add_argument("--kd", type=float, default=120.0, help="task-space damping, N s/m")
    parser.add_argument(
        "--engine", choices=("compiled", "readable"), default="compiled",
        help="compiled loop (compiles on first use) or the readable Python path",
    )  # fmt: skip
    args = parser.parse_args(argv)
    matplotlib.use("Agg")
    parameters = TaskSpacePDGravity.Parameters(kp=args.kp, kd=args.kd)

    for index, preset in enumerate(PRESETS):
        result, proposed = run(preset, parameters, args.duration, args.engine)
        mine, paper = result.metrics(), proposed.metrics()
        print(f"\n{preset} ({args.engine})")
        print(f"{'metric':<28}{'pd-gravity':>14}{'proposed':>14}")
        for key in ("rms_task_error_m", "max_task_error_m", "max_abs_voltage_V", "rms_voltage_V"):
            print(f"{key:<28}{mine[key]:>14.4g}{paper[key]:>14.4g}")

        folder = args.out if index == 0 else args.out / preset
        folder.mkdir(parents=True, exist_ok=True)
        plot_task_error(result).savefig(folder / "fig2_task_error.png")
        (folder / "metrics.json").write_text(json.dumps(mine.as_dict(), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {folder / 'fig2_task_error.png'} and {folder / 'metrics.json'}")


if __name__ == "__main__":
    main()
