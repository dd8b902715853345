"""Arm-selection policies: strategy objects with a pure ``select(key, view)``.

CLI names: ``aif``, ``ts``, ``ucb``, ``egreedy``, ``softmax``, ``oracle``,
``ids`` (information-directed sampling) and ``bayes-ucb``. The three classic
policies (``ucb``, ``egreedy``, ``softmax``) take ``statistics="target"`` (the
hit rate of the current target, from per-arm label counts) or ``"running"``
(the running mean of rewards as collected, the paper's form).
"""

from bandits.policies.active_inference import ActiveInference
from bandits.policies.base import STATISTICS, DecisionView, PolicyInfo, decision_view
from bandits.policies.bayes_ucb import BayesUCB
from bandits.policies.boltzmann import Boltzmann
from bandits.policies.epsilon_greedy import EpsilonGreedy
from bandits.policies.information_directed import InformationDirectedSampling
from bandits.policies.oracle import Oracle
from bandits.policies.thompson import ThompsonSampling
from bandits.policies.ucb import UCB

#: CLI name -> policy class with the paper's hyperparameters as defaults.
POLICIES = {
    "aif": ActiveInference,
    "ts": ThompsonSampling,
    "ucb": UCB,
    "egreedy": EpsilonGreedy,
    "softmax": Boltzmann,
    "oracle": Oracle,
    "ids": InformationDirectedSampling,
    "bayes-ucb": BayesUCB,
}


def policy_kind(policy) -> str:
    """The registry name of ``policy``'s class (``"egreedy"`` for ``EpsilonGreedy(statistics="running")`` too).

    Raises
    ------
    ValueError
        For an object of a class that is not registered in :data:`POLICIES`.
    """
    for name, cls in POLICIES.items():
        if type(policy) is cls:
            return name
    raise ValueError(f"policy {policy!r} is not one of the registered policies {', '.join(POLICIES)}")


def make_policy(name: str, **hyperparameters):
    """Build the policy called ``name`` (see :data:`POLICIES`).

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose from {', '.join(POLICIES)}")
    return POLICIES[name](**hyperparameters)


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


__all__ = [
    "POLICIES",
    "STATISTICS",
    "ActiveInference",
    "BayesUCB",
    "Boltzmann",
    "DecisionView",
    "EpsilonGreedy",
    "InformationDirectedSampling",
    "Oracle",
    "PolicyInfo",
    "ThompsonSampling",
    "UCB",
    "decision_view",
    "make_policy",
    "parse_policies",
]
