"""``aif-cmab analyze-efe``: how the back-end and EFE approximation change the EFE, decisions and regret."""

import json
import time

from evaluation.cli.common import backend_help, comma_names, model_help, model_option_help, named_instance, parse_options
from inference.outcome_integrals import APPROXIMATIONS as ALL_APPROXIMATIONS

#: ``--quick``'s approximations: the paper's (laplace) and the reference's rule (mc); with the back-ends laplace
#: (the model's default) and nuts, the paper's pair and the reference pair, each through every stage.
QUICK_APPROXIMATIONS = ("laplace", "mc")


def add_parser(sub) -> None:
    """Add the ``analyze-efe`` command to the subparsers ``sub``."""
    efe = sub.add_parser(
        "analyze-efe",
        help="how the back-end and EFE approximation change EFE, decisions and regret",
        description="Takes decision states along real AIF trajectories, computes every back-end's belief on the same "
        "histories, evaluates the EFE of every arm under every approximation, and compares it with a reference "
        "(Monte Carlo over long NUTS draws, checked by ArviZ r_hat and ESS): relative EFE error, rank agreement of "
        "the arms, agreement of the chosen arm, KL between the action distributions, and the regret when each pair "
        "drives the agent. Writes OUT/efe_analysis.nc (an ArviZ DataTree: posterior and sample_stats of the reference "
        "NUTS draws, groups efe, efe_error, metrics, states, calibration, exploration, gamma_grid), OUT/summary.md, "
        "the approximation study OUT/ANALYSIS.md (aif-cmab report --analysis) and the figures.",
    )
    efe.add_argument("--out", default="results/efe", help="folder to write (default: results/efe)")
    efe.add_argument("--scenario", default="dynamic", help="scenario of the trajectories and regret runs (default: dynamic)")
    efe.add_argument("--instance", default="cuprite", help="cuprite (default), gaussian, or an instance file")
    efe.add_argument("--runs", type=int, default=None, help="trajectories (default: 2; --full: 10)")
    efe.add_argument("--state-steps", default=None, help="steps at which states are taken (default: 5,20,50; --full: 5,20,50,100,149)")
    efe.add_argument(
        "--backends",
        default=None,
        help="comma-separated back-ends to compare, of "
        + backend_help()
        + " (default: all; those that keep a history for a model without an online update)",
    )
    efe.add_argument(
        "--model",
        default="softmax_arm",
        help=model_help("softmax_arm") + " (one with a parameter per arm)",
    )
    efe.add_argument("--model-option", action="append", default=[], metavar="KEY=VALUE", help=model_option_help())
    efe.add_argument(
        "--approximations",
        default=None,
        help=f"EFE approximations (default: all registered, {','.join(ALL_APPROXIMATIONS)}; --quick: {','.join(QUICK_APPROXIMATIONS)})",
    )
    efe.add_argument("--reference-draws", type=int, default=500, help="reference NUTS draws per chain, 2 chains (default: 500)")
    efe.add_argument(
        "--keep-draws",
        type=int,
        default=100,
        help="reference NUTS draws per chain kept in efe_analysis.nc's posterior group, evenly thinned; "
        "0 keeps none (r_hat and ESS always use all of them; default: 100)",
    )
    efe.add_argument(
        "--regret-runs", type=int, default=None, help="runs of the experiment each pair drives, 0 to skip (default: 10; --full: 100)"
    )
    efe.add_argument("--regret-steps", type=int, default=None, help="steps of that experiment (default: 40; --full: 150)")
    efe.add_argument("--seed", type=int, default=0, help="PRNG seed (default: 0)")
    efe.add_argument(
        "--gammas",
        default=None,
        help="comma-separated precisions of the gamma grid: every pair is tuned on other draws over these and "
        "evaluated at its best one (the approximation study's item 4; default: no grid; costs one regret run per "
        "pair and gamma, plus one per pair)",
    )
    efe.add_argument(
        "--tuning-runs",
        type=int,
        default=None,
        help="runs of each tuning experiment of the gamma grid, on the tuning draws (default: --regret-runs; the "
        "paper's initial trials used 20); the evaluation at each pair's best gamma has --regret-runs",
    )
    _add_preset_and_checkpoint_arguments(efe)
    efe.set_defaults(func=handle)


def _add_preset_and_checkpoint_arguments(efe) -> None:
    """``--quick``, ``--full`` (one or the other), ``--checkpoint``, ``--no-checkpoint`` and ``--quiet``."""
    preset = efe.add_mutually_exclusive_group()
    preset.add_argument(
        "--quick",
        action="store_true",
        help="a smoke test of every stage at small sizes: the paper's pair and the reference pair only (back-ends "
        f"laplace (the model's own fast one) and nuts, approximations {','.join(QUICK_APPROXIMATIONS)}, unless --backends or "
        "--approximations "
        "say otherwise), 1 trajectory, states at steps 3 and 10, 2 x 6 regret steps; about 70 s with a cold compilation "
        "cache on 2 cores (aif-cmab bench --newcomer), the compilations dominating",
    )
    preset.add_argument(
        "--full",
        action="store_true",
        help="the paper's size: 50 states (10 trajectories x steps 5,20,50,100,149) and the regret of every pair at "
        "100 runs x 150 steps on the same draws; the summary gives each pair's paired regret difference against nuts + mc. "
        "Hours on 2 cores with all back-ends: interrupt it and run the same command again to resume (see --checkpoint)",
    )
    efe.add_argument(
        "--checkpoint",
        default=None,
        help="folder of the checkpoints (default: OUT/checkpoint): the states' EFE grid and each pair's regret are kept "
        "there as they are computed, and reused by a later run with the same options, instance, versions and code; "
        "analyses of other options may share a folder, each reusing the stages that do not read what they differ in",
    )
    efe.add_argument("--no-checkpoint", action="store_true", help="neither read nor write checkpoints")
    efe.add_argument("--quiet", action="store_true", help="no progress bar")


def _check_arguments(args, approximations: str) -> None:
    """The checks that need no JAX, first: a wrong name or size answers at once (:mod:`evaluation.cli.catalog`)."""
    from bandits.files import check_output_path
    from evaluation.cli import catalog
    from inference.backends import check_backend
    from inference.validation import check_seed  # imports no JAX
    from models.registry import check_model_options

    catalog.check_model_name(args.model)
    check_model_options(parse_options(args.model_option, flag="--model-option"))
    for name in comma_names(args.backends, "--backends"):
        check_backend(name)
    for name in comma_names(approximations, "--approximations"):
        catalog.check_approximation_name(name)
    if args.seed is not None:
        check_seed(args.seed, "--seed")
    catalog.check_instance_spec(args.instance)
    check_output_path(args.out, what="--out", folder=True)
    for flag, value, minimum in (
        ("--runs", args.runs, 1),
        ("--regret-runs", args.regret_runs, 0),
        ("--regret-steps", args.regret_steps, 1),
        ("--reference-draws", args.reference_draws, 1),
        ("--keep-draws", args.keep_draws, 0),
        ("--tuning-runs", args.tuning_runs, 1),
    ):
        if value is not None and value < minimum:
            raise ValueError(f"{flag} must be at least {minimum}, got {value}")


def _sizes(args) -> dict:
    """The analysis' sizes: the preset (default, ``--full`` or ``--quick``), then the sizes given on the command line."""
    sizes = dict(n_runs=2, state_steps="5,20,50", regret_runs=10, regret_steps=40, keep_draws=args.keep_draws)
    if args.full:
        sizes.update(n_runs=10, state_steps="5,20,50,100,149", regret_runs=100, regret_steps=150)
    if args.quick:
        sizes = dict(
            n_runs=1,
            state_steps="3,10",
            reference_draws=200,
            reference_warmup=150,
            regret_runs=2,
            regret_steps=6,
            keep_draws=min(args.keep_draws, 50),
            backend_options={"nuts": {"num_warmup": 50, "num_samples": 100}, "vi": {"num_steps": 200}},
            runner_options={"nuts": {"num_warmup": 10, "num_samples": 20}, "vi": {"num_steps": 20}},
        )
    else:
        sizes["reference_draws"] = args.reference_draws
    given = dict(n_runs=args.runs, state_steps=args.state_steps, regret_runs=args.regret_runs, regret_steps=args.regret_steps)
    sizes.update({k: v for k, v in given.items() if v is not None})  # a size given on the command line wins over a preset
    try:
        sizes["state_steps"] = tuple(int(s) for s in comma_names(sizes["state_steps"]))
    except ValueError:
        raise ValueError(f"--state-steps must be comma-separated integers, got {sizes['state_steps']!r}") from None
    if args.gammas is not None:
        try:
            sizes["gamma_grid"] = tuple(float(g) for g in comma_names(args.gammas))
        except ValueError:
            raise ValueError(f"--gammas must be comma-separated numbers, got {args.gammas!r}") from None
        if not sizes["gamma_grid"]:
            raise ValueError("--gammas is empty: give the precisions of the grid, e.g. --gammas 5,10,30,100")
        from evaluation.approximation_study.gamma_grid import check_gamma_grid

        check_gamma_grid(sizes["gamma_grid"])
        if args.tuning_runs is not None:
            sizes["tuning_runs"] = args.tuning_runs
    elif args.tuning_runs is not None:
        raise ValueError("--tuning-runs sizes the gamma grid's tuning: give --gammas too")
    from inference.validation import repeated  # imports NumPy: not at the CLI's parse time

    twice = repeated(sizes["state_steps"])  # checked as integers: 5 and 05 are one step
    if twice:
        raise ValueError(f"--state-steps lists {', '.join(map(str, twice))} twice; each is taken once")
    if not sizes["state_steps"] or min(sizes["state_steps"]) < 1:
        raise ValueError(f"--state-steps must be steps >= 1 (a state after at least one decision), got {args.state_steps!r}")
    return sizes


def _backends(args) -> str:
    """The back-ends compared: those given, or ``--quick``'s two, or every one that applies to the model."""
    from inference.backends import batch_backends, default_backend, keeps_history

    online = default_backend(args.model)
    if args.backends:
        return args.backends
    if args.quick:  # the model's own fast back-end (laplace for the paper's) and nuts, the reference's
        return f"{online},nuts"
    return ",".join((online,) * (not keeps_history(online)) + batch_backends())


def handle(args) -> int:
    from pathlib import Path

    from bandits.files import check_output_path, write_text

    approximations = args.approximations or ",".join(QUICK_APPROXIMATIONS if args.quick else ALL_APPROXIMATIONS)
    _check_arguments(args, approximations)
    sizes = _sizes(args)
    from evaluation.efe_analysis import AnalysisConfig, analyze_efe, summary_markdown, summary_table, write_analysis
    from evaluation.efe_plots import plot_all

    config = AnalysisConfig(
        scenario=args.scenario,
        backends=comma_names(_backends(args)),
        approximations=comma_names(approximations),
        seed=args.seed,
        model=args.model,
        model_options=parse_options(args.model_option, "--model-option"),
        **sizes,
    )
    check_output_path(args.out, what="--out", folder=True)
    t0 = time.perf_counter()
    instance = named_instance(args.instance)
    checkpoint = None if args.no_checkpoint else Path(args.checkpoint or Path(args.out) / "checkpoint")
    ds = analyze_efe(instance, config, progress=not args.quiet, precision=args.precision, checkpoint=checkpoint)
    reused = json.loads(ds.attrs["reused_checkpoints"])
    if reused:
        print(f"reused {len(reused)} checkpoint files from {checkpoint} (same options, instance, versions and code): {', '.join(reused)}")
    out = Path(args.out)
    path = write_analysis(ds, out / "efe_analysis.nc")
    figures = plot_all(ds, out)
    table = summary_table(ds).to_dataframe()
    write_text(out / "summary.md", summary_markdown(ds))
    from evaluation.approximation_study.study_report import write_study

    study = write_study(path, out / "ANALYSIS.md")
    print(f"wrote {path}, {out / 'summary.md'}, {study} and {len(figures)} figures ({time.perf_counter() - t0:.1f} s)")
    print(table.round(3).to_string())
    return 0
