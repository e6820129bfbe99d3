"""Reproduce the paper's simulation: the robust task-space controller on the two-link arm.

Runs the ``paper`` preset (10 s at 1 kHz, nominal model 0.7 x the true masses and motor constants),
prints its metrics next to those of the ablation (the same loops without the corrective term,
mu = 0), and saves the paper's three figures and ``metrics.json`` into the output folder.

Run::

    python examples/paper.py                          # the paper's settings, into out/example-paper
    python examples/paper.py --duration 0.3 --out /tmp/paper   # a quick look
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

import edrm
from edrm.plotting import save_paper_figures


def main(argv: list[str] | None = None) -> None:
    """Parse the options, simulate the preset and its ablation, write the figures and the metrics."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s (the paper: 10)")
    parser.add_argument("--out", type=Path, default=Path("out/example-paper"), help="output folder")
    args = parser.parse_args(argv)
    matplotlib.use("Agg")  # files only, no window

    # The preset is a frozen, validated Scenario; with_ makes a validated copy with some keys changed.
    scenario = edrm.scenarios.paper().with_({"simulation.duration": args.duration})
    result = edrm.simulate(scenario)  # the compiled core: every part is built in
    ablation = edrm.simulate(scenario.with_({"controller.corrective": False}))

    metrics, without = result.metrics(), ablation.metrics()
    print(f"{'metric':<28}{'proposed':>14}{'mu = 0':>14}")
    for key, value in metrics.items():
        print(
            f"{key:<28}{value:>14.4g}{without[key]:>14.4g}"
            if key != "steps"
            else f"{key:<28}{value:>14}{without[key]:>14}"
        )
    ratio = without.rms_task_error_m / metrics.rms_task_error_m
    print(f"the corrective term makes the rms task error {ratio:.0f} times smaller")

    # Compute first, plot separately: the figures are drawn from the logged result.
    args.out.mkdir(parents=True, exist_ok=True)
    for figure in save_paper_figures(result, args.out):
        print(f"wrote {figure}")
    (args.out / "metrics.json").write_text(json.dumps(metrics.as_dict(), indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out / 'metrics.json'}")


if __name__ == "__main__":
    main()
