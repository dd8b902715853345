"""The Monte Carlo runner: ``lax.scan`` over steps, ``vmap`` over runs, one compilation per policy structure.

One experiment draws the environment once (pixels, contexts, outcomes, psi for
every run, step and arm; :func:`bandits.environment.draw_experiment`), so every
policy sees the same draws. Then, per policy, the decision loop runs all runs
at once: at each step the policy chooses from a :class:`DecisionView`, the
chosen arm's outcome is read from the draws, and only that arm's belief is
updated by the back-end (all arms' beliefs are one
:class:`~inference.arms.ArmBeliefs`, which also covers a pooled model's joint
state). Steps go in chunks of :data:`CHUNK` steps (one compiled function per
policy, called once per chunk, the carry staying on the device) so that a
progress bar can move. The horizon, the hyperparameters of a registered
policy and every draw are arguments of that function, so a later experiment
of the same shapes, beliefs and policy structure reuses it
(:mod:`evaluation.compiled_programs`).

The batch back-ends condition on a history buffer, and an update costs what
the buffer's length costs. Before each chunk the runner sizes the buffers to
the smallest bucket (``bucket * 2^j`` rows, at most ``capacity``) that holds
the most rows any arm can have by the chunk's end, so a 150-step experiment
compiles about four lengths instead of paying for 150 rows at every update.
Padding rows are masked, so the beliefs do not depend on the bucket.
"""

import time
import zlib
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from bandits import steps
from bandits.environment import EnvironmentArrays, StepDraw, check_mode, draw_experiment
from bandits.instance import BanditInstance
from bandits.policies.base import PolicyInfo
from bandits.steps import AgentCarry
from evaluation.compiled_programs import compiled_loop, policy_arguments, policy_from_arguments, policy_key
from inference.arms import INIT_STREAM, ArmBeliefs, arm_beliefs, check_prior
from inference.backends import batch_backends, check_backend, keeps_history
from inference.backends.base import info_dict
from inference.history import DEFAULT_BUCKET, history_length
from inference.validation import check_count, check_memory, check_seed
from models import check_model_options, get_model, with_precision

#: Options of a batch back-end's history that the runner reads (the back-end never sees them):
#: ``capacity``, the most rows one arm (a pooled model: all arms) may hold, ``n_steps`` by default;
#: ``bucket``, the smallest buffer length, doubled as histories grow (set it to the capacity
#: for one fixed buffer).
HISTORY_OPTIONS = {"capacity": None, "bucket": DEFAULT_BUCKET}


class StepRecord(NamedTuple):
    """What one run records per step."""

    choice: jax.Array
    outcome: jax.Array
    reward: jax.Array
    info: PolicyInfo
    diagnostics: dict  # the back-end's diagnostics of this step's update (NaN when none)


@dataclass(frozen=True)
class ExperimentConfig:
    """Sizes and settings of one experiment (JSON-safe)."""

    n_runs: int = 100
    n_steps: int = 150
    mode: str = "label"
    seed: int = 0
    backend: str = "laplace"
    prior_mean: float = 0.5
    prior_var: float = 5.0
    backend_options: dict = field(default_factory=dict)
    model: str = "softmax_arm"
    model_options: dict = field(default_factory=dict)

    def __post_init__(self):
        check_count(self.n_runs, "runs")
        check_count(self.n_steps, "steps")
        check_seed(self.seed)
        check_mode(self.mode)
        check_backend(self.backend)
        get_model(self.model)
        check_prior(self.prior_mean, self.prior_var)
        check_model_options(self.model_options)
        self.history_options()

    def history_options(self) -> tuple[int | None, int | None]:
        """``(capacity, bucket)`` of a batch back-end's history, ``(None, None)`` for the online one.

        Raises
        ------
        ValueError
            For a capacity below ``n_steps`` (an arm may be chosen at every
            step), a bucket that is not a positive integer, or either option
            given to the online back-end.
        """
        given = {k: self.backend_options[k] for k in HISTORY_OPTIONS if k in self.backend_options}
        if not keeps_history(self.backend):
            if given:
                raise ValueError(
                    f"back-end {self.backend!r} keeps no history: {', '.join(given)} apply to "
                    f"the batch back-ends {', '.join(batch_backends())}"
                )
            return None, None
        values = {**HISTORY_OPTIONS, "capacity": int(self.n_steps), **given}
        capacity, bucket = (check_count(values[k], f"back-end option {k}") for k in ("capacity", "bucket"))
        if capacity < int(self.n_steps):
            raise ValueError(f"history capacity {capacity} is below the {self.n_steps} steps asked (an arm may be chosen at every step)")
        return capacity, bucket

    def make_arm_beliefs(self, n_arms: int, n_features: int, n_labels: int, dtype=None) -> ArmBeliefs:
        """All arms' beliefs under this experiment's model and back-end (room for ``capacity`` observations)."""
        capacity, _ = self.history_options()
        options = {k: v for k, v in self.backend_options.items() if k not in HISTORY_OPTIONS}
        return arm_beliefs(
            self.backend,
            n_arms=n_arms,
            n_features=n_features,
            n_labels=n_labels,
            capacity=capacity,
            model=self.model,
            prior_mean=self.prior_mean,
            prior_var=self.prior_var,
            model_options=self.model_options,
            dtype=dtype,
            **options,
        )


class PolicyResult(NamedTuple):
    """Records of one policy, fields with leading axes ``(run, step)``."""

    choice: np.ndarray
    outcome: np.ndarray
    reward: np.ndarray
    info: PolicyInfo
    compile_seconds: float
    run_seconds: float
    diagnostics: dict  # name -> (run, step) array


#: Steps per compiled call: the same for every horizon it divides, so experiments that differ only in their
#: horizon (the paper's 100 and 150 steps) run one compiled loop (:mod:`evaluation.compiled_programs`).
CHUNK = 10


def chunk_length(n_steps: int, longest: int = CHUNK) -> int:
    """Largest divisor of ``n_steps`` not above ``longest`` (10 for every multiple of 10)."""
    return max(d for d in range(1, min(longest, n_steps) + 1) if n_steps % d == 0)


def make_step(policy, arms: ArmBeliefs, horizon):
    """The per-step transition of one run: ``(carry, (key, draw, preference, target, t)) -> (carry, record)``.

    For a binary model the policy sees the preference over (miss, hit) and
    target 1, and the model observes whether the label was the target
    (:func:`bandits.policies.base.decision_view`); the decision and the update are one agent's steps
    (:mod:`bandits.steps`). ``horizon`` is T, an
    integer or a traced scalar (the runner passes it as an argument, so one
    compiled loop serves every horizon).
    """

    def step(carry: AgentCarry, inputs):  # one run's carry (bandits.steps)
        key, draw, preference, target, t = inputs
        key_select, key_update = jax.random.split(key)
        arm, info = steps.decide(
            policy, arms, key_select, carry, draw.contexts, preference, target, t, jnp.asarray(horizon, jnp.int32), draw.psi
        )
        outcome = draw.outcomes[arm]
        carry, info_update = steps.observe(
            arms, key_update, carry, arm, draw.contexts[arm], outcome, target, update_belief=policy.uses_belief
        )
        dtype = carry.reward_sums.dtype
        diagnostics = {k: jnp.asarray(v, dtype) for k, v in info_dict(info_update).items()}
        return carry, StepRecord(arm, outcome, (outcome == target).astype(dtype), info, diagnostics)

    return step


def check_decisions(info: PolicyInfo, policy, name: str, first_step: int = 0) -> None:
    """Refuse a chunk of decisions (leading axes ``(run, step)``) that were not finite: never an argmax over NaN.

    A decision is not finite when its EFE is partly non-finite, or when a policy
    with exact choice probabilities (``has_action_probs``) gave non-finite ones.

    Raises
    ------
    ValueError
        Naming the policy, the first such run and step, and what to check.
    """
    from bandits.policies.base import has_action_probs

    efe, probs = np.asarray(info.efe), np.asarray(info.action_probs)
    bad = np.isfinite(efe).any(-1) & ~np.isfinite(efe).all(-1)
    if has_action_probs(policy):
        bad |= ~np.isfinite(probs).all(-1)
    if bad.any():
        run, step = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name}: the decision of run {run} at step {first_step + step} is not finite (EFE {np.round(efe[run, step], 4).tolist()}, "
            f"choice probabilities {np.round(probs[run, step], 4).tolist()}); check the prior, gamma and the contexts' scale"
        )


def initial_state_keys(key: jax.Array, n_runs: int) -> jax.Array:
    """The keys of each run's initial belief state: a stream apart from the steps' ``fold_in(run_key, t)``.

    The same for every policy of an experiment (common random numbers), so NUTS's
    stand-in prior draws and a general model's ``eps`` match across policies.
    """
    return jax.random.split(jax.random.fold_in(key, INIT_STREAM), n_runs)


def simulate_policy(
    policy,
    arms: ArmBeliefs,
    draws: StepDraw,
    preferences: jax.Array,
    targets: jax.Array,
    key: jax.Array,
    *,
    progress: tqdm | None = None,
    bucket: int | None = None,
    name: str = "the policy",
) -> PolicyResult:
    """Run one policy over all runs and steps of ``draws`` (leading axes ``(run, step)``).

    ``bucket`` is the smallest history buffer of a batch back-end (see the
    module docstring); ``None`` keeps one buffer of ``arms.capacity`` rows.

    Raises
    ------
    ValueError
        After the first chunk in which a decision was not finite
        (:func:`check_decisions`), naming ``name``, the run and the step.
    """
    n_runs, n_steps, n_arms = draws.outcomes.shape
    n_labels = preferences.shape[-1]
    dtype = draws.contexts.dtype
    # A registered policy enters the compiled loop as an argument, so its hyperparameters are traced
    # (bandits.policies.base.traced_hyperparameters); any other policy object is a compile-time constant.
    hyper, treedef, traced = policy_arguments(policy, dtype)

    def advance(carry, hyper, run_keys, chunk_draws, chunk_prefs, chunk_targets, chunk_t, horizon):
        step = make_step(policy_from_arguments(policy, treedef, traced, hyper), arms, horizon)

        def one_run(c, run_key, run_draws):
            keys = jax.vmap(lambda t: jax.random.fold_in(run_key, t))(chunk_t)
            return jax.lax.scan(step, c, (keys, run_draws, chunk_prefs, chunk_targets, chunk_t))

        return jax.vmap(one_run)(carry, run_keys, chunk_draws)

    program = policy_key(policy, treedef, traced)
    carry = jax.vmap(lambda k: AgentCarry.start(arms.init(k), n_arms, n_labels, dtype))(initial_state_keys(key, n_runs))
    carry = jax.tree.map(jnp.array, carry)  # own buffers, so donation is safe
    run_keys = jax.random.split(key, n_runs)
    length = chunk_length(n_steps)
    horizon = jnp.asarray(n_steps, jnp.int32)
    compiled, records, compile_s, t0 = {}, [], 0.0, time.perf_counter()
    for start in range(0, n_steps, length):
        sl = slice(start, start + length)
        if bucket is not None:  # room for the chunk's observations
            carry = carry._replace(state=arms.sized(carry.state, arms.rows_held(np.asarray(carry.counts)) + length, bucket))
        args = (
            hyper,
            run_keys,
            jax.tree.map(lambda a: a[:, sl], draws),
            preferences[sl],
            targets[sl],
            jnp.arange(start, start + length),
            horizon,
        )
        shape = history_length(carry.state)
        if shape not in compiled:  # once per history bucket (once in all for the online back-end) ...
            # ... and not again in this process for the same beliefs, policy structure and shapes
            compiled[shape], seconds = compiled_loop(advance, arms, program, (carry, *args))
            compile_s += seconds
        carry, rec = compiled[shape](carry, *args)
        check_decisions(rec.info, policy, name, start)
        records.append(rec)
        if progress is not None:
            jax.block_until_ready(rec.choice)
            progress.update(length)
    out = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs], axis=1), *records)
    total = time.perf_counter() - t0
    return PolicyResult(out.choice, out.outcome, out.reward, out.info, compile_s, total - compile_s, out.diagnostics)


def experiment_bytes(config: ExperimentConfig, instance: BanditInstance, n_policies: int, arms: ArmBeliefs) -> int:
    """About the memory of :func:`run_experiment`, from shapes alone: the shared draws, each policy's records, the beliefs.

    Draws: contexts, psi, pixel and outcome per (run, step, arm); records: the
    four ``PolicyInfo`` fields per arm and a few scalars per (run, step), kept
    for every policy and copied once into the results; beliefs: every run's
    state at full capacity, twice (the carry and its update).
    """
    cells = config.n_runs * config.n_steps
    draws = cells * instance.n_arms * (8 * instance.n_features + 24)
    records = cells * (32 * instance.n_arms + 64)
    return int(draws + 2 * n_policies * records + 2 * arms.state_bytes(config.n_runs))


@with_precision
def run_experiment(
    instance: BanditInstance,
    policies: dict,
    preferences: np.ndarray,
    targets: np.ndarray,
    config: ExperimentConfig,
    *,
    progress: bool = True,
    precision: str = "float64",
):
    """Run every policy on the same environment draws.

    Parameters
    ----------
    instance : BanditInstance
    policies : dict of name -> policy object
    preferences : ndarray, (T, F)
    targets : ndarray of int, (T,)
    config : ExperimentConfig
    progress : bool
        Show a progress bar (steps x policies).
    precision : {"float64", "float32"}
        The floating type of the whole run (:func:`models.computing_in`).

    Returns
    -------
    draws : StepDraw with leading axes (run, step)
    results : dict of name -> PolicyResult
    """
    if preferences.shape != (config.n_steps, instance.n_outcomes) or targets.shape != (config.n_steps,):
        raise ValueError(
            f"preferences must be (T={config.n_steps}, F={instance.n_outcomes}) and targets (T,), "
            f"got {preferences.shape} and {targets.shape}"
        )
    env = EnvironmentArrays.from_instance(instance)
    dtype = env.contexts.dtype
    arms = config.make_arm_beliefs(instance.n_arms, instance.n_features, instance.n_outcomes, dtype)
    check_memory(
        experiment_bytes(config, instance, len(policies), arms),
        f"an experiment of {config.n_runs} runs x {config.n_steps} steps ({len(policies)} polic{'y' if len(policies) == 1 else 'ies'})",
        hint="ask for fewer runs or steps, or split the runs into sweep cells",
    )
    key = jax.random.PRNGKey(config.seed)
    key_env, key_policy = jax.random.split(key)
    targets_j = jnp.asarray(targets, jnp.int32)
    draws = draw_experiment(key_env, env, targets_j, config.n_runs, config.mode)
    _, bucket = config.history_options()
    prefs_j = jnp.asarray(preferences, dtype)
    results = {}
    bar = tqdm(total=config.n_steps * len(policies), desc="steps", unit="step", disable=not progress)
    with bar:
        for name, policy in policies.items():
            bar.set_postfix_str(name)
            # Each policy has its own key stream (fixed by its name); the environment draws are shared.
            key_name = jax.random.fold_in(key_policy, zlib.crc32(name.encode()))
            results[name] = simulate_policy(policy, arms, draws, prefs_j, targets_j, key_name, progress=bar, bucket=bucket, name=name)
    return draws, results
