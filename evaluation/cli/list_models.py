"""``aif-cmab models``: the registered arm models and their hyperparameters."""


def add_parser(sub) -> None:
    """Add the ``models`` command to the subparsers ``sub``."""
    models = sub.add_parser(
        "models",
        help="list the registered arm models (NumPyro programs) and their hyperparameters",
        description="List the arm models registered in models/ (the contract: models/contract.py).",
    )
    models.set_defaults(func=handle)


def handle(args) -> int:
    from models.registry import MODELS  # data, no JAX: the listing answers at once

    for name, model in MODELS.items():
        hyper = ", ".join(f"{k}={v}" for k, v in model.hyperparameters.items()) or "none"
        kinds = [k for k, on in (("binary", model.binary), ("pooled", model.pooled), ("softmax layout", model.softmax_layout)) if on]
        print(f"{name}: {model.description}")
        print(f"    latent {', '.join(model.latent)}; hyperparameters {hyper}" + (f"; {', '.join(kinds)}" if kinds else ""))
    return 0
