"""The analyses committed for the docs site: copies without what the study does not read (``make study-data``)."""

from pathlib import Path

from evaluation.approximation_study.study_report import CONDITIONS
from evaluation.approximation_study.verdicts import prior_of

#: Variables a study does not read, left out of the analyses committed for the docs (:func:`strip_for_docs`).
DOCS_DROPPED = ("history_context", "context")


def strip_for_docs(analysis_path, out) -> Path:
    """A copy of an analysis file without what the study does not read: the reference draws (``posterior``,
    ``sample_stats``) and the histories' contexts (:data:`DOCS_DROPPED`); ``make study-data`` writes
    ``docs/study_data/`` with it. The study written from the copy equals the study of the original."""
    from evaluation.efe_analysis import open_analysis, write_analysis

    ds = open_analysis(analysis_path)
    ds = ds.drop_vars([v for v in ds.data_vars if v.startswith("ref_")] + [v for v in DOCS_DROPPED if v in ds])
    ds = ds.drop_dims([d for d in ("chain", "draw", "feature") if d in ds.dims])
    prior = prior_of(ds)  # an older analysis names its scenario only: the copy carries the prior itself
    if prior is not None:
        ds.attrs.update(prior_mean=prior[0], prior_var=prior[1])
    return write_analysis(ds, out)


def main(argv=None) -> int:
    """``python -m evaluation.approximation_study.docs_data STUDY OUT [--conditions C,...]``: :func:`strip_for_docs`
    of each of :data:`CONDITIONS` (or those named) in the folder STUDY (``make analysis``'s) into ``OUT/<condition>.nc``."""
    import argparse

    from evaluation.cli.common import comma_names

    parser = argparse.ArgumentParser(prog="python -m evaluation.approximation_study.docs_data", description=main.__doc__)
    parser.add_argument("study", help="folder of make analysis (results/study)")
    parser.add_argument("out", help="folder to write (docs/study_data)")
    parser.add_argument(
        "--conditions",
        default=",".join(CONDITIONS),
        help=f"comma-separated conditions to copy, of {', '.join(CONDITIONS)} (default: all); the others stay as they are",
    )
    args = parser.parse_args(argv)
    try:
        conditions = comma_names(args.conditions, "--conditions")
    except ValueError as err:
        parser.error(str(err))
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown or not conditions:
        parser.error(f"--conditions: unknown {', '.join(unknown) or '(none given)'}; the conditions are {', '.join(CONDITIONS)}")
    missing = [c for c in conditions if not (Path(args.study) / c / "efe_analysis.nc").is_file()]
    if missing:  # checked before any copy: all or nothing
        parser.error(f"no analysis file for {', '.join(missing)} in {args.study} (run make analysis first)")
    for condition in conditions:
        print(strip_for_docs(Path(args.study) / condition / "efe_analysis.nc", Path(args.out) / f"{condition}.nc"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
