"""``aif-cmab plot``: regret curves of a results file."""

import argparse


def add_parser(sub) -> None:
    """Add the ``plot`` command to the subparsers ``sub``."""
    plot = sub.add_parser("plot", help="plot mean cumulative regret with 1-sigma bands per policy")
    plot.add_argument("results", help="a netCDF file written by 'aif-cmab run'")
    plot.add_argument("--out", default=None, help="PNG to write (default: the results path with .png)")
    plot.add_argument(
        "--regret",
        choices=("realized", "site", "pseudo"),
        default="realized",
        help="which regret to plot: the paper's realised regret (default), the site regret of its eq. 2, or the contextual pseudo-regret",
    )
    plot.add_argument("--realized", action="store_true", help=argparse.SUPPRESS)  # the default since site_regret
    plot.set_defaults(func=handle)


def handle(args) -> int:
    from pathlib import Path

    from bandits.files import check_input_path, check_output_path

    check_input_path(args.results, what="results file")
    out = str(check_output_path(args.out or Path(args.results).with_suffix(".png"), what="--out"))
    from evaluation.plots import plot_cumulative_regret
    from evaluation.results import open_results

    ds = open_results(args.results)
    scenario = ds.attrs.get("scenario", "")
    variable = {"realized": "realized_regret", "site": "site_regret", "pseudo": "cumulative_regret"}[args.regret]
    plot_cumulative_regret(ds, out, variable=variable, title=f"{scenario} preference: {ds.sizes['run']} runs, mean ± 1 sd")
    print(f"wrote {out}")
    return 0
