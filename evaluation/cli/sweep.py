"""``aif-cmab sweep``: a grid of experiments over Dask workers, one netCDF per cell."""


def add_parser(sub) -> None:
    """Add the ``sweep`` command to the subparsers ``sub``."""
    sweep = sub.add_parser(
        "sweep",
        help="run a grid of experiments as tasks, in-process or on Dask; resumable",
        description="Each cell (one policy, one scenario, one set of settings) writes its own netCDF file "
        "atomically, named by a hash of its configuration; finished cells are skipped when the sweep runs again, "
        "failed ones are retried, then recorded as failed-<hash>.json. Example spec: "
        "evaluation/sweep_specs/initial_trials.toml.",
    )
    sweep.add_argument("spec", help="sweep spec (TOML): [base] settings and [[grid]] blocks of lists")
    sweep.add_argument("--out", required=True, help="folder for the cell files")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="start a Dask LocalCluster of N worker processes")
    where.add_argument("--scheduler", default=None, help="address of a running Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the scheduler (default: 10)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=handle)


def handle(args) -> int:
    from bandits.files import check_input_path, check_output_path

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be positive, got {args.workers}")
    check_output_path(args.out, what="--out", folder=True)
    check_input_path(args.spec, what="sweep spec")  # before Dask and JAX load
    from evaluation.sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    summary = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet, timeout=args.timeout)
    print(
        f"sweep {spec['name']}: {len(summary['done'])} cells run, {len(summary['skipped'])} already complete, "
        f"{len(summary['failed'])} failed ({summary['seconds']:.1f} s) in {args.out}"
    )
    return 1 if summary["failed"] else 0
