"""A controller with a state of its own, written as an ``edrm.control.ControlLaw``: task-space PID.

``TaskSpacePID`` is the paper's outer loop with an integral term, on its nominal inner loop (eq. 11)::

    v' = hd'' + kp (hd - h) + kd (hd' - h') - ki z,      z' = xi = h - hd

with ``z`` (m task coordinates, m s) the law's state: the integral of the task error. The inner loop
(:func:`edrm.control.inverse_dynamics_voltages`) turns the task acceleration ``v'`` into armature voltages with
the nominal arm-and-motor model. The integral is advanced once per control period (sampled data: forward Euler
with the measurements held, ``z[k+1] = z[k] + T xi[k]``) and holds on a sample where the drive's voltage or
current limit changed the voltages (anti-windup by conditional integration).

With the nominal model exact the task error obeys ``xi''' + kd xi'' + kp xi' + ki xi = 0``, stable for
``ki < kp kd`` (Routh-Hurwitz); the defaults put a double pole at -80 1/s and the integral's slow pole near
-ki / kp = -3 1/s.

It runs on ``paper-urdf`` and ``ur5-position`` next to the paper's controller, prints both's metrics, and
writes ``fig2_task_error.png`` and ``metrics.json`` for ``paper-urdf`` into the output folder and the same two
files for ``ur5-position`` into its ``ur5-position/`` subfolder. With ``--voltage-limit`` (V) the drives are
limited, so that the anti-windup acts.

Run::

    python examples/pid_controller.py                      # 10 s, into out/example-pid
    python examples/pid_controller.py --duration 0.3 --out /tmp/pid
    python examples/pid_controller.py --duration 0.3 --engine readable --voltage-limit 12
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Literal

import matplotlib
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

import edrm
from edrm.control import ControlLaw, Controller, LawController, inverse_dynamics_voltages
from edrm.plotting import plot_task_error
from edrm.simulation import SimulationResult, simulate_closed_loop

#: The two simulation paths a run may take (``--engine``).
Engine = Literal["compiled", "readable"]

#: The presets it runs on: the first one's files go into the output folder, the others' into subfolders.
PRESETS = ("paper-urdf", "ur5-position")


class TaskSpacePID(ControlLaw):
    """Task-space PID outer loop on the nominal inverse-dynamics inner loop, with conditional integration.

    Shapes: n joints, m = n task coordinates. Per sample, with ``z`` the state (m, m s)::

        v' = hd'' + kp (hd - h) + kd (hd' - h') - ki z      (m,)  m/s^2 (rad/s^2 for an orientation axis)
        u  = Dbar_hat(q) J^-1 (v' - J' q') + Cbar_hat        (n,)  V     (inverse_dynamics_voltages, eq. 11)

    and over the period ``z <- z + T (h - hd)``, or ``z`` held on a sample at a voltage or current limit.
    """

    class Parameters(BaseModel):
        """``[controller.parameters]`` of :class:`TaskSpacePID`."""

        model_config = ConfigDict(extra="forbid", frozen=True)

        kp: float = Field(6400.0, gt=0.0, description="proportional gain, 1/s^2 (per task axis)")
        kd: float = Field(160.0, gt=0.0, description="derivative gain, 1/s (per task axis)")
        ki: float = Field(2e4, ge=0.0, description="integral gain, 1/s^3 (per task axis); ki < kp kd")

        @field_validator("ki")
        @classmethod
        def _stable(cls, value: float, info: ValidationInfo) -> float:
            """``ki < kp kd``: the nominal error dynamics s^3 + kd s^2 + kp s + ki are stable (Routh-Hurwitz)."""
            kp, kd = info.data.get("kp"), info.data.get("kd")
            if kp is not None and kd is not None and value >= kp * kd:
                raise ValueError(f"ki < kp kd = {kp * kd:.6g} 1/s^3 is required for a stable error dynamics")
            return value

    colour = "tab:cyan"

    @classmethod
    def state_size(cls, parameters: Parameters, m: int, n: int) -> int:
        """The number of states, m: the integral z (m s) of the task error per task axis (zero at t = 0)."""
        return m

    @classmethod
    def gains(cls, parameters: Parameters, m: int, n: int, period: float) -> tuple:
        """``(kp, kd, ki, command, joint_acceleration)``: the gains (1/s^2, 1/s, 1/s^3) and two work arrays.

        ``command`` (m, m/s^2) holds v' and ``joint_acceleration`` (n, rad/s^2) the inner loop's q'': made once
        per run, so that a sample allocates nothing.
        """
        return (float(parameters.kp), float(parameters.kd), float(parameters.ki), np.zeros(m), np.zeros(n))

    @staticmethod
    def voltages(gains, t, view, reference, state, out):  # type: ignore[no-untyped-def]
        """Write the armature voltages (n, V) into ``out`` from v' (m, m/s^2); allocates nothing.

        ``t`` is the time (s), ``view`` the nominal model at the measured joints (:class:`edrm.control.NominalView`),
        ``reference`` the reference at t (:class:`edrm.control.ReferenceView`), ``state`` the integral z (m, m s).
        """
        kp, kd, ki, command, joint_acceleration = gains
        for i in range(command.size):
            command[i] = (
                reference.acceleration[i]
                + kp * (reference.position[i] - view.h[i])
                + kd * (reference.velocity[i] - view.velocity[i])
                - ki * state[i]
            )
        inverse_dynamics_voltages(view, command, joint_acceleration, out)

    @staticmethod
    def update(gains, t, period, view, reference, state, voltages, applied, limited, next_state):  # type: ignore[no-untyped-def]
        """Write z one period (s) later into ``next_state`` (m, m s): ``z + T (h - hd)``, or ``z`` when ``limited``.

        ``h`` and ``hd`` are the sample's (held over the period). ``voltages`` (n, V) is what the law asked for,
        ``applied`` (n, V) what the drive applied; ``limited`` is true where they differ: the integral then holds
        (conditional integration), so that it does not wind up while the drive cannot follow.
        """
        if limited:
            for i in range(state.size):
                next_state[i] = state[i]
        else:
            for i in range(state.size):
                next_state[i] = state[i] + period * (view.h[i] - reference.position[i])


def run(
    preset: str, parameters: TaskSpacePID.Parameters, duration: float, engine: Engine, limit: float | None
) -> tuple[SimulationResult, SimulationResult]:
    """``(pid result, proposed result)`` on ``preset`` for ``duration`` s, drives at ``limit`` V, on ``engine``."""
    changes: dict = {"simulation.duration": duration}
    if limit is not None:
        changes["simulation.voltage_limit"] = limit
    scenario = edrm.scenarios.preset(preset).with_(changes)
    built = scenario.build()  # plant, nominal model, the paper's controller, path, reference model, options
    controller = LawController(
        law=TaskSpacePID, kind="pid", parameters=parameters, model=built.nominal, period=built.options.period
    )

    def closed_loop(closing: Controller, name: str) -> SimulationResult:
        return simulate_closed_loop(
            plant=built.plant, controller=closing, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, name=name, engine=engine,
        )  # fmt: skip

    return closed_loop(controller, "pid"), closed_loop(built.controller, "proposed")


def main(argv: list[str] | None = None) -> None:
    """Parse the options, simulate both controllers on each preset, print and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--out", type=Path, default=Path("out/example-pid"), help="output folder")
    parser.add_argument("--kp", type=float, default=6400.0, help="proportional gain, 1/s^2")
    parser.add_argument("--kd", type=float, default=160.0, help="derivative gain, 1/s")
    parser.add_argument("--ki", type=float, default=2e4, help="integral gain, 1/s^3")
    parser.add_argument("--voltage-limit", type=float, default=None, help="drive voltage limit, V (default: none)")
    parser.add_argument(
        "--engine", choices=("compiled", "readable"), default="compiled",
        help="compiled loop (compiles on first use) or the readable Python path",
    )  # fmt: skip
    args = parser.parse_args(argv)
    matplotlib.use("Agg")
    parameters = TaskSpacePID.Parameters(kp=args.kp, kd=args.kd, ki=args.ki)

    for index, preset in enumerate(PRESETS):
        result, proposed = run(preset, parameters, args.duration, args.engine, args.voltage_limit)
        mine, paper = result.metrics(), proposed.metrics()
        print(f"\n{preset} ({args.engine})")
        print(f"{'metric':<28}{'pid':>14}{'proposed':>14}")
        for key in ("rms_task_error_m", "max_task_error_m", "max_abs_voltage_V", "rms_voltage_V"):
            print(f"{key:<28}{mine[key]:>14.4g}{paper[key]:>14.4g}")

        folder = args.out if index == 0 else args.out / preset
        folder.mkdir(parents=True, exist_ok=True)
        plot_task_error(result).savefig(folder / "fig2_task_error.png")
        (folder / "metrics.json").write_text(json.dumps(mine.as_dict(), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {folder / 'fig2_task_error.png'} and {folder / 'metrics.json'}")


if __name__ == "__main__":
    main()
