"""The ``aif-cmab`` command line.

    aif-cmab run --scenario dynamic --runs 100 --steps 150 --out results/dynamic.nc
    aif-cmab plot results/dynamic.nc --out results/dynamic.png

Bad input ends with a one-line error and exit status 2, never a traceback.
"""

import argparse
import sys
import time

from bandits.environment import MODES
from evaluation.scenarios import SCENARIOS

DESCRIPTION = """\
Contextual multi-armed bandits decided by active inference (Wakayama et al. 2024).

A robot picks, step after step, which of K survey sites to sample so that it
finds the mineral a scientist prefers. Each site is an arm with a softmax
outcome model over F mineral labels, driven by the context (a PCA-reduced
pixel spectrum) drawn at that site each step. Results are xarray Datasets in
netCDF, readable by xarray and ArviZ.
"""

POLICY_HELP = (
    "comma-separated policies: aif (active inference, gamma=30), ts (Thompson sampling), "
    "ucb (c=0.8), egreedy (epsilon=0.3), softmax (Boltzmann, tau=0.1), oracle (knows Theta*)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aif-cmab", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser(
        "run",
        help="run a Monte Carlo experiment and write its results to netCDF",
        description="Run every policy on the same pixel draws (common random numbers) and write one "
        "netCDF file with dims policy, run, step, arm, outcome.",
    )
    run.add_argument("--scenario", default="stationary", help=f"preference schedule: {', '.join(SCENARIOS)} (default: stationary)")
    run.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (default: 100)")
    run.add_argument("--steps", type=int, default=None, help="decision steps (default: the scenario's, 100 stationary, 150 dynamic)")
    run.add_argument("--policies", default="aif,ts,ucb,egreedy,softmax,oracle", help=POLICY_HELP)
    run.add_argument("--mode", default="label", help="outcome of a chosen site: label (the drawn pixel's label, the paper's) or model (a draw from softmax(Theta*))")
    run.add_argument("--backend", default="laplace", help="inference back-end (default: laplace, the online logit-space Laplace)")
    run.add_argument("--seed", type=int, default=0, help="PRNG seed of the experiment (default: 0)")
    run.add_argument("--out", default="results/results.nc", help="netCDF file to write (default: results/results.nc)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    plot = sub.add_parser("plot", help="plot mean cumulative regret with 1-sigma bands per policy")
    plot.add_argument("results", help="a netCDF file written by 'aif-cmab run'")
    plot.add_argument("--out", default=None, help="PNG to write (default: the results path with .png)")
    plot.add_argument("--realized", action="store_true", help="plot the realised regret instead of the pseudo-regret")
    return parser


def _run(args) -> int:
    from evaluation.experiment import run_scenario
    from evaluation.results import final_regret_table, write_netcdf

    if args.mode not in MODES:
        raise ValueError(f"unknown mode {args.mode!r}; choose one of {', '.join(MODES)}")
    if args.runs <= 0:
        raise ValueError(f"--runs must be positive, got {args.runs}")
    if args.steps is not None and args.steps <= 0:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    t0 = time.perf_counter()
    ds = run_scenario(
        args.scenario,
        policies=args.policies,
        n_runs=args.runs,
        n_steps=args.steps,
        mode=args.mode,
        seed=args.seed,
        backend=args.backend,
        progress=not args.quiet,
    )
    path = write_netcdf(ds, args.out)
    table = final_regret_table(ds)
    print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
    print(f"final cumulative pseudo-regret over {ds.sizes['run']} runs, {ds.sizes['step']} steps ({args.scenario}):")
    for name in table["policy"].values:
        row = table.sel(policy=name)
        print(f"  {name:>8}: {float(row['mean']):7.2f} ± {float(row['sd']):5.2f}  (median {float(row['median']):.2f})")
    return 0


def _plot(args) -> int:
    from pathlib import Path

    from evaluation.plots import plot_cumulative_regret
    from evaluation.results import open_results

    ds = open_results(args.results)
    out = args.out or str(Path(args.results).with_suffix(".png"))
    scenario = ds.attrs.get("scenario", "")
    variable = "realized_regret" if args.realized else "cumulative_regret"
    plot_cumulative_regret(ds, out, variable=variable, title=f"{scenario} preference: {ds.sizes['run']} runs, mean ± 1 sd")
    print(f"wrote {out}")
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return {"run": _run, "plot": _plot}[args.command](args)
    except (ValueError, OSError) as err:
        print(f"aif-cmab {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
