"""``aif-cmab fit``: the precision and preferences that explain a log's choices (inverse active inference)."""

import time
from pathlib import Path

from evaluation.cli.common import add_replay_arguments, check_replay_arguments, replay_config_from


def add_parser(sub) -> None:
    """Add the ``fit`` command to the subparsers ``sub``."""
    fit = sub.add_parser(
        "fit",
        help="fit an agent's precision gamma and preference to the choices in a decision log",
        description="Replays the beliefs before every logged decision (the chosen back-end and EFE approximation), "
        "then samples gamma and the preference by NUTS from the choice model a_t ~ softmax(-gamma G_t(a; p)). "
        "Prior 'target': an unknown target label per segment (a stretch with one logged target; the log's "
        "preferences are not used otherwise), summed out, with p_target ~ Uniform(1/F, 1); 'dirichlet': any "
        "preference, Dirichlet(concentration). gamma ~ LogNormal(log 10, 1.5). Writes OUT/fit.nc (an ArviZ "
        "DataTree) and OUT/fit.png.",
    )
    fit.add_argument("log", help="a decision log (aif-cmab run --log, or aif-cmab log convert)")
    fit.add_argument("--prior", choices=("target", "dirichlet"), default="target", help="preference prior (default: target)")
    fit.add_argument(
        "--concentration",
        default="1",
        help="the Dirichlet prior's concentration: one number, or F comma-separated ones in the log's label order (default: 1)",
    )
    fit.add_argument(
        "--runs", choices=("joint", "each"), default="joint", help="one operator for all runs (joint, default) or parameters per run (each)"
    )
    add_replay_arguments(fit)
    fit.add_argument("--warmup", type=int, default=500, help="NUTS warmup steps per chain (default: 500)")
    fit.add_argument("--samples", type=int, default=500, help="NUTS draws per chain (default: 500)")
    fit.add_argument("--chains", type=int, default=2, help="NUTS chains, vectorised (default: 2)")
    fit.add_argument("--out", default="results/fit", help="folder for fit.nc and fit.png (default: results/fit)")
    fit.add_argument("--quiet", action="store_true", help="no progress bar")
    fit.set_defaults(func=handle)


def handle(args) -> int:
    from bandits.files import check_output_path
    from inference.validation import check_count

    for name in ("warmup", "samples", "chains"):
        check_count(getattr(args, name), f"--{name}")
    check_replay_arguments(args)
    try:
        args.concentration = [float(v) for v in str(args.concentration).split(",")]
    except ValueError:
        raise ValueError(f"--concentration must be numbers, got {args.concentration!r}") from None
    if len(args.concentration) == 1:
        args.concentration = args.concentration[0]
    check_output_path(args.out, what="--out", folder=True)
    from bandits.netcdf import write_netcdf
    from evaluation.logs import read_log
    from evaluation.logs.figures import plot_fit
    from evaluation.logs.inverse_aif import check_fit_inputs, fit_preferences
    from evaluation.logs.replay import replay_log

    log = read_log(args.log)
    check_fit_inputs(  # before the replay's work
        log, None, args.model, args.prior, args.concentration, runs=args.runs, num_chains=args.chains, num_samples=args.samples
    )
    t0 = time.perf_counter()
    config = replay_config_from(args, log)
    replay = replay_log(log, config=config, method=args.efe, precision=args.precision)
    t_replay = time.perf_counter() - t0
    tree = fit_preferences(
        log,
        replay,
        prior=args.prior,
        runs=args.runs,
        concentration=args.concentration,
        model=args.model,
        num_warmup=args.warmup,
        num_samples=args.samples,
        num_chains=args.chains,
        seed=args.seed,
        progress=not args.quiet,
        precision=args.precision,
    )
    tree.attrs.update({"log": str(args.log), "backend": args.backend, "efe": args.efe})
    out = Path(args.out)
    path = write_netcdf(tree, out / "fit.nc")
    figure = plot_fit(tree, out / "fit.png")
    print(f"wrote {path} and {figure} (replay {t_replay:.1f} s, total {time.perf_counter() - t0:.1f} s)")
    for line in summary_lines(tree):
        print(line)
    return 0


def summary_lines(tree) -> list[str]:
    """The fit in a few lines: gamma and p_target (mean and 90 % interval) per group, each segment's most probable target."""
    import numpy as np

    post = tree["posterior"].to_dataset()
    lines = []
    group_dim = post["gamma"].dims[-1]
    names = ["gamma"] + (["p_target"] if "p_target" in post else [])
    for g in post[group_dim].values[:10]:
        parts = []
        for name in names:
            v = post[name].sel({group_dim: g}).values.ravel()
            lo, hi = np.quantile(v, [0.05, 0.95])
            parts.append(f"{name} {v.mean():.3g} [{lo:.3g}, {hi:.3g}]")
        lines.append(f"  {group_dim} {g}: " + ", ".join(parts))
    if post.sizes[group_dim] > 10:
        lines.append(f"  ... {post.sizes[group_dim] - 10} more {group_dim}s in fit.nc")
    labels = list(post["outcome"].values)
    logged = np.atleast_1d(np.asarray(tree.attrs["segment_logged_target"]))
    key = "target_probs" if "target_probs" in post else "preference"
    mean = post[key].mean(("chain", "draw")).values
    agree = np.mean(mean.argmax(-1) == logged)
    what = "most probable target" if key == "target_probs" else "most preferred label"
    for s in range(min(len(logged), 6)):
        best = int(mean[s].argmax())
        lines.append(f"  segment {s}: {what} {labels[best]} ({mean[s, best]:.2f}); the log's own target {labels[logged[s]]}")
    lines.append(f"  the {what} is the log's own in {agree:.0%} of {len(logged)} segments")
    div = int(tree["sample_stats"]["diverging"].values.sum())
    lines.append(f"  NUTS: {div} divergent transitions" + ("" if div == 0 else " (read the posterior with care)"))
    return lines
