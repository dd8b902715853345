"""Arm-selection policies: strategy objects with a pure ``select(key, view)``.

CLI names: ``aif``, ``ts``, ``ucb``, ``egreedy``, ``softmax``, ``oracle``,
``ids`` (information-directed sampling) and ``bayes-ucb``. The three classic
policies (``ucb``, ``egreedy``, ``softmax``) take ``statistics="target"`` (the
hit rate of the current target, from per-arm label counts) or ``"running"``
(the running mean of rewards as collected, the paper's form).
"""

from collections.abc import Callable
from typing import NamedTuple

from models._lazy import lazy_exports, load, register_entry


class PolicyEntry(NamedTuple):
    """A registered policy.

    Attributes
    ----------
    description : str
        One line with the paper's hyperparameters, shown by the CLI's help.
    factory : str or callable
        ``"module:Class"`` (imported when a policy is made) or the class itself.
    uses_belief, uses_truth : bool
        The class's own flags (:mod:`bandits.policies.base`), here so that
        naming and sorting policies imports nothing; the conformance suite
        holds them equal to the class's.
    statistics : bool
        A classic policy that takes ``statistics="target"`` or ``"running"``.
    knows : str
        What the policy knows when it decides, for the report's table (one line).
    color : str, optional
        Its colour in the figures (a Matplotlib colour); ``None`` takes the next of the cycle.
    """

    description: str
    factory: str | Callable
    uses_belief: bool
    uses_truth: bool = False
    statistics: bool = False
    knows: str = ""
    color: str | None = None


#: CLI name -> policy, whose class has the paper's hyperparameters as defaults.
#: What a classic policy on the target's hit rate knows (``statistics="target"``, the default).
_COUNTS = "per-site label counts, from which the hit rate of the current target; no context"

POLICIES: dict[str, PolicyEntry] = {
    "aif": PolicyEntry(
        "active inference, gamma=30",
        "bandits.policies.active_inference:ActiveInference",
        uses_belief=True,
        knows="its Bayesian belief per site, each site's context now, the full preference p(o)",
        color="tab:orange",
    ),
    "ts": PolicyEntry(
        "Thompson sampling",
        "bandits.policies.thompson:ThompsonSampling",
        uses_belief=True,
        knows="its belief per site, each site's context now, the current target",
        color="tab:blue",
    ),
    "ucb": PolicyEntry(
        "UCB, c=0.8",
        "bandits.policies.ucb:UCB",
        uses_belief=False,
        statistics=True,
        knows=_COUNTS,
        color="tab:green",
    ),
    "egreedy": PolicyEntry(
        "epsilon-greedy, epsilon=0.3",
        "bandits.policies.epsilon_greedy:EpsilonGreedy",
        uses_belief=False,
        statistics=True,
        knows=_COUNTS,
        color="tab:purple",
    ),
    "softmax": PolicyEntry(
        "Boltzmann, tau=0.1",
        "bandits.policies.boltzmann:Boltzmann",
        uses_belief=False,
        statistics=True,
        knows=_COUNTS,
        color="gold",
    ),
    "oracle": PolicyEntry(
        "knows Theta*",
        "bandits.policies.oracle:Oracle",
        uses_belief=False,
        uses_truth=True,
        knows="Theta* and the pixel each site shows now: picks the site of highest psi (the realised regret's reference)",
        color="black",
    ),
    "ids": PolicyEntry(
        "information-directed sampling",
        "bandits.policies.information_directed:InformationDirectedSampling",
        uses_belief=True,
        knows="its belief per site, each site's context now, the current target (variance-based information gain)",
        color="tab:red",
    ),
    "bayes-ucb": PolicyEntry(
        "Bayes-UCB, c=0",
        "bandits.policies.bayes_ucb:BayesUCB",
        uses_belief=True,
        knows="its belief per site, each site's context now, the current target, the horizon T",
        color="tab:brown",
    ),
}


def register_policy(name: str, entry: PolicyEntry, *, replace: bool = False) -> PolicyEntry:
    """Add ``entry`` to :data:`POLICIES` under ``name`` (``replace=True`` to change a registered one).

    Raises
    ------
    ValueError
        If ``name`` is taken and ``replace`` is False, or ``entry`` is not a :class:`PolicyEntry`.
    """
    return register_entry(POLICIES, name, entry, "a policy", replace=replace)


def policy_class(name: str) -> type:
    """The class of the policy ``name``, its module imported now.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose from {', '.join(POLICIES)}")
    return load(POLICIES[name].factory)


def classic_kinds() -> tuple[str, ...]:
    """The registered policies that take ``statistics`` (their mean rewards from the target's hit rate or the running mean)."""
    return tuple(name for name, entry in POLICIES.items() if entry.statistics)


def policy_kind(policy) -> str:
    """The registry name of ``policy``'s class (``"egreedy"`` for ``EpsilonGreedy(statistics="running")`` too).

    Raises
    ------
    ValueError
        For an object of a class that is not registered in :data:`POLICIES`.
    """
    for name in POLICIES:
        if type(policy) is policy_class(name):
            return name
    raise ValueError(f"policy {policy!r} is not one of the registered policies {', '.join(POLICIES)}")


def make_policy(name: str, **hyperparameters):
    """Build the policy called ``name`` (see :data:`POLICIES`).

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    return policy_class(name)(**hyperparameters)


def parse_policies(spec: str, extra=()) -> list[str]:
    """Split a comma-separated list of policy names and check each one.

    ``extra`` holds further accepted names (a scenario's labels such as
    ``egreedy (running)``).

    Raises
    ------
    ValueError
        For an empty list, an unknown name or a repeated name.
    """
    names = [s.strip() for s in spec.split(",") if s.strip()]
    known = list(POLICIES) + [n for n in extra if n not in POLICIES]
    if not names:
        raise ValueError("no policy given; choose from " + ", ".join(known))
    for name in names:
        if name not in known:
            raise ValueError(f"unknown policy {name!r}; choose from {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"policy listed twice in {spec!r}")
    return names


#: Public name -> the module that defines it (imported on first use: :mod:`models._lazy`).
_EXPORTS = {
    "ActiveInference": "bandits.policies.active_inference",
    "BayesUCB": "bandits.policies.bayes_ucb",
    "Boltzmann": "bandits.policies.boltzmann",
    "EpsilonGreedy": "bandits.policies.epsilon_greedy",
    "InformationDirectedSampling": "bandits.policies.information_directed",
    "Oracle": "bandits.policies.oracle",
    "ThompsonSampling": "bandits.policies.thompson",
    "UCB": "bandits.policies.ucb",
    "STATISTICS": "bandits.policies.base",
    "DecisionView": "bandits.policies.base",
    "PolicyInfo": "bandits.policies.base",
    "decision_view": "bandits.policies.base",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "POLICIES",
    "PolicyEntry",
    "classic_kinds",
    "make_policy",
    "parse_policies",
    "policy_class",
    "policy_kind",
    "register_policy",
    *_EXPORTS,
]
