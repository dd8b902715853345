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
        "--analysis",
        nargs="+",
        default=None,
        metavar="PATH",
        help="instead: write the approximation study ANALYSIS.md and its figures beside each EFE analysis "
        "(PATH: efe_analysis.nc, or the folder of aif-cmab analyze-efe that holds it); with several, also one "
        "ANALYSIS.md across them (--out; default: in their common folder) with a row per condition",
    )
    report.add_argument(
        "--backends", default=None, help="with --analysis: the back-ends the study keeps (comma-separated; default: all the file has)"
    )
    report.add_argument(
        "--approximations", default=None, help="with --analysis: the approximations the study keeps (default: all the file has)"
    )
    report.add_argument(
        "--instance",
        default=None,
        help="instance file to summarise (default: the cached default instance when the results were "
        "run on it), cuprite for the default, none to skip; refused when the results were run on another",
    )
    report.add_argument("--instance-figures", default=None, help="folder with the instance figures to include (default: RESULTS/instance)")
    report.add_argument("--out", default=None, help="report path (default: RESULTS/REPORT.md)")
    report.set_defaults(func=handle)


def handle_analysis(args) -> int:
    """``report --analysis``: the approximation study of each analysis file, and one across them when there are several."""
    import os
    from pathlib import Path

    from bandits.files import check_input_path, check_output_path

    paths = [Path(p) / "efe_analysis.nc" if Path(p).is_dir() else Path(p) for p in args.analysis]
    for path in paths:
        check_input_path(path, what="analysis file")
    if len(set(p.resolve() for p in paths)) != len(paths):
        raise ValueError("--analysis names the same analysis file twice")
    single = len(paths) == 1
    combined = Path(args.out) if args.out else Path(os.path.commonpath([p.resolve().parent for p in paths])) / "ANALYSIS.md"
    for path in paths:
        check_output_path(combined if single and args.out else path.parent / "ANALYSIS.md", what="--out")
    if not single:
        check_output_path(combined, what="--out")
    from evaluation.approximation_study.study_report import read_study, select_pairs, write_conditions, write_study

    def names(text):
        return tuple(s.strip() for s in text.split(",") if s.strip()) if text else None

    def select(ds):
        return select_pairs(ds, names(args.backends), names(args.approximations))

    studies = [read_study(path, select) for path in paths]  # each file read once, for its page and for the table across them
    written = [write_study(path, combined if single and args.out else None, study=study) for path, study in zip(paths, studies)]
    if not single:
        written.append(write_conditions(paths, combined, studies=studies))
    print("wrote " + ", ".join(map(str, written)))
    return 0


def handle(args) -> int:
    from pathlib import Path

    from bandits.files import check_input_path, check_output_path

    if args.analysis is not None:
        return handle_analysis(args)
    if args.backends or args.approximations:
        raise ValueError("--backends and --approximations select the pairs of an approximation study: use them with --analysis")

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
