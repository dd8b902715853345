"""The checks the CLI makes before any work, without importing JAX, NumPyro or xarray.

A wrong ``--model``, ``--efe``, ``--mode``, ``--policies`` or ``--instance``,
and ``aif-cmab models``, answer in a fraction of a second: every registry is
data that imports nothing heavy (the arm models :data:`models.MODELS`, the
EFE approximations :data:`inference.outcome_integrals.APPROXIMATIONS`, the
policies :data:`bandits.policies.POLICIES`, the outcome modes
:data:`bandits.outcome_modes.MODES`, the instance names of
:mod:`bandits.scene.default`), and each check here is the registry's own, with
its message. Nothing is copied: a plug-in registered in this process is seen too.
"""

from bandits.outcome_modes import check_mode as _check_mode
from bandits.policies import POLICIES
from bandits.scene.default import check_instance_spec
from inference.outcome_integrals import APPROXIMATIONS
from models.registry import check_model_name

__all__ = ["check_approximation_name", "check_instance_spec", "check_mode", "check_model_name", "check_policy_names"]


def check_approximation_name(name: str | None) -> None:
    """Raise ``ValueError`` for an unknown EFE approximation (``None`` accepted), as
    :func:`inference.outcome_integrals.get_integrals` does."""
    if name is not None and name not in APPROXIMATIONS:
        raise ValueError(f"unknown EFE approximation {name!r}; choose one of {', '.join(APPROXIMATIONS)}")


def check_mode(mode: str | None) -> None:
    """Raise ``ValueError`` for an unknown outcome mode (``None``, the scenario's, accepted)."""
    if mode is not None:
        _check_mode(mode)


def check_policy_names(spec: str, extra=()) -> None:
    """Raise ``ValueError`` for a name in the comma-separated ``spec`` that is neither a policy nor in ``extra``.

    The cheap half of :func:`bandits.policies.parse_policies` (which also refuses an empty or repeated list).
    """
    known = list(POLICIES) + [n for n in extra if n not in POLICIES]
    for name in (s.strip() for s in spec.split(",")):
        if name and name not in known:
            raise ValueError(f"unknown policy {name!r}; choose from {', '.join(known)}")
