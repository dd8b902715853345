"""Replay a decision log: the beliefs an agent had before each logged decision, and what they imply.

The log fixes what was chosen and seen; a back-end turns the history before
step t into the belief ``q_t(theta_k)`` of every site, exactly as the runner
does when it simulates (the same update of the chosen site, the same
history sizes), so a replay of a simulated log gives the simulated agent's
beliefs exactly for a deterministic back-end (online or batch Laplace; a
sampling back-end's draws use the replay's own keys). At each step the replay
records, for every site k:

- the outcome moments of an EFE approximation (:mod:`inference.outcome_integrals`):
  the predictive ``q_t(o | k)`` and the ambiguity ``H_t(k) = E_q H[p(o | theta)]``.
  With them the EFE under *any* preference ``p`` is linear in ``log p``
  (docs/design.md, section "Learning from logs"):

  .. math::

      G_t(k; p) = \\underbrace{\\textstyle\\sum_o q_t(o|k) \\log q_t(o|k) + H_t(k)}_{A_t(k)}
                  - \\textstyle\\sum_o q_t(o|k) \\log p(o),

  so a fit over preferences never replays again;
- the probability ``pi_t(k)`` that each *target* policy would choose site k
  there (its ``action_probs``; for a policy without them, the share of
  ``n_policy_draws`` selections with independent keys, an unbiased estimate);
- the direct method's prediction of the reward, ``q_t(target_t | k)``.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from bandits import steps
from bandits.policies.base import has_action_probs, uses_truth
from bandits.steps import AgentCarry
from evaluation.compiled_programs import compiled_loop, policy_arguments, policy_from_arguments, policy_key
from evaluation.runner import ExperimentConfig, initial_state_keys
from inference.outcome_integrals import get_integrals, sample_count
from inference.predictive import outcome_moments
from models import with_precision


class Replay(NamedTuple):
    """What a replay records, leading axes ``(run, step, arm)``.

    Attributes
    ----------
    q : (R, T, K, F) predictive outcome distribution of each site (the model's coding).
    ambiguity : (R, T, K)
    policy_probs : dict of name -> (R, T, K), each target policy's choice probabilities.
    predicted_reward : (R, T, K), ``q_t(target_t | k)``: the direct method's reward model.
    """

    q: np.ndarray
    ambiguity: np.ndarray
    policy_probs: dict
    predicted_reward: np.ndarray

    def offset(self) -> np.ndarray:
        """``A_t(k) = sum_o q log q + H``: the EFE's part that does not depend on the preference, (R, T, K)."""
        q = np.clip(self.q, np.finfo(float).tiny, None)
        return np.sum(self.q * np.log(q), axis=-1) + self.ambiguity

    def efe(self, log_preference: np.ndarray) -> np.ndarray:
        """``G_t(k; p) = A_t(k) - sum_o q_t(o|k) log p(o)``, with ``log_preference`` broadcasting to (R, T, F)."""
        return self.offset() - np.einsum("rtkf,rtf->rtk", self.q, np.broadcast_to(log_preference, self.q.shape[:2] + self.q.shape[-1:]))


def replay_config(log: xr.Dataset, **options) -> ExperimentConfig:
    """The :class:`~evaluation.runner.ExperimentConfig` whose back-end and prior a replay of ``log`` uses.

    ``options`` are ``backend``, ``prior_mean``, ``prior_var``, ``backend_options``,
    ``model``, ``model_options``, ``seed`` (the runner's defaults when left out:
    online Laplace, the paper's N(0.5, 5) prior, the softmax arm).
    """
    return ExperimentConfig(n_runs=log.sizes["run"], n_steps=log.sizes["step"], **options)


@with_precision
def replay_log(
    log: xr.Dataset,
    *,
    config: ExperimentConfig | None = None,
    method: str = "laplace",
    n_samples: int = 1024,
    policies: dict | None = None,
    n_policy_draws: int = 256,
    precision: str = "float64",
) -> Replay:
    """Replay ``log`` through ``config``'s model and back-end; see the module docstring.

    Parameters
    ----------
    log : Dataset
        A decision log (:mod:`bandits.decision_log`).
    config : ExperimentConfig, optional
        Model, back-end, prior and seed (:func:`replay_config`); its sizes must be the log's.
    method : str
        EFE approximation of the recorded moments (:data:`bandits.efe.METHODS`).
    n_samples : int
        Draws per site for ``method="mc"``.
    policies : dict of name -> policy, optional
        Target policies whose choice probabilities to record.
    n_policy_draws : int
        Selections per step for a policy without closed-form probabilities.
    precision : {"float64", "float32"}

    Raises
    ------
    ValueError
        For a log whose sizes do not fit the config, or a policy that needs the
        true parameters given a log without ``psi``.
    """
    policies = dict(policies or {})
    config = replay_config(log) if config is None else config
    n_runs, n_steps, n_arms, n_features = log["contexts"].shape
    n_labels = log.sizes["outcome"]
    if (config.n_runs, config.n_steps) != (n_runs, n_steps):
        raise ValueError(f"the replay's config is for {config.n_runs} runs x {config.n_steps} steps, the log has {n_runs} x {n_steps}")
    for name, policy in policies.items():
        if uses_truth(policy) and "psi" not in log:
            raise ValueError(f"policy {name!r} needs the true parameters (psi), which this log does not hold (only a simulated log does)")
    dtype = jnp.zeros(()).dtype  # the precision's float
    arms = config.make_arm_beliefs(n_arms, n_features, n_labels, dtype)
    integrals = get_integrals(method, **sample_count(method, n_samples))
    names = tuple(policies)
    closed = tuple(has_action_probs(p) for p in policies.values())
    # As in the runner: a registered policy enters the compiled program as an argument (its hyperparameters
    # traced), any other policy object is a constant of it; the program is then named by the policies'
    # structures (evaluation.compiled_programs), and a later replay of the same sizes reuses it, in this
    # process or, read back from the program store, in another.
    entered = [policy_arguments(p, dtype) for p in policies.values()]  # (hyper, treedef, traced) per policy
    structures = tuple(policy_key(p, treedef, traced) for p, (_, treedef, traced) in zip(policies.values(), entered))
    program = None if None in structures else ("replay", integrals, names, structures, closed, n_policy_draws)

    def probs_of(policy, closed_form, key, view):
        if closed_form:
            return policy.select(key, view)[1].action_probs
        chosen = jax.vmap(lambda k: policy.select(k, view)[0])(jax.random.split(key, n_policy_draws))
        return jnp.mean(jax.nn.one_hot(chosen, n_arms, dtype=dtype), axis=0)

    def replay_runs(hyper, init_keys, run_keys, contexts, choice, observed, preference, target, psi, horizon):
        targets = [policy_from_arguments(p, treedef, traced, h) for p, (_, treedef, traced), h in zip(policies.values(), entered, hyper)]

        def step(carry: AgentCarry, inputs):
            key, contexts, arm, observed, preference, target, psi, t = inputs
            key_moments, key_policy, key_update = jax.random.split(key, 3)
            beliefs = arms.beliefs(carry.state)
            view = steps.view(arms, carry, contexts, preference, target, t, horizon, psi)
            keys = jax.random.split(key_moments, n_arms)
            moments = jax.vmap(lambda k, b, x: outcome_moments(integrals, k, b, x))(keys, beliefs, contexts)
            policy_keys = jax.random.split(key_policy, max(1, len(names)))
            probs = {name: probs_of(p, c, k, view) for name, p, c, k in zip(names, targets, closed, policy_keys)}
            predicted = moments.q[:, view.target]
            carry, _ = steps.observe(arms, key_update, carry, arm, contexts[arm], observed, target)
            return carry, (moments.q, moments.ambiguity, probs, predicted)

        def one_run(init_key, run_key, contexts, choice, observed, preference, target, psi):
            state = arms.init(init_key)
            if arms.capacity is not None:  # one buffer for the whole log
                state = arms.sized(state, arms.capacity, arms.capacity)
            carry = AgentCarry.start(state, n_arms, n_labels, dtype)
            t = jnp.arange(n_steps)
            step_keys = jax.vmap(lambda s: jax.random.fold_in(run_key, s))(t)
            _, out = jax.lax.scan(step, carry, (step_keys, contexts, choice, observed, preference, target, psi, t))
            return out

        return jax.vmap(one_run)(init_keys, run_keys, contexts, choice, observed, preference, target, psi)

    key = jax.random.PRNGKey(config.seed)
    psi = log["psi"].values if "psi" in log else np.full((n_runs, n_steps, n_arms), np.nan)
    args = (
        [hyper for hyper, _, _ in entered],
        initial_state_keys(key, n_runs),
        jax.random.split(key, n_runs),
        jnp.asarray(log["contexts"].values, dtype),
        jnp.asarray(log["choice"].values, jnp.int32),
        jnp.asarray(log["observed"].values, jnp.int32),
        jnp.asarray(log["preference"].values, dtype),
        jnp.asarray(log["target"].values, jnp.int32),
        jnp.asarray(psi, dtype),
        jnp.asarray(int(log.attrs.get("horizon", n_steps)), jnp.int32),
    )
    compiled, _ = compiled_loop(replay_runs, arms, program, args, donate=False)
    q, ambiguity, probs, predicted = compiled(*args)
    return Replay(np.asarray(q), np.asarray(ambiguity), {k: np.asarray(v) for k, v in probs.items()}, np.asarray(predicted))
