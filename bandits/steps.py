r"""One agent's two steps as pure functions: decide from the beliefs, then observe the chosen site's outcome.

The simulator's scan step (:func:`evaluation.runner.make_step`), the replay of a
decision log (:mod:`evaluation.logs.replay`) and the :class:`~bandits.agent.Agent`
all use these, so a decision and its bookkeeping are computed one way
everywhere. Both jit and vmap; ``arms`` is an :class:`~inference.arms.ArmBeliefs`.

The carry of one agent holds the beliefs' state and, per arm ``k``, the count
:math:`n_k`, the reward sum :math:`s_k` and the label counts :math:`c_{k,f}`.
Observing outcome :math:`o` at arm :math:`a` under the target :math:`f_p`:

.. math::

    r = 1[o = f_p],\qquad n_a \leftarrow n_a + 1,\qquad s_a \leftarrow s_a + r,
    \qquad c_{a,o} \leftarrow c_{a,o} + 1,

and the back-end's update conditions arm :math:`a`'s belief on :math:`(x_a, o)`
in the model's coding (a binary model sees whether :math:`o = f_p`).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from bandits.policies.base import DecisionView, PolicyInfo, decision_view
from models.contract import code_outcome


class AgentCarry(NamedTuple):
    """What one agent carries from decision to decision (a pytree; the runner adds a leading run axis)."""

    state: object  # the ArmBeliefs' state
    counts: Array  # (K,) int, observations per arm
    reward_sums: Array  # (K,) float, hits of the target in force at each observation
    label_counts: Array  # (K, F) int, outcomes seen at each arm, in the instance's labels

    @classmethod
    def start(cls, state, n_arms: int, n_labels: int, dtype) -> "AgentCarry":
        """The carry before any observation: ``state`` (the beliefs' prior) and zero counts."""
        return cls(state, jnp.zeros(n_arms, jnp.int32), jnp.zeros(n_arms, dtype), jnp.zeros((n_arms, n_labels), jnp.int32))


def view(arms, carry: AgentCarry, contexts, preference, target, step, horizon, true_psi=None) -> DecisionView:
    """What a policy sees at one decision: the sites' contexts ``(K, C)``, every arm's belief and the statistics."""
    return decision_view(
        arms.model,
        contexts=contexts,
        belief=arms.beliefs(carry.state),
        preference=preference,
        target=target,
        counts=carry.counts,
        reward_sums=carry.reward_sums,
        label_counts=carry.label_counts,
        step=step,
        horizon=horizon,
        true_psi=true_psi,
    )


def decide(policy, arms, key, carry: AgentCarry, contexts, preference, target, step, horizon, true_psi=None) -> tuple[Array, PolicyInfo]:
    """``(arm, info)``: the policy's choice from :func:`view` (``true_psi`` only for a policy that uses the truth)."""
    return policy.select(key, view(arms, carry, contexts, preference, target, step, horizon, true_psi))


def observe(arms, key, carry: AgentCarry, arm, context, outcome, target, *, update_belief: bool = True) -> tuple[AgentCarry, object]:
    """``(carry, info)`` after ``outcome`` (a label index) at ``arm``, seen at ``context`` ``(C,)`` (module docstring).

    ``info`` is the back-end's NamedTuple about the update. With
    ``update_belief=False`` (a policy that reads no belief) the state is kept,
    only the statistics move, and ``info`` has the update's fields, NaN.
    """
    dtype = carry.reward_sums.dtype
    args = (key, carry.state, arm, context, code_outcome(arms.model, outcome, target))
    if update_belief:
        state, info = arms.update(*args)
    else:
        _, shapes = jax.eval_shape(arms.update, *args)
        state, info = carry.state, jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, dtype), shapes)
    reward = (outcome == target).astype(dtype)
    return AgentCarry(
        state,
        carry.counts.at[arm].add(1),
        carry.reward_sums.at[arm].add(reward),
        carry.label_counts.at[arm, outcome].add(1),
    ), info
