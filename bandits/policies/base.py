"""The policy contract: a strategy object with explicit hyperparameters and a pure ``select``.

``select(key, view) -> (arm, info)`` sees only a :class:`DecisionView`: the
contexts of this step, the agent's beliefs (a pytree stacked over arms), the
preference, the horizon, and the statistics of what each arm gave so far
(label counts and running rewards). It never sees a back-end. The runner and
the :class:`~bandits.agent.Agent` build the view with one function,
:func:`decision_view`.
Every policy returns the same :class:`PolicyInfo` structure so that results of
all policies stack; fields a policy does not compute are NaN.

Two class attributes say what a policy needs: ``uses_belief`` (the runner
updates the beliefs only for a policy that reads them) and ``uses_truth``
(the policy reads ``view.true_psi``, known only in simulation, so an
:class:`~bandits.agent.Agent` refuses it); a third, ``has_action_probs``,
says whether ``info.action_probs`` is the policy's exact choice distribution
(False for Thompson sampling, whose probabilities have no closed form; the
off-policy estimators then count its choices over many keys).
:class:`Policy` states the contract.

A policy is a pytree (:func:`traced_hyperparameters`): its numeric
hyperparameters (epsilon, tau, c, gamma) are leaves, traced when the runner
passes the policy into its compiled loop, and its other fields (an EFE
approximation's name, a sample count) are static. A sweep over a
hyperparameter therefore reuses one compilation.
"""

import dataclasses
from typing import ClassVar, NamedTuple, Protocol

import jax
import jax.numpy as jnp
from jax import Array

from inference.predictive import arms_target_draws
from models import code_label_counts, code_preference


class Policy(Protocol):
    """What the runner and the Agent need of a policy (see the module docstring)."""

    uses_belief: ClassVar[bool]
    uses_truth: ClassVar[bool]  # optional: a policy that does not say is taken not to (uses_truth())
    has_action_probs: ClassVar[bool]  # optional: a policy that does not say is taken to have them

    def select(self, key: Array, view: "DecisionView") -> tuple[Array, "PolicyInfo"]:
        """Choose an arm from ``view``; return it and the step's :class:`PolicyInfo`."""
        ...


def uses_truth(policy) -> bool:
    """Whether ``policy`` reads the simulator's ``true_psi`` (``uses_truth``, False when a policy does not say)."""
    return bool(getattr(policy, "uses_truth", False))


def has_action_probs(policy) -> bool:
    """Whether ``policy``'s ``info.action_probs`` is its exact choice distribution (``has_action_probs``, True when it does not say)."""
    return bool(getattr(policy, "has_action_probs", True))


def traced_hyperparameters(*names: str):
    """Class decorator: register a frozen policy dataclass as a pytree whose fields ``names`` are its leaves.

    The other fields are static (part of the compiled function's identity).
    Rebuilding from leaves skips ``__post_init__``: the hyperparameters were
    checked when the policy was made, and traced values cannot be.
    """

    def register(cls):
        static = tuple(f.name for f in dataclasses.fields(cls) if f.name not in names)

        def flatten(policy):
            return tuple(getattr(policy, n) for n in names), tuple(getattr(policy, n) for n in static)

        def unflatten(aux, leaves):
            policy = object.__new__(cls)
            for name, value in (*zip(static, aux), *zip(names, leaves)):
                object.__setattr__(policy, name, value)
            return policy

        jax.tree_util.register_pytree_node(cls, flatten, unflatten)
        return cls

    return register


class DecisionView(NamedTuple):
    """What a policy may look at when it decides.

    Attributes
    ----------
    contexts : (K, C) the context each arm shows now.
    belief : the agent's belief per arm (e.g. GaussianBelief with mean (K, D)).
    preference : (F,) the prior preference ``p_pref(o)`` now.
    target : () int, the preferred label ``f_p`` (argmax of the preference).
    counts : (K,) times each arm was chosen so far.
    reward_sums : (K,) rewards collected at each arm so far (a reward is a
        hit of the target current *when it was collected*).
    label_counts : (K, F) times each arm gave each outcome (in the model's
        coding: (miss, hit) of the current target for a binary model), from
        which the hits of the *current* target follow at any time.
    step : () int, decisions made so far (0 at the first).
    horizon : () int, the number of decisions planned, T.
    true_psi : (K,) ``p(f_p | Theta*_k, x_k)``; known only in simulation, used
        only by :class:`~bandits.policies.oracle.Oracle` (NaN elsewhere).
    """

    contexts: Array
    belief: object
    preference: Array
    target: Array
    counts: Array
    reward_sums: Array
    label_counts: Array
    step: Array
    horizon: Array
    true_psi: Array


def decision_view(
    model, *, contexts, belief, preference, target, counts, reward_sums, label_counts, step, horizon, true_psi=None
) -> DecisionView:
    """The view of one decision in the model's coding (the one place a :class:`DecisionView` is built).

    ``preference`` (F,), ``target`` () and ``label_counts`` (K, F) are in the
    instance's labels; a binary model sees the preference over (miss, hit),
    target 1 and label counts ``(n_k - hits_k, hits_k)``.
    """
    dtype = jnp.result_type(contexts)
    return DecisionView(
        contexts=contexts,
        belief=belief,
        preference=code_preference(model, jnp.asarray(preference, dtype), target),
        target=jnp.ones_like(target) if model.binary else target,
        counts=counts,
        reward_sums=reward_sums,
        label_counts=code_label_counts(model, label_counts, target),
        step=step,
        horizon=horizon,
        true_psi=jnp.full(counts.shape, jnp.nan, dtype) if true_psi is None else true_psi,
    )


class PolicyInfo(NamedTuple):
    """Diagnostics of one decision, all of shape (K,).

    ``action_probs`` is the policy's probability of choosing each arm (NaN when
    it has no closed form, as for Thompson sampling).
    """

    action_probs: Array
    efe: Array
    risk: Array
    ambiguity: Array

    @classmethod
    def without_efe(cls, action_probs: Array) -> "PolicyInfo":
        """Info of a policy that computes no EFE: its fields are NaN (``action_probs`` may be NaN too)."""
        nan = jnp.full_like(action_probs, jnp.nan)
        return cls(action_probs, nan, nan, nan)


#: What the classic policies' mean reward per arm is computed from (their ``statistics`` option).
STATISTICS = ("target", "running")


def empirical_means(view: DecisionView) -> Array:
    """Running mean reward per arm: rewards as collected, whatever the target was then (0 for arms never chosen)."""
    return view.reward_sums / jnp.maximum(view.counts, 1)


def target_means(view: DecisionView) -> Array:
    """Mean reward per arm under the *current* target: ``hits_k(f_p) / n_k`` from the label counts (0 if never chosen)."""
    hits = view.label_counts[:, view.target].astype(view.reward_sums.dtype)
    return hits / jnp.maximum(view.counts, 1)


def check_statistics(policy: str, statistics: str) -> None:
    """Raise ``ValueError`` naming ``policy`` when ``statistics`` is not one of :data:`STATISTICS`."""
    if statistics not in STATISTICS:
        raise ValueError(f"policy {policy}: statistics must be one of {', '.join(map(repr, STATISTICS))}, got {statistics!r}")


def mean_rewards(view: DecisionView, statistics: str) -> Array:
    """:func:`target_means` for ``statistics="target"``, :func:`empirical_means` for ``"running"``.

    ``statistics`` is a static field of the policy, fixed when it was made,
    so the choice is made once when the step is traced.
    """
    return target_means(view) if statistics == "target" else empirical_means(view)


def argmax_set(scores: Array) -> Array:
    """Uniform distribution over the arms that attain ``max(scores)``."""
    best = scores >= jnp.max(scores)
    return best / jnp.sum(best)


def sample_arm(key: Array, probs: Array) -> Array:
    """Draw an arm from ``probs`` (zeros never drawn)."""
    logp = jnp.where(probs > 0, jnp.log(jnp.where(probs > 0, probs, 1.0)), -jnp.inf)
    return jax.random.categorical(key, logp).astype(jnp.int32)


def target_probability_draws(key: Array, view: DecisionView, n_samples: int) -> Array:
    """Joint posterior draws of each arm's hit probability ``psi_k = p(f_p | theta_k, x_k)``: ``(n_samples, K)``.

    Arms are independent within each joint draw, through the shared
    predictive interface (:func:`inference.predictive.arms_target_draws`: the
    draws of :func:`inference.predictive.arms_outcome_probs` at the target, a
    Gaussian belief's from one set of normal rows shifted per arm), so every
    back-end's belief serves.
    """
    return arms_target_draws(key, view.belief, view.contexts, n_samples, view.target)
