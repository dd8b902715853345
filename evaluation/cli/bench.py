"""``aif-cmab bench``: the speed benchmark (:mod:`evaluation.bench`)."""

import time

from evaluation.cli.common import comma_names


def add_parser(sub) -> None:
    """Add the ``bench`` command to the subparsers ``sub``."""
    bench = sub.add_parser(
        "bench",
        help="time a decision, an experiment, the scaling in K, F, C and runs, float32, and the naive reference",
        description="(a) one decision (EFE of all arms + update), (b) 6 policies x 100 runs x 150 steps, (c) per-step "
        "cost as K, F, C, runs grow, (d) float32 vs float64, (e) the paper's D-dimensional Newton in NumPy/SciPy "
        "(evaluation/reference.py) and the speed-up over it. Prints a table with the targets and writes JSON.",
    )
    bench.add_argument("--quick", action="store_true", help="small sizes, for a smoke test")
    bench.add_argument(
        "--naive", default=None, help="a module file with the naive reference's functions (default: the packaged evaluation/reference.py)"
    )
    bench.add_argument("--no-naive", action="store_true", help="skip (e), the naive reference (about a minute)")
    bench.add_argument("--out", default=None, help="JSON to write (default: results/bench.json; results/accuracy.json with --accuracy)")
    bench.add_argument(
        "--accuracy",
        action="store_true",
        help="instead, the accuracy benchmark: every back-end (or those of --backends) on arms of the default instance after "
        "n = 5, 20, 50, 150 observations against a long NUTS reference (4 x 2000 draws, r-hat by ArviZ): posterior-mean "
        "error in reference sd (average and worst coordinate), sd ratio, predictive total variation at held-out contexts, "
        "seconds per update at 100 runs, beside the targets (about 30-60 minutes on 2 cores; --quick: a smoke test)",
    )
    bench.add_argument(
        "--backends",
        default="",
        help="also time one 100-run x 150-step AIF experiment (dynamic scenario, compilation included) "
        "with each of these comma-separated back-ends, e.g. laplace,laplace-batch,vi,nuts,smc "
        "(minutes each; default: none); with --accuracy, the back-ends compared (default: all)",
    )
    bench.add_argument(
        "--newcomer",
        action="store_true",
        help="instead, (i): what a newcomer waits for, each step a new process with empty caches (no default "
        "instance, no compilations): make run's steps (instance, both experiments, their plots, the initial trials, "
        "the report; RUNS=100, TRIAL_RUNS=20) and analyze-efe --quick, against their targets (make run <= 300 s, "
        "analyze-efe --quick <= 120 s); 15-20 minutes on 2 cores",
    )
    bench.add_argument(
        "--with-tests",
        action="store_true",
        help="with --newcomer, also the README's test command in a fresh git clone (target 360 s; 20-40 minutes on 2 cores)",
    )
    bench.set_defaults(func=handle)


def handle(args) -> int:
    from bandits.files import check_output_path, write_json
    from inference.backends import check_backend

    t0 = time.perf_counter()
    backends = list(comma_names(args.backends, "--backends"))
    for name in backends:
        check_backend(name)
    out = check_output_path(args.out or ("results/accuracy.json" if args.accuracy else "results/bench.json"), what="--out")
    if args.with_tests and not args.newcomer:
        raise ValueError("--with-tests belongs to --newcomer")
    if args.newcomer:
        if args.accuracy or args.quick or backends:
            raise ValueError("--newcomer times the newcomer's commands at their own sizes: without --accuracy, --quick or --backends")
        from evaluation.bench import machine_info, rows_table
        from evaluation.newcomer_bench import bench_newcomer, format_newcomer

        result = {"machine": machine_info(), "newcomer": bench_newcomer(tests=args.with_tests, progress=True)}
        result["bench_seconds"] = time.perf_counter() - t0
        write_json(out, result)
        print(rows_table(format_newcomer(result["newcomer"]), result["machine"]))
        print(f"wrote {out} ({result['bench_seconds']:.0f} s; the commands' output in {result['newcomer']['workdir']}/newcomer.log)")
        return 0
    if args.accuracy:
        from evaluation.accuracy import format_accuracy, run_accuracy_bench

        result = run_accuracy_bench(backends or None, quick=args.quick, progress=True)
        result["bench_seconds"] = time.perf_counter() - t0
        write_json(out, result)
        print(format_accuracy(result))
        print(f"wrote {out} ({result['bench_seconds']:.0f} s)")
        return 0
    from evaluation.bench import format_table, run_bench

    result = run_bench(quick=args.quick, naive=not args.no_naive, naive_path=args.naive, backends=backends)
    result["bench_seconds"] = time.perf_counter() - t0
    write_json(out, result)
    print(format_table(result))
    print(f"wrote {out} ({result['bench_seconds']:.0f} s)")
    return 0
