"""The policy contract: a strategy object with explicit hyperparameters and a pure ``select``.

``select(key, view) -> (arm, info)`` sees only a :class:`DecisionView`: the
contexts of this step, the agent's beliefs (a pytree stacked over arms), the
preference, and the running statistics of rewards. It never sees a back-end.
Every policy returns the same :class:`PolicyInfo` structure so that results of
all policies stack; fields a policy does not compute are NaN.

A policy is a pytree (:func:`traced_hyperparameters`): its numeric
hyperparameters (epsilon, tau, c, gamma) are leaves, traced when the runner
passes the policy into its compiled loop, and its other fields (an EFE
approximation's name, a sample count) are static. A sweep over a
hyperparameter therefore reuses one compilation.
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array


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
    reward_sums : (K,) rewards collected at each arm so far.
    step : () int, decisions made so far (0 at the first).
    true_psi : (K,) ``p(f_p | Theta*_k, x_k)``; known only in simulation, used
        only by :class:`~bandits.policies.oracle.Oracle` (NaN elsewhere).
    """

    contexts: Array
    belief: object
    preference: Array
    target: Array
    counts: Array
    reward_sums: Array
    step: Array
    true_psi: Array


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


def empirical_means(view: DecisionView) -> Array:
    """Mean reward per arm so far (0 for arms never chosen)."""
    return view.reward_sums / jnp.maximum(view.counts, 1)


def argmax_set(scores: Array) -> Array:
    """Uniform distribution over the arms that attain ``max(scores)``."""
    best = scores >= jnp.max(scores)
    return best / jnp.sum(best)


def sample_arm(key: Array, probs: Array) -> Array:
    """Draw an arm from ``probs`` (zeros never drawn)."""
    logp = jnp.where(probs > 0, jnp.log(jnp.where(probs > 0, probs, 1.0)), -jnp.inf)
    return jax.random.categorical(key, logp).astype(jnp.int32)
