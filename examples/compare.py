"""A comparison of a few controllers on the same plant, nominal model, reference model and path.

Runs the paper's controller and three of the baselines it argues against (its ablation without
the uncertainty model, sliding mode with a boundary layer, time-delay estimation) on the
``paper`` preset and, with ``--trials N``, on the same N sampled true plants each. Prints the
markdown table (``ComparisonResult.to_markdown``) and writes ``comparison.md``,
``comparison.csv`` and ``fig_compare_error.png`` into the output folder.

Run::

    python examples/compare.py                             # 10 s, 100 sampled plants, into out/example-compare
    python examples/compare.py --trials 8 --duration 0.3 --workers 1 --out /tmp/compare
    python examples/compare.py --controllers proposed,smc,adrc --trials 0
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

import edrm
from edrm.plotting import plot_compare_error

DEFAULT_CONTROLLERS = "proposed,inverse-dynamics-pd,smc-boundary-layer,tde"


def main(argv: list[str] | None = None) -> None:
    """Parse the options, run the comparison, print its table and write the files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", default=DEFAULT_CONTROLLERS, help="comma-separated controller names")
    parser.add_argument("--trials", type=int, default=100, help="sampled plants per controller (0: none)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--out", type=Path, default=Path("out/example-compare"), help="output folder")
    args = parser.parse_args(argv)
    matplotlib.use("Agg")

    scenario = edrm.scenarios.paper().with_({"simulation.duration": args.duration})
    comparison = edrm.compare(scenario, controllers=args.controllers, trials=args.trials, workers=args.workers)
    table = comparison.to_markdown()
    print(table)
    best = min(comparison.metrics().items(), key=lambda item: item[1].rms_task_error_m)
    print(f"smallest rms task error: {best[0]} ({best[1].rms_task_error_m:.3g} m)")

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "comparison.md").write_text(table, encoding="utf-8")
    comparison.to_csv(args.out / "comparison.csv")
    plot_compare_error(comparison).savefig(args.out / "fig_compare_error.png")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
