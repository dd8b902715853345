"""An agent for use outside the simulator: model + back-end + policy + preference.

A robot loop calls :meth:`Agent.decide` with the contexts its sensor reads at
each site, goes to the chosen site, and reports the outcome with
:meth:`Agent.observe`. The scientist may change the preference at any time
(:meth:`Agent.set_preference`). The state (beliefs, counts, rewards,
preference, hyperparameters) is saved to netCDF and loaded back; no pickle.
Every decision followed by the outcome at the chosen site is also kept as a
decision log (:meth:`Agent.decision_log`, :mod:`bandits.decision_log`), for
``aif-cmab fit`` and ``aif-cmab ope``.
"""

import functools
import json
from dataclasses import fields

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from bandits.netcdf import check_format, format_stamp
from bandits.policies import POLICIES, make_policy
from bandits.policies.base import decision_view, has_action_probs, uses_truth
from bandits.preferences import target_preference, validate_preference
from inference.arms import INIT_STREAM, arm_beliefs
from inference.backends import fallback_backend
from inference.backends.base import info_dict
from inference.history import DEFAULT_BUCKET, fit_histories
from inference.validation import check_context, check_count, check_index, check_outcome, check_seed
from models import check_precision, code_outcome, computing_in, get_model, with_precision


def _policy_name(policy) -> str:
    for name, cls in POLICIES.items():
        if type(policy) is cls:
            return name
    raise ValueError(f"policy {policy!r} is not one of the registered policies {', '.join(POLICIES)}")


def state_variable_names(state) -> list[str]:
    """The netCDF variable name of each leaf of ``state``: ``state`` plus its pytree path (``state.mean``, ``state.history.contexts``)."""
    out = []
    for path, _ in jax.tree_util.tree_flatten_with_path(state)[0]:
        parts = []
        for entry in path:
            key = getattr(entry, "name", getattr(entry, "key", getattr(entry, "idx", entry)))
            parts.append(str(key))
        out.append(".".join(["state", *parts]))
    return out


def _as_array(value, dtype, name: str):
    """``value`` as a JAX array of ``dtype``; anything that is not numeric is a ``ValueError`` naming it."""
    try:
        return jnp.asarray(np.asarray(value, dtype=float), dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None


def _check_state_invariants(agent, ds: xr.Dataset, path) -> None:
    """Refuse an agent file inconsistent with itself: counts against the label counts, rewards and the history; the
    history against its buffer and the capacity; outcomes in range; covariances symmetric positive definite."""
    counts = ds["counts"].values
    if "label_counts" in ds and not np.array_equal(ds["label_counts"].values.sum(-1), counts):
        raise ValueError(f"{path}: label_counts sum to {ds['label_counts'].values.sum(-1).tolist()} per arm, counts are {counts.tolist()}")
    if np.any(ds["reward_sums"].values > counts + 1e-9):
        raise ValueError(f"{path}: reward_sums {ds['reward_sums'].values.tolist()} exceed the counts {counts.tolist()}")
    state = agent.state
    history = getattr(state, "history", None)
    if history is not None:
        mask, count = np.asarray(history.mask), np.asarray(history.count)
        rows = mask.shape[-1]
        if rows > agent.capacity:
            raise ValueError(f"{path}: the history buffer has {rows} rows, more than the capacity {agent.capacity}")
        if np.any(count > rows) or not np.array_equal(mask.sum(-1), count):
            raise ValueError(
                f"{path}: the history's count {count.tolist()} disagrees with its mask ({mask.sum(-1).tolist()} rows held of {rows})"
            )
        expected = counts.sum() if agent._arms.pooled else counts
        if not np.array_equal(count, expected):
            raise ValueError(f"{path}: the history holds {count.tolist()} observations, the counts say {np.asarray(expected).tolist()}")
        outcomes = np.asarray(history.outcomes)[mask]
        if outcomes.size and (outcomes.min() < 0 or outcomes.max() >= agent._arms.n_outcomes):
            raise ValueError(f"{path}: the history's outcomes must be in 0..{agent._arms.n_outcomes - 1}")
    cov = getattr(state, "cov", None)
    if cov is not None:
        cov = np.asarray(cov)
        if not np.allclose(cov, np.swapaxes(cov, -1, -2), rtol=1e-10, atol=1e-12):
            raise ValueError(f"{path}: state.cov is not symmetric")
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError(f"{path}: state.cov is not positive definite") from None


def _read_decisions(ds: xr.Dataset, agent, path) -> list[dict]:
    """The decision log saved in an agent file, checked as a log (:func:`bandits.decision_log.make_log`)."""
    from bandits.decision_log import make_log

    try:
        prop = ds["log_propensity"].values
        has_prop = not np.all(np.isnan(prop))
        make_log(
            ds["log_contexts"].values[None],
            ds["log_choice"].values[None],
            ds["log_observed"].values[None],
            ds["log_preference"].values[None],
            label_names=agent.label_names,
            propensity=prop[None] if has_prop else None,
        )
    except (KeyError, ValueError) as err:
        raise ValueError(f"{path}: the saved decision log is not consistent: {err}") from None
    if ds["log_contexts"].shape[1:] != (agent.n_arms, agent.n_features):
        raise ValueError(f"{path}: the saved decision log's contexts are {ds['log_contexts'].shape[1:]}, not (K, C)")
    return [
        {
            "contexts": ds["log_contexts"].values[i],
            "choice": int(ds["log_choice"].values[i]),
            "observed": int(ds["log_observed"].values[i]),
            "preference": ds["log_preference"].values[i],
            "propensity": prop[i] if has_prop else None,
        }
        for i in range(ds.sizes["decision"])
    ]


def _compiled_select(policy):
    """``jax.jit`` of ``policy.select``; for a registered policy (a pytree of its hyperparameters) the class's own
    ``select`` with the policy as an argument, so every Agent with a policy of that structure reuses one trace and
    compilation (a bound method is a new function for each policy object)."""
    leaves = jax.tree.leaves(policy)
    if len(leaves) == 1 and leaves[0] is policy:  # not a pytree: its own select, compiled for this object
        return jax.jit(policy.select)
    return functools.partial(jax.jit(type(policy).select), policy)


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
        self.label_names = tuple(str(n) for n in label_names)
        if len(set(self.label_names)) != len(self.label_names) or len(self.label_names) < 2:
            raise ValueError(f"label names must be at least two and unique, got {list(self.label_names)}")
        self.n_arms, self.n_features = check_count(n_arms, "n_arms", minimum=2), check_count(n_features, "n_features")
        self.policy = make_policy(policy) if isinstance(policy, str) else policy
        self.policy_name = _policy_name(self.policy)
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
        self.state = self._fit_histories(self._arms.init(self._key(INIT_STREAM)), 0)
        self.last_update_info: dict = {}
        self.reward_sums = np.zeros(n_arms)
        self.label_counts = np.zeros((self.n_arms, self.n_outcomes), dtype=np.int64)
        self.last_info = None
        self.decisions: list[dict] = []  # the decision log's rows: a decide() and the observe() of its site
        self.unlogged_observations = 0  # observations with no decide() before them (not in the log)
        self._pending = None
        self.set_preference(0 if preference is None else preference)
        self._select = _compiled_select(self.policy)
        self._update = jax.jit(self._arms.update)
        self._beliefs = jax.jit(self._arms.beliefs)

    def _key(self, stream: int) -> jax.Array:
        """Key ``stream`` of the agent's seed: update ``n`` uses stream ``n``, the initial state :data:`inference.arms.INIT_STREAM`."""
        return jax.random.fold_in(jax.random.PRNGKey(self.seed), stream)

    def _fit_histories(self, state, arm: int):
        """``state`` with a batch back-end's buffers at the bucket that holds every arm's rows plus one at ``arm``."""
        if self._arms.capacity is None:
            return state
        counts = self.counts.copy()
        counts[arm] += 1
        needed = int(counts.sum() if self._arms.pooled else counts.max())
        return fit_histories(state, needed, smallest=self.bucket, largest=self.capacity)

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
        """Choose an arm given the contexts ``(K, C)`` that the sites show now."""
        contexts = _as_array(contexts, self._dtype, "contexts")
        check_context(contexts, self.n_features, name="contexts", batch_shape=(self.n_arms,))
        view = decision_view(
            self.model,
            contexts=contexts,
            belief=self.belief,
            preference=self.preference,
            target=jnp.asarray(self.target),
            counts=jnp.asarray(self.counts),
            reward_sums=jnp.asarray(self.reward_sums, contexts.dtype),
            label_counts=jnp.asarray(self.label_counts),
            step=jnp.asarray(int(self.counts.sum())),
            horizon=jnp.asarray(self.horizon),
        )
        arm, info = self._select(key, view)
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
        state = self._fit_histories(self.state, arm)  # room for this observation
        coded = code_outcome(self.model, jnp.asarray(outcome), self.target)
        state, info = self._update(key, state, jnp.asarray(arm), context, coded)
        jax.block_until_ready(state)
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
        self.counts[arm] += 1
        self.reward_sums[arm] += float(outcome == self.target)
        self.label_counts[arm, outcome] += 1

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
        """The agent's state as an xarray Dataset.

        Every leaf of the back-end state is a variable named by its path in the
        state's pytree (``state.mean``, ``state.cov`` for a Gaussian;
        :func:`state_variable_names`) with dims ``(arm, <name>_0, ...)`` (no
        ``arm`` axis for a pooled model's joint state), so any model and
        back-end (a Gaussian, a history with NUTS draws, guide parameters)
        saves and loads exactly, and a file whose state has another structure
        is refused by name; ``counts``, ``reward_sums``, ``label_counts`` and
        ``preference`` sit beside. The file is agent format 3
        (:data:`bandits.netcdf.FORMAT_VERSIONS`).
        """
        config = {
            "policy": self.policy_name,
            "policy_params": {f.name: getattr(self.policy, f.name) for f in fields(self.policy) if f.init},
            "backend": self.backend_name,
            "backend_options": self.backend_options,
            "model": self.model.name,
            "model_options": self.model_options,
            "capacity": self.capacity,
            "bucket": self.bucket,
            "horizon": self.horizon,
            "seed": self.seed,
            "precision": self.precision,
            "prior_mean": self.prior_mean,
            "prior_var": self.prior_var,
            "n_features": self.n_features,
            "unlogged_observations": self.unlogged_observations,
        }
        data = {
            "counts": ("arm", self.counts),
            "reward_sums": ("arm", self.reward_sums),
            "label_counts": (("arm", "outcome"), self.label_counts),
            "preference": ("outcome", self.preference),
        }
        if self.decisions:  # the decision log, so that a save and a load lose none of it
            rows = self.decisions
            nan = np.full(self.n_arms, np.nan)
            data["log_contexts"] = (("decision", "arm", "feature"), np.stack([r["contexts"] for r in rows]))
            data["log_choice"] = ("decision", np.array([r["choice"] for r in rows], dtype=np.int32))
            data["log_observed"] = ("decision", np.array([r["observed"] for r in rows], dtype=np.int32))
            data["log_preference"] = (("decision", "outcome"), np.stack([r["preference"] for r in rows]))
            props = [nan if r["propensity"] is None else r["propensity"] for r in rows]
            data["log_propensity"] = (("decision", "arm"), np.stack(props))
        lead = () if self._arms.pooled else ("arm",)
        for name, leaf in zip(state_variable_names(self.state), jax.tree.leaves(self.state)):
            leaf = np.asarray(leaf)
            if leaf.dtype == bool:
                leaf = leaf.astype(np.int8)
            data[name] = (lead + tuple(f"{name}_{j}" for j in range(leaf.ndim - len(lead))), leaf)
        return xr.Dataset(
            data,
            coords={"outcome": list(self.label_names), "arm": np.arange(self.n_arms)},
            attrs={"aif_cmab_agent": json.dumps(config), **format_stamp("agent")},
        )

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
        """Rebuild an agent saved with :meth:`save`.

        Raises
        ------
        ValueError
            One line naming the file: not a readable netCDF file, not an agent
            file, an edited configuration (bad JSON, a missing key, an unknown
            model, back-end or policy), state arrays missing or of the wrong
            shape, non-finite beliefs, counts that are not non-negative
            integers of the agent's sizes.
        """
        from bandits.netcdf import open_netcdf

        ds = open_netcdf(path, "agent file")
        if "aif_cmab_agent" not in ds.attrs:
            raise ValueError(f"{path} is not an aif-cmab agent file (no aif_cmab_agent attribute)")
        check_format(ds.attrs, "agent", path)
        try:
            config = json.loads(ds.attrs["aif_cmab_agent"])
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: the agent's configuration is not valid JSON ({err})") from None
        missing = [k for k in ("n_features", "policy", "policy_params", "backend", "prior_mean", "prior_var") if k not in config]
        missing += [v for v in ("counts", "reward_sums", "preference") if v not in ds]
        if missing or "arm" not in ds.sizes or "outcome" not in ds.coords:
            raise ValueError(f"{path}: not a complete agent file (missing {', '.join(missing) or 'arm/outcome'})")
        try:
            agent = cls(
                ds.sizes["arm"],
                config["n_features"],
                [str(v) for v in ds["outcome"].values],
                policy=make_policy(config["policy"], **config["policy_params"]),
                preference=ds["preference"].values,
                backend=config["backend"],
                prior_mean=config["prior_mean"],
                prior_var=config["prior_var"],
                capacity=config.get("capacity", 256),
                bucket=config.get("bucket", DEFAULT_BUCKET),
                horizon=config.get("horizon"),
                seed=config.get("seed", 0),
                precision=config.get("precision", "float64"),
                backend_options=config.get("backend_options"),
                model=config.get("model", "softmax_arm"),
                model_options=config.get("model_options"),
            )
        except (ValueError, TypeError, KeyError) as err:
            raise ValueError(f"{path}: the saved configuration does not build an agent: {err}") from None
        leaves, treedef = jax.tree.flatten(agent.state)
        names = state_variable_names(agent.state)
        saved = sorted(str(v) for v in ds.data_vars if str(v).startswith("state."))
        if saved != sorted(names):
            raise ValueError(
                f"{path}: the saved state ({', '.join(saved) or 'none'}) is not the state of model "
                f"{agent.model.name} with back-end {agent.backend_name} ({', '.join(names)})"
            )
        loaded = []
        for name, leaf in zip(names, leaves):
            leaf = np.asarray(leaf)
            value = ds[name].values
            if value.ndim != leaf.ndim or value.shape[:1] != leaf.shape[:1]:
                raise ValueError(f"{path}: state variable {name} has shape {value.shape}, expected {leaf.ndim} axes like {leaf.shape}")
            if np.issubdtype(value.dtype, np.floating) and not np.all(np.isfinite(value)):
                raise ValueError(f"{path}: state variable {name} holds NaN or infinite values")
            if leaf.dtype == bool and not np.all(np.isin(value, (0, 1))):
                raise ValueError(f"{path}: state variable {name} is a mask and must hold 0 or 1")
            loaded.append(value.astype(leaf.dtype))
        k, f = agent.n_arms, agent.n_outcomes
        arrays = {"counts": (k,), "reward_sums": (k,), "label_counts": (k, f)}
        for name, shape in arrays.items():
            if name in ds:
                value = ds[name].values
                if value.shape != shape or not np.all(np.isfinite(value)) or np.any(value < 0):
                    raise ValueError(f"{path}: {name} must be {shape} non-negative and finite, got shape {value.shape}")
        if not np.all(ds["counts"].values == np.round(ds["counts"].values)):
            raise ValueError(f"{path}: counts must be integers")
        with computing_in(agent.precision):
            agent.state = jax.tree.unflatten(treedef, [jnp.asarray(v) for v in loaded])
        _check_state_invariants(agent, ds, path)
        agent.counts = ds["counts"].values.astype(np.int64)
        agent.reward_sums = ds["reward_sums"].values.astype(float)
        if "label_counts" in ds:
            agent.label_counts = ds["label_counts"].values.astype(np.int64)
        if "log_choice" in ds:
            agent.decisions = _read_decisions(ds, agent, path)
        agent.unlogged_observations = int(config.get("unlogged_observations", 0))
        return agent
