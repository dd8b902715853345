"""``aif-cmab report``: the paper-reproduction report of a results folder."""

from evaluation.cli.common import recorded_instance


def add_parser(sub) -> None:
    """Add the ``report`` command to the subparsers ``sub``."""
    report = sub.add_parser(
        "report",
        help="write REPORT.md: the paper's figures, the regret table and the paper's claims beside ours",
        description="Reads stationary.nc and dynamic.nc (and trials.nc when present) from RESULTS, writes the figures "
        "to RESULTS/figures/ and the report to RESULTS/REPORT.md.",
    )
    report.add_argument("results", nargs="?", default="results", help="folder with the results files (default: results)")
    report.add_argument(
        "--instance",
        default=None,
        help="instance file to summarise (default: the cached default instance when the results were "
        "run on it), cuprite for the default, none to skip; refused when the results were run on another",
    )
    report.add_argument("--instance-figures", default=None, help="folder with the instance figures to include (default: RESULTS/instance)")
    report.add_argument("--out", default=None, help="report path (default: RESULTS/REPORT.md)")
    report.set_defaults(func=handle)


def handle(args) -> int:
    from pathlib import Path

    from bandits.files import check_input_path, check_output_path

    check_output_path(args.out or Path(args.results) / "REPORT.md", what="--out")
    for name in ("stationary", "dynamic"):  # the two results the report reads, checked before anything loads
        check_input_path(Path(args.results) / f"{name}.nc", what="results file")
    if args.instance not in (None, "none"):
        from evaluation.cli.catalog import check_instance_spec

        check_instance_spec(args.instance)
    from bandits.scene import open_instance_dataset
    from bandits.scene.default import instance_path
    from evaluation.report import write_report

    if args.instance is None:  # the instance the results record: the default one, if they were run on it
        instance_ds = recorded_instance(Path(args.results))
    elif args.instance == "none":
        instance_ds = None
    else:
        instance_ds = open_instance_dataset(instance_path(args.instance, progress=True))
    figures = args.instance_figures or str(Path(args.results) / "instance")
    path = write_report(args.results, args.out, instance_ds=instance_ds, instance_figures=figures)
    print(f"wrote {path}")
    return 0
