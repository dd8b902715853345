"""Multicategorical Thompson sampling in logit space.

Draw ``z_k ~ N(m_k, S_k)`` (the belief's logits at each arm's context), then
pick the arm with the highest ``softmax(z_k)_{f_p}``. Only the logits'
distribution matters, so nothing is drawn in the D dimensions of theta.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from bandits.policies.base import DecisionView, PolicyInfo, argmax_set, sample_arm, traced_hyperparameters
from inference.predictive import sample_outcome_probs


@traced_hyperparameters()
@dataclass(frozen=True)
class ThompsonSampling:
    """Thompson sampling on ``p(f_p | theta_k, x_k)`` (no hyperparameters)."""

    uses_belief = True
    has_action_probs = False  # P(arm is the argmax of one draw) has no closed form

    def select(self, key, view: DecisionView):
        """Draw one outcome distribution per arm from its belief and choose the arm most likely to give the target."""
        key_draw, key_tie = jax.random.split(key)
        keys = jax.random.split(key_draw, view.contexts.shape[0])
        probs = jax.vmap(lambda k, b, x: sample_outcome_probs(k, b, x, 1)[0])(keys, view.belief, view.contexts)
        score = probs[:, view.target]
        return sample_arm(key_tie, argmax_set(score)), PolicyInfo.without_efe(jnp.full_like(score, jnp.nan))
