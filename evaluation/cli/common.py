"""Helpers that several commands share: ``KEY=VALUE`` options, comma-separated names, instances by name, help texts from the registries."""


def comma_names(text, flag: str | None = None) -> tuple:
    """The names of a comma-separated list (``"laplace, nuts,"`` -> ``("laplace", "nuts")``), empty entries dropped.

    With ``flag``, a name given twice is refused: each name is compared (or timed) once, and a repeat
    used to be run twice and then fail where the results met.
    """
    from inference.validation import repeated  # imports no JAX

    names = tuple(s.strip() for s in (text or "").split(",") if s.strip())
    twice = repeated(names)
    if flag is not None and twice:
        raise ValueError(f"{flag} lists {', '.join(twice)} twice; each is taken once")
    return names


def parse_options(pairs, flag: str = "--backend-option") -> dict:
    """``["num_samples=200", "guide=normal", "contrast=false"]`` -> ``{"num_samples": 200, "guide": "normal", "contrast": False}``.

    Numbers are parsed, ``true``/``false`` (any case) become booleans and ``none`` becomes ``None``.

    Raises
    ------
    ValueError
        For an item without ``=``.
    """
    out = {}
    for item in pairs:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{flag} must be KEY=VALUE, got {item!r}")
        words = {"true": True, "false": False, "none": None}
        if value.strip().lower() in words:
            out[key.strip()] = words[value.strip().lower()]
            continue
        for cast in (int, float):
            try:
                value = cast(value)
                break
            except ValueError:
                continue
        out[key.strip()] = value
    return out


def named_instance(spec: str):
    """The instance ``spec`` names (``cuprite``, ``gaussian`` or a file), with a progress bar if it is built."""
    from bandits.scene.default import resolve_instance

    return resolve_instance(spec, progress=True)


def recorded_instance(results):
    """The default instance's Dataset when the results in ``results`` were run on it, else None (summarised from the results)."""
    import json

    import xarray as xr

    from bandits.scene import open_instance_dataset
    from bandits.scene.default import default_instance_path

    path = results / "stationary.nc"
    if not path.exists() or not default_instance_path().exists():
        return None
    with xr.open_dataset(path, engine="netcdf4") as ds:
        recorded = json.loads(ds.attrs.get("instance_provenance", "{}"))
    cached = open_instance_dataset(default_instance_path())
    return cached if json.loads(cached.attrs.get("provenance", "{}")) == recorded else None


def approximation_help(default: str | None = "laplace") -> str:
    """``--efe``'s help: every EFE approximation with its description, from :data:`inference.outcome_integrals.APPROXIMATIONS` (no JAX)."""
    from inference.outcome_integrals import APPROXIMATIONS

    return "; ".join(f"{name}{' (default)' if name == default else ''}: {entry.description}" for name, entry in APPROXIMATIONS.items())


def policy_help() -> str:
    """``--policies``' help: every registered policy with its description, from :data:`bandits.policies.POLICIES` (imports no JAX)."""
    from bandits.policies import POLICIES

    listed = ", ".join(f"{name} ({entry.description})" for name, entry in POLICIES.items())
    return (
        f"comma-separated policies: {listed}, or a label of the scenario such as 'egreedy (running)' "
        "(the classic policies on the running mean of rewards)"
    )


def backend_help() -> str:
    """``name (description), ...`` of every registered back-end, from :data:`inference.backends.BACKENDS` (imports no JAX)."""
    from inference.backends import BACKENDS

    return ", ".join(f"{name} ({entry.description})" for name, entry in BACKENDS.items())


def backend_option_help() -> str:
    """``--backend-option``'s help: each back-end's options, from :data:`inference.backends.BACKENDS` (imports no JAX)."""
    from inference.backends import BACKENDS

    listed = "; ".join(f"{name} {', '.join(entry.options)}" for name, entry in BACKENDS.items() if entry.options)
    return f"an option of the back-end, repeatable: {listed}"


def model_help(default: str | None = None) -> str:
    """``--model``'s help: every registered arm model with its description, from :data:`models.MODELS` (imports no JAX).

    ``default`` is marked as such (``None``: none is, the default coming from elsewhere).
    """
    from models.registry import MODELS

    listed = "; ".join(f"{name}{' (default)' if name == default else ''}: {entry.description}" for name, entry in MODELS.items())
    return f"arm model, a NumPyro program registered in models/ (see 'aif-cmab models'): {listed}"


def model_option_help() -> str:
    """``--model-option``'s help: each model's hyperparameters with their defaults, from :data:`models.MODELS`."""
    from models.registry import MODELS, PRIOR_ARGUMENTS

    def options(entry):
        return {k: v for k, v in entry.hyperparameters.items() if k not in PRIOR_ARGUMENTS}

    listed = "; ".join(
        f"{name} {', '.join(f'{k}={v}' for k, v in options(entry).items())}" for name, entry in MODELS.items() if options(entry)
    )
    return (
        f"a hyperparameter of the model's program, repeatable ({listed}); the prior's prior_mean and prior_var "
        "are the scenario's [prior] table"
    )


def mode_help() -> str:
    """``--mode``'s help: every outcome mode with what it yields, from :data:`bandits.outcome_modes.MODES`."""
    from bandits.outcome_modes import MODES

    return "outcome of a chosen site: " + "; ".join(f"{name}: {meaning}" for name, meaning in MODES.items())


def add_replay_arguments(parser) -> None:
    """The options of ``fit`` and ``ope`` that say how a log's beliefs are replayed (:mod:`evaluation.logs.replay`)."""
    parser.add_argument(
        "--backend", default="laplace", help="inference back-end of the replayed beliefs: " + backend_help() + " (default: laplace)"
    )
    parser.add_argument("--backend-option", action="append", default=[], metavar="KEY=VALUE", help=backend_option_help())
    parser.add_argument("--model", default="softmax_arm", help=model_help("softmax_arm"))
    parser.add_argument("--prior-mean", type=float, default=0.5, help="prior mean of every coefficient (default: 0.5, the paper's)")
    parser.add_argument("--prior-var", type=float, default=5.0, help="prior variance of every coefficient (default: 5, the paper's)")
    parser.add_argument(
        "--efe",
        default="laplace",
        help=f"EFE approximation of the replayed predictive and ambiguity: {approximation_help()}",
    )
    parser.add_argument("--seed", type=int, default=0, help="PRNG seed of the replay and the sampler (default: 0)")


def check_replay_arguments(args) -> None:
    """The JAX-free checks of :func:`add_replay_arguments`' options."""
    import math

    from evaluation.cli import catalog
    from inference.backends import check_backend
    from inference.validation import check_seed

    check_backend(args.backend)
    catalog.check_model_name(args.model)
    catalog.check_approximation_name(args.efe)
    check_seed(args.seed, "--seed")
    if not math.isfinite(args.prior_mean):
        raise ValueError(f"--prior-mean must be finite, got {args.prior_mean}")
    if not (math.isfinite(args.prior_var) and args.prior_var > 0):
        raise ValueError(f"--prior-var must be positive and finite, got {args.prior_var}")


def replay_config_from(args, log):
    """The replay's :class:`~evaluation.runner.ExperimentConfig` from the parsed options and the log."""
    from evaluation.logs.replay import replay_config

    return replay_config(
        log,
        backend=args.backend,
        backend_options=parse_options(args.backend_option),
        model=args.model,
        prior_mean=args.prior_mean,
        prior_var=args.prior_var,
        seed=args.seed,
    )
