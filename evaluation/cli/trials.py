"""``aif-cmab trials``: the paper's initial-trials grid."""

import time

from evaluation.cli.common import named_instance


def add_parser(sub) -> None:
    """Add the ``trials`` command to the subparsers ``sub``."""
    trials = sub.add_parser(
        "trials",
        help="the paper's initial trials: a hyperparameter grid and the regret of each setting",
        description="Runs every setting of the grid (default: the packaged initial_trials.toml: epsilon, tau, c, "
        "gamma at three values each) on each scenario, all settings on the same pixel draws, and writes the final "
        "regret per (scenario, setting, run) to netCDF.",
    )
    trials.add_argument("--grid", default=None, help="a trials TOML file (default: the packaged initial_trials.toml)")
    trials.add_argument("--runs", type=int, default=None, help="runs per setting (default: the file's, 20)")
    trials.add_argument("--instance", default="cuprite", help="as for 'run' (default: cuprite)")
    trials.add_argument("--out", default="results/trials.nc", help="netCDF to write (default: results/trials.nc)")
    trials.add_argument("--quiet", action="store_true", help="no progress bar")
    trials.set_defaults(func=handle)


def handle(args) -> int:
    from bandits.files import check_output_path
    from evaluation.cli.catalog import check_instance_spec

    if args.runs is not None and args.runs < 2:
        raise ValueError(f"--runs must be at least 2, got {args.runs}")
    check_output_path(args.out, what="--out")
    check_instance_spec(args.instance)
    from bandits.netcdf import write_netcdf
    from evaluation.trials import load_trials, run_trials

    trials = load_trials(args.grid)
    t0 = time.perf_counter()
    ds = run_trials(trials, instance=named_instance(args.instance), n_runs=args.runs, progress=not args.quiet, precision=args.precision)
    path = write_netcdf(ds, args.out)
    print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
    for scen in ds["scenario"].values:
        print(f"{scen}: mean final regret over {ds.sizes['run']} runs")
        for setting in ds["setting"].values:
            cell = ds.sel(scenario=scen, setting=setting)
            print(f"  {setting:>22}: {float(cell['mean']):6.2f} ± {float(cell['se']):4.2f}")
    return 0
