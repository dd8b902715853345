"""``aif-cmab log``: convert a CSV log into a decision log, or summarise one."""

from evaluation.cli.common import comma_names


def add_parser(sub) -> None:
    """Add the ``log`` command to the subparsers ``sub``."""
    log = sub.add_parser("log", help="convert a CSV log into a decision log (netCDF), or summarise a decision log")
    log_sub = log.add_subparsers(dest="log_command", metavar="LOG_COMMAND", required=True)
    convert = log_sub.add_parser(
        "convert",
        help="CSV (one row per decision and site) -> decision log netCDF",
        description="Columns: run (optional), step, site, chosen (1 on the chosen site's row), outcome (the label seen "
        "there), propensity (optional), target (optional, or --target), x0, x1, ... (the site's context). Every "
        "site's context is needed at every step: the EFE of the sites not chosen depends on them.",
    )
    convert.add_argument("csv", help="the CSV log")
    convert.add_argument("--labels", required=True, help="comma-separated label names, in the model's order")
    convert.add_argument("--target", default=None, help="the preferred label at every step, if the CSV has no target column")
    convert.add_argument("--p-target", type=float, default=0.8, help="the preference's probability on the target (default: 0.8)")
    convert.add_argument("--behaviour", default="csv", help="the behaviour policy's name, stored in the log (default: csv)")
    convert.add_argument("--out", required=True, help="decision log netCDF to write")
    show = log_sub.add_parser("show", help="sizes, behaviour policy and hit rate of a decision log")
    show.add_argument("log", help="a decision log")
    log.set_defaults(func=handle)


def handle(args) -> int:
    from evaluation.logs import read_log, write_log

    if args.log_command == "show":
        ds = read_log(args.log)
        print(
            f"{args.log}: {ds.sizes['run']} runs x {ds.sizes['step']} steps, {ds.sizes['arm']} sites, "
            f"{ds.sizes['feature']} features, {ds.sizes['outcome']} labels; behaviour {ds.attrs.get('behaviour', '?')}, "
            f"propensities {'recorded' if int(ds.attrs.get('has_propensity', 0)) else 'absent'}, "
            f"hit rate {float(ds['reward'].values.mean()):.3f}"
            + ("; simulated (psi and every site's outcome)" if "counterfactual_outcome" in ds else "")
        )
        return 0
    from bandits.files import check_output_path
    from evaluation.logs.csv_log import log_from_csv

    check_output_path(args.out, what="--out")
    if not 0.0 < args.p_target < 1.0:
        raise ValueError(f"--p-target must be in (0, 1), got {args.p_target}")
    labels = list(comma_names(args.labels, "--labels"))
    if len(labels) < 2:
        raise ValueError(f"--labels names {len(labels)} label(s); a log needs the model's labels, at least two")
    ds = log_from_csv(args.csv, labels=labels, target=args.target, p_target=args.p_target, behaviour=args.behaviour)
    path = write_log(ds, args.out)
    print(f"wrote {path}: {ds.sizes['run']} runs x {ds.sizes['step']} steps, {ds.sizes['arm']} sites, {ds.sizes['feature']} features")
    return 0
