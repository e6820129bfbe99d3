"""A Monte Carlo robustness study: the paper's controller on many sampled true plants.

Samples ``--trials`` true plants from the ``paper`` preset's ``[uncertainty]`` declaration (m1, m2
and each motor's B, R, Jm, Km, Kb uniform within +/-30 %), keeps the controller's nominal model,
and runs every trial on the compiled core. Prints the summary (median, 95th percentile and max
of a few metrics, the failures), re-runs the worst trial alone from its own seed, and writes
``trials.csv``, ``summary.json``, ``fig_mc_hist.png`` and the worst trial's figures
(``worst_trial/``) into the output folder. The same seed gives the same table whatever the
number of workers.

Run::

    python examples/monte_carlo.py                         # 1000 trials of 10 s, into out/example-mc
    python examples/monte_carlo.py --trials 8 --duration 0.3 --workers 1 --out /tmp/mc
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

import edrm
from edrm.plotting import plot_monte_carlo_histograms, save_paper_figures
from edrm.studies import resimulate_trial


def main(argv: list[str] | None = None) -> None:
    """Parse the options, run the study, print its summary and the worst trial, write the files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000, help="number of sampled plants")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time per trial, s")
    parser.add_argument("--seed", type=int, default=0, help="the study's seed")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--out", type=Path, default=Path("out/example-mc"), help="output folder")
    args = parser.parse_args(argv)
    matplotlib.use("Agg")

    scenario = edrm.scenarios.paper().with_({"simulation.duration": args.duration})
    study = edrm.monte_carlo(scenario, trials=args.trials, seed=args.seed, workers=args.workers)

    summary = study.summary()
    print(f"{summary['count']} trials, {summary['failures']} failed")
    for reason, count in summary["failure_reasons"].items():
        print(f"  {count} x {reason}")
    print(f"{'metric':<28}{'median':>12}{'p95':>12}{'max':>12}")
    for key in ("rms_task_error_m", "max_task_error_m", "max_abs_voltage_V", "voltage_total_variation_V"):
        values = summary["metrics"][key]
        print(f"{key:<28}{values['median']:>12.4g}{values['p95']:>12.4g}{values['max']:>12.4g}")

    # The worst trial (the first failed one, else the largest rms error) re-runs alone from its seed.
    row = study.worst_trial()
    seed = int(study.trial_seeds[row])
    outcome = edrm.monte_carlo_trial(scenario, seed=seed)
    sampled = ", ".join(f"{name} = {value:.4g}" for name, value in outcome.parameters.items())
    print(f"worst trial: {int(study.trial_indices[row])} (seed {seed}), {outcome.status}; {sampled}")
    if outcome.metrics is not None:
        print(f"worst trial rms_task_error_m = {outcome.metrics.rms_task_error_m:.4g}")

    args.out.mkdir(parents=True, exist_ok=True)
    study.to_csv(args.out / "trials.csv")
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    plot_monte_carlo_histograms(study).savefig(args.out / "fig_mc_hist.png")
    if outcome.status == "ok":  # a failed trial raises here; the CLI's montecarlo writes its partial run
        save_paper_figures(resimulate_trial(scenario, seed=seed), args.out / "worst_trial")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
