"""An agent for use outside the simulator: model + back-end + policy + preference.

A robot loop calls :meth:`Agent.decide` with the contexts its sensor reads at
each site, goes to the chosen site, and reports the outcome with
:meth:`Agent.observe`. The scientist may change the preference at any time
(:meth:`Agent.set_preference`). Both calls run one agent's pure steps
(:mod:`bandits.steps`), the functions the simulator's scan step runs, so an
Agent given the simulator's draws and keys makes its choices. The state (beliefs, counts, rewards,
preference, hyperparameters) is saved to netCDF and loaded back; no pickle
(the file format: :mod:`bandits.agent_file`).
Every decision followed by the outcome at the chosen site is also kept as a
decision log (:meth:`Agent.decision_log`, :mod:`bandits.decision_log`), for
``aif-cmab fit`` and ``aif-cmab ope``.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from bandits import steps
from bandits.policies import make_policy, policy_kind
from bandits.policies.base import has_action_probs, uses_truth
from bandits.preferences import target_preference, validate_preference
from inference.arms import INIT_STREAM, arm_beliefs
from inference.backends import fallback_backend
from inference.backends.base import info_dict
from inference.history import DEFAULT_BUCKET
from inference.memo import Same
from inference.validation import check_context, check_count, check_index, check_key, check_outcome, check_seed
from models import check_precision, get_model, with_precision


def _as_array(value, dtype, name: str):
    """``value`` as a JAX array of ``dtype``; anything that is not numeric is a ``ValueError`` naming it."""
    try:
        return jnp.asarray(np.asarray(value, dtype=float), dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None


@functools.partial(jax.jit, static_argnums=(0, 1))
def _decide_with_fixed_policy(arms, policy, key, carry, contexts, preference, target, step, horizon):
    return steps.decide(policy.obj, arms.obj, key, carry, contexts, preference, target, step, horizon)


@functools.partial(jax.jit, static_argnums=(0,))
def _decide_with_traced_policy(arms, policy, key, carry, contexts, preference, target, step, horizon):
    return steps.decide(policy, arms.obj, key, carry, contexts, preference, target, step, horizon)


@functools.partial(jax.jit, static_argnums=(0,))
def _observe(arms, key, carry, arm, context, outcome, target):
    return steps.observe(arms.obj, key, carry, arm, context, outcome, target)


def _compiled_decide(policy, arms):
    """One agent's decision step (:func:`bandits.steps.decide`) compiled, for ``policy`` and the beliefs ``arms``.

    The beliefs are a compile-time constant known by identity (the runner and every Agent with the same arguments
    share one :func:`inference.arms.arm_beliefs`). A registered policy (a pytree of its hyperparameters) is an
    argument, so every Agent with a policy of that structure reuses one trace and compilation; any other policy
    object is a constant of its own.
    """
    leaves = jax.tree.leaves(policy)
    if len(leaves) == 1 and leaves[0] is policy:  # not a pytree
        return functools.partial(_decide_with_fixed_policy, Same(arms), Same(policy))
    return functools.partial(_decide_with_traced_policy, Same(arms), policy)


class Agent:
    """A contextual-bandit agent over K arms with any registered arm model (the softmax arm by default).

    Parameters
    ----------
    n_arms, n_features : int
        K and C.
    label_names : sequence of str
        The F outcome labels.
    policy : str or policy object
        A name of :data:`bandits.policies.POLICIES` or a policy instance.
        The oracle needs the true parameters and cannot run here.
    preference : str, int or array, optional
        A label name or index (0.8 on it, the rest shared) or a full vector.
        Defaults to the first label.
    backend : str, optional
        Inference back-end name (see :func:`inference.get_backend`):
        ``laplace``, ``laplace-batch``, ``nuts`` or ``vi``. Default: ``laplace``
        for the softmax arm, ``laplace-batch`` (with a warning) for a model
        without an online update.
    prior_mean, prior_var : float
        The Gaussian prior ``N(prior_mean 1, prior_var I)``, for models that have one.
    capacity : int
        Most observations one arm (all arms, for a pooled model) may get with a
        batch back-end. Its history buffer starts at ``bucket`` rows and
        doubles when an arm needs more (at most ``capacity``): an update costs
        what the rows held cost, with one compilation per buffer length.
    bucket : int
        The smallest history buffer of a batch back-end (``capacity`` for one fixed buffer).
    horizon : int, optional
        The number of decisions planned, T, which Bayes-UCB's quantile level
        uses; ``capacity`` by default.
    seed : int
        The agent's own randomness: an :meth:`observe` without a key uses
        ``fold_in(PRNGKey(seed), n)`` with ``n`` the observations so far, so
        NUTS and SVI get fresh draws at every update and a saved agent goes on
        with the same stream.
    precision : {"float64", "float32"}
        The floating type every method of the agent computes in
        (:func:`models.computing_in`; no global JAX switch). Saved with the agent.
    compilation_cache : bool
        Keep the agent's compiled functions in JAX's persistent compilation
        cache, as the CLI does (:mod:`inference.compilation_cache`; the folder
        ``~/.cache/aif-cmab/jax`` or ``$AIF_CMAB_JAX_CACHE``, ``off`` there
        turns it off): a later process, or a reloaded agent, reads them back
        instead of compiling again. A cache folder you set in JAX yourself is
        left as it is; ``False`` touches no JAX setting.
    backend_options : dict, optional
        Options of the back-end (see :func:`inference.get_backend`).
    model : str or ArmModel
        A registered arm model (:func:`models.available_models`).
    model_options : dict, optional
        Further hyperparameters of the model's program.

    Examples
    --------
    >>> import jax, numpy as np
    >>> agent = Agent(3, 2, ["a", "b", "c"], policy="aif", preference="c")
    >>> x = np.array([[0.1, 0.2], [1.0, -1.0], [0.0, 0.5]])
    >>> arm = agent.decide(jax.random.PRNGKey(0), x)
    >>> agent.observe(arm, x[arm], 2)
    >>> int(agent.counts.sum())
    1
    """

    @with_precision
    def __init__(
        self,
        n_arms: int,
        n_features: int,
        label_names,
        policy="aif",
        preference=None,
        *,
        backend: str | None = None,
        prior_mean: float = 0.5,
        prior_var: float = 5.0,
        capacity: int = 256,
        backend_options: dict | None = None,
        model="softmax_arm",
        model_options: dict | None = None,
        bucket: int = DEFAULT_BUCKET,
        horizon: int | None = None,
        seed: int = 0,
        precision: str = "float64",
        compilation_cache: bool = True,
    ):
        self.precision = check_precision(precision)
        if compilation_cache and jax.config.jax_compilation_cache_dir is None:
            from inference.compilation_cache import enable_compilation_cache

            enable_compilation_cache()
        if isinstance(label_names, str):  # a string is a sequence of characters, never meant as one label per letter
            raise ValueError(f"label_names must be a sequence of names, got the string {label_names!r}")
        self.label_names = tuple(str(n) for n in label_names)
        if len(set(self.label_names)) != len(self.label_names) or len(self.label_names) < 2:
            raise ValueError(f"label names must be at least two and unique, got {list(self.label_names)}")
        self.n_arms, self.n_features = check_count(n_arms, "n_arms", minimum=2), check_count(n_features, "n_features")
        self.policy = make_policy(policy) if isinstance(policy, str) else policy
        self.policy_name = policy_kind(self.policy)
        if uses_truth(self.policy):
            raise ValueError(f"policy {self.policy_name!r} needs the true parameters; it runs only in the simulator")
        self.model = get_model(model)
        if backend is None:
            backend = fallback_backend(self.model)
        self.backend_name = backend
        self.capacity = check_count(capacity, "capacity")
        self.horizon = check_count(self.capacity if horizon is None else horizon, "horizon")
        self.seed = check_seed(seed)
        self.bucket = check_count(bucket, "bucket")
        self.backend_options = dict(backend_options or {})
        self.model_options = dict(model_options or {})
        self.prior_mean, self.prior_var = float(prior_mean), float(prior_var)
        self._arms = arm_beliefs(
            backend,
            n_arms=self.n_arms,
            n_features=self.n_features,
            n_labels=self.n_outcomes,
            capacity=self.capacity,
            model=self.model,
            prior_mean=prior_mean,
            prior_var=prior_var,
            model_options=self.model_options,
            **self.backend_options,
        )
        from inference.validation import check_memory

        check_memory(2 * self._arms.state_bytes(), f"an Agent with capacity={self.capacity} ({backend})", hint="give a smaller capacity")
        self.counts = np.zeros(n_arms, dtype=np.int64)
        self.state = self._sized(self._arms.init(self._key(INIT_STREAM)), 0)
        self.last_update_info: dict = {}
        self.reward_sums = np.zeros(n_arms)
        self.label_counts = np.zeros((self.n_arms, self.n_outcomes), dtype=np.int64)
        self.last_info = None
        self.decisions: list[dict] = []  # the decision log's rows: a decide() and the observe() of its site
        self.unlogged_observations = 0  # observations with no decide() before them (not in the log)
        self._pending = None
        self.set_preference(0 if preference is None else preference)
        self._decide = _compiled_decide(self.policy, self._arms)
        self._observe = functools.partial(_observe, Same(self._arms))
        self._beliefs = jax.jit(self._arms.beliefs)

    def _key(self, stream: int) -> jax.Array:
        """Key ``stream`` of the agent's seed: update ``n`` uses stream ``n``, the initial state :data:`inference.arms.INIT_STREAM`."""
        return jax.random.fold_in(jax.random.PRNGKey(self.seed), stream)

    def _sized(self, state, arm: int):
        """``state`` with a batch back-end's buffers at the bucket that holds every arm's rows plus one at ``arm``."""
        counts = self.counts.copy()
        counts[arm] += 1
        return self._arms.sized(state, self._arms.rows_held(counts), self.bucket)

    def _carry(self, state=None) -> steps.AgentCarry:
        """The agent's state and statistics as one agent's carry (:mod:`bandits.steps`), in its precision."""
        return steps.AgentCarry(
            self.state if state is None else state,
            jnp.asarray(self.counts, jnp.int32),
            jnp.asarray(self.reward_sums, self._dtype),
            jnp.asarray(self.label_counts, jnp.int32),
        )

    @property
    def n_outcomes(self) -> int:
        """F, the number of labels."""
        return len(self.label_names)

    @property
    @with_precision
    def belief(self):
        """The current belief per arm (stacked over K)."""
        return self._beliefs(self.state)

    @property
    def _dtype(self):
        return jax.tree.leaves(self.state)[0].dtype

    @property
    def target(self) -> int:
        """The preferred label now (the argmax of the preference)."""
        return int(np.argmax(self.preference))

    @with_precision
    def set_preference(self, preference) -> None:
        """Set the preference: a label name, a label index, or a distribution over labels.

        Raises
        ------
        ValueError
            For an unknown label or a vector that is not a distribution.
        """
        if isinstance(preference, str):
            if preference not in self.label_names:
                raise ValueError(f"no label {preference!r}; labels are {', '.join(self.label_names)}")
            preference = self.label_names.index(preference)
        if np.ndim(preference) == 0:  # a label index: an integer, never a float or a bool made one
            preference = target_preference(check_index(preference, self.n_outcomes, "a preferred label index"), self.n_outcomes)
        preference = validate_preference(preference, self.n_outcomes)
        old = getattr(self, "preference", None)
        if self.model.binary and old is not None and self.counts.sum() > 0 and int(np.argmax(preference)) != self.target:
            raise ValueError(
                f"model {self.model.name!r} observes only hit or miss of the target, so its {int(self.counts.sum())} observations are "
                f"evidence about {self.label_names[self.target]!r}, not {self.label_names[int(np.argmax(preference))]!r}; "
                "build a new agent for the new target (or use a model over all labels, such as softmax_arm)"
            )
        self.preference = preference

    @with_precision
    def decide(self, key, contexts) -> int:
        """Choose an arm given the contexts ``(K, C)`` that the sites show now, with ``key`` a JAX PRNG key.

        ``key`` is ``jax.random.key(seed)`` or ``jax.random.PRNGKey(seed)`` (anything else, a bare seed
        included, is a ``ValueError``); the same key on the same state gives the same choice.
        """
        key = check_key(key)
        contexts = _as_array(contexts, self._dtype, "contexts")
        check_context(contexts, self.n_features, name="contexts", batch_shape=(self.n_arms,))
        arm, info = self._decide(
            key,
            self._carry(),
            contexts,
            jnp.asarray(self.preference, contexts.dtype),
            jnp.asarray(self.target),
            jnp.asarray(int(self.counts.sum())),
            jnp.asarray(self.horizon),
        )
        probs = np.asarray(info.action_probs, dtype=float)
        efe = np.asarray(info.efe, dtype=float)
        computed = np.isfinite(probs).any() or has_action_probs(self.policy)
        if (computed and not np.all(np.isfinite(probs))) or (np.isfinite(efe).any() and not np.all(np.isfinite(efe))):
            scale = float(np.max(np.abs(np.asarray(contexts))))
            raise ValueError(
                f"the decision is not finite (EFE {np.round(efe, 4).tolist()}, choice probabilities {np.round(probs, 4).tolist()}); "
                f"the contexts' largest magnitude is {scale:.3g}: check the contexts' scale and the agent's hyperparameters"
            )
        self.last_info = info
        propensity = probs if has_action_probs(self.policy) and np.all(np.isfinite(probs)) else None
        self._pending = {
            "contexts": np.asarray(contexts, dtype=float),
            "choice": int(arm),
            "propensity": propensity,
            "preference": self.preference.copy(),  # the preference in force when it decided
        }
        return int(arm)

    @with_precision
    def observe(self, arm: int, context, outcome: int, key=None) -> None:
        """Update arm ``arm``'s belief with ``outcome`` seen at ``context``.

        ``outcome`` is a label index; a binary model observes whether it is
        the current target. The reward (outcome equals the current target)
        and the label count enter the statistics that the classic policies use.
        Every argument is checked before anything changes: a call that raises
        leaves the agent as it was.
        """
        arm = check_index(arm, self.n_arms, "arm")
        context = _as_array(context, self._dtype, "context")
        check_context(context, self.n_features)
        check_outcome(outcome, self.n_outcomes)
        outcome = int(outcome)
        if self._arms.is_full(self.counts, arm):
            whose = "the arms have" if self._arms.pooled else f"arm {arm} has"
            raise ValueError(
                f"{whose} {self.capacity} observations, the history capacity of back-end "
                f"{self.backend_name!r}; build the agent with a larger capacity="
            )
        if key is None:  # a fresh key per update, from the agent's own seed and the updates made so far
            key = self._key(int(self.counts.sum()))
        else:
            key = check_key(key)
        carry = self._carry(self._sized(self.state, arm))  # room for this observation
        carry, info = self._observe(key, carry, jnp.asarray(arm), context, jnp.asarray(outcome), jnp.asarray(self.target))
        state = jax.block_until_ready(carry.state)
        if not all(np.all(np.isfinite(np.asarray(leaf))) for leaf in jax.tree.leaves(state) if jnp.issubdtype(leaf.dtype, jnp.floating)):
            raise ValueError(
                f"observing outcome {outcome} at arm {arm} would make its belief non-finite (the context's largest magnitude is "
                f"{float(jnp.max(jnp.abs(context))):.3g}; the model's logits overflow); the agent is unchanged"
            )
        # all checks passed and the update ran: only now does the agent change
        self.state = state
        self.last_update_info = {k: np.asarray(v) for k, v in info_dict(info).items()}
        pending, self._pending = self._pending, None
        if pending is not None and pending["choice"] == arm and np.array_equal(pending["contexts"][arm], np.asarray(context, float)):
            self.decisions.append({**pending, "observed": outcome})
        else:
            self.unlogged_observations += 1
        self.counts = np.array(carry.counts, dtype=np.int64)
        self.reward_sums = np.array(carry.reward_sums, dtype=float)
        self.label_counts = np.array(carry.label_counts, dtype=np.int64)

    def decision_log(self, *, arm_names=None):
        """The agent's decisions so far as a decision log (one run; :mod:`bandits.decision_log`).

        A row is a :meth:`decide` and the :meth:`observe` of the site it chose
        (at the context it showed then); an observation without such a decision
        is not in the log (:attr:`unlogged_observations` counts them). The
        propensities are the policy's ``action_probs`` when it has them.

        Raises
        ------
        ValueError
            When no decision has been logged yet.
        """
        from bandits.decision_log import make_log

        rows = self.decisions
        if not rows:
            raise ValueError("the agent has logged no decision yet (a decide() followed by observe() of the chosen site)")
        stack = lambda k: np.stack([r[k] for r in rows])[None]  # noqa: E731
        has_prop = all(r["propensity"] is not None for r in rows)
        return make_log(
            stack("contexts"),
            stack("choice"),
            stack("observed"),
            stack("preference"),
            label_names=self.label_names,
            arm_names=arm_names,
            propensity=stack("propensity") if has_prop else None,
            behaviour=self.policy_name,
            horizon=self.horizon,
            attrs={"agent": {"backend": self.backend_name, "model": self.model.name, "unlogged_observations": self.unlogged_observations}},
        )

    def write_log(self, path, *, arm_names=None):
        """Write :meth:`decision_log` to ``path`` atomically (netCDF)."""
        from bandits.decision_log import write_log

        return write_log(self.decision_log(arm_names=arm_names), path)

    @with_precision
    def to_dataset(self) -> xr.Dataset:
        """The agent's state as an xarray Dataset, agent file format 4 (:func:`bandits.agent_file.agent_dataset`)."""
        from bandits.agent_file import agent_dataset

        return agent_dataset(self)

    @with_precision
    def to_arviz(self, n_draws: int = 500, seed: int = 0, *, arm_names=None, feature_names=None):
        """The arms' beliefs as an ArviZ DataTree (``posterior`` group; :func:`inference.beliefs_to_datatree`).

        A Gaussian belief gives ``n_draws`` draws from ``seed``; a NUTS belief
        its own draws. Before any observation it is the prior. Its attributes
        name the model and the back-end, so two agents' trees can be compared
        with ``az.plot_forest([tree_a, tree_b])``.

        Raises
        ------
        ValueError
            For ``n_draws <= 0`` or names that do not match the sizes.
        """
        from inference.posterior_tree import beliefs_to_datatree

        labels = None if self.model.binary or not self.model.softmax_layout else self.label_names
        return beliefs_to_datatree(
            self.belief,
            n_draws=n_draws,
            seed=seed,
            arm_names=arm_names,
            label_names=labels,
            feature_names=feature_names,
            attrs={"model": self.model.name, "backend": self.backend_name, "observations": int(self.counts.sum())},
        )

    @with_precision
    def save(self, path) -> None:
        """Write the state to netCDF atomically (:mod:`bandits.files`): an interrupted save leaves the old file."""
        from bandits.netcdf import write_netcdf

        write_netcdf(self.to_dataset(), path)

    @classmethod
    def load(cls, path) -> "Agent":
        """Rebuild an agent saved with :meth:`save` (:func:`bandits.agent_file.agent_from_dataset`).

        Raises
        ------
        ValueError
            One line naming the file: not a readable netCDF file, not an agent
            file or another format, an edited configuration (bad JSON, a
            missing key, an unknown model, back-end or policy), state arrays
            missing or of the wrong shape, non-finite beliefs, counts that are
            not non-negative integers of the agent's sizes.
        """
        from bandits.agent_file import agent_from_dataset
        from bandits.netcdf import open_netcdf

        return agent_from_dataset(cls, open_netcdf(path, "agent file"), path)
