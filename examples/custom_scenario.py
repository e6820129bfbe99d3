"""A scenario of your own: p = 2 with gains by pole placement, armature inductance and a voltage limit.

Writes the same change to the ``paper`` preset twice, once as TOML text (what a scenario file
holds; every key left out keeps the preset's value) and once with ``Scenario.with_`` in Python,
checks that the two are the same scenario, prints the closed-loop eigenvalues of
Lambda - Psi mu (eq. 33) and the run's metrics, and writes ``scenario.toml`` (the exact scenario
that ran, ready for ``edrm run scenario.toml``) and ``metrics.json`` into the output folder.

Run::

    python examples/custom_scenario.py                     # 10 s, into out/example-scenario
    python examples/custom_scenario.py --duration 0.3 --out /tmp/scenario
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import edrm
from edrm.config import scenario_from_toml, scenario_to_toml

#: A second-order uncertainty model (alpha has p = 2 entries), its gains placed at four poles (1/s),
#: 1 mH of armature inductance the controller does not model, and a 30 V limit on the voltages.
SCENARIO_TOML = """
name = "p2-place"
description = "paper with p = 2 (pole placement), L = 1 mH and a 30 V limit"
[motors]
L = 1e-3
[controller]
alpha = [0.0, 0.0]
[controller.gains]
method = "place"
poles = [[-40.0, 0.0], [-60.0, 0.0], [-116.21, 172.91], [-116.21, -172.91]]
[simulation]
voltage_limit = 30.0
"""


def main(argv: list[str] | None = None) -> None:
    """Parse the options, build the scenario both ways, analyse and simulate it, write the files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--out", type=Path, default=Path("out/example-scenario"), help="output folder")
    args = parser.parse_args(argv)

    from_text = scenario_from_toml(SCENARIO_TOML)  # edrm.load_scenario("file.toml") reads a file
    from_python = edrm.scenarios.paper().with_(
        {
            "name": "p2-place",
            "description": "paper with p = 2 (pole placement), L = 1 mH and a 30 V limit",
            "motors.L": 1e-3,
            "controller.alpha": [0.0, 0.0],
            "controller.gains": {
                "method": "place",
                "poles": [[-40.0, 0.0], [-60.0, 0.0], [-116.21, 172.91], [-116.21, -172.91]],
            },
            "simulation.voltage_limit": 30.0,
        }
    )
    if from_text != from_python:
        raise SystemExit("the TOML text and the with_ call describe different scenarios")
    scenario = from_text.with_({"simulation.duration": args.duration})

    for axis, analysis in enumerate(edrm.analyze(scenario)):  # eq. 33-37, per task axis
        poles = ", ".join(f"{value:.2f}" for value in analysis.eigenvalues)
        print(f"axis {axis}: eigenvalues of Lambda - Psi mu: {poles}")

    result = edrm.simulate(scenario)
    metrics = result.metrics()
    for key, value in metrics.items():
        print(f"{key:<28}{value:>14.4g}" if key != "steps" else f"{key:<28}{value:>14}")

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scenario.toml").write_text(scenario_to_toml(scenario), encoding="utf-8")
    (args.out / "metrics.json").write_text(json.dumps(metrics.as_dict(), indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out / 'scenario.toml'} and {args.out / 'metrics.json'}")


if __name__ == "__main__":
    main()
