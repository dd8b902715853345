"""The agent file (format ``agent/4``): an :class:`~bandits.agent.Agent` as an xarray Dataset in netCDF, and back.

Every leaf of the back-end state is a variable named by its path in the
state's pytree (``state.mean``, ``state.cov`` for a Gaussian;
:func:`state_variable_names`) with dims ``(arm, <name>_0, ...)`` (no ``arm``
axis for a pooled model's joint state), so any model and back-end (a
Gaussian, a history with NUTS draws, guide parameters) saves and loads
exactly, and a file whose state has another structure is refused by name.
``counts``, ``reward_sums``, ``label_counts`` and ``preference`` sit beside;
the decision log, when there is one, as ``log_*`` variables; the
configuration as JSON in the ``aif_cmab_agent`` attribute.

Format 4 writes every key of :data:`CONFIG_KEYS` and every variable of
:data:`ARRAYS`, and a file that lacks one is refused (format 3 files, some
written before ``unlogged_observations`` existed, were read with defaults
for the missing keys; they are now refused by their version).
"""

import json
from dataclasses import fields

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from bandits.netcdf import check_format, format_stamp
from bandits.policies import make_policy
from models import computing_in

#: The configuration keys an agent file holds, all required.
CONFIG_KEYS = (
    "policy",
    "policy_params",
    "backend",
    "backend_options",
    "model",
    "model_options",
    "capacity",
    "bucket",
    "horizon",
    "seed",
    "precision",
    "prior_mean",
    "prior_var",
    "n_features",
    "unlogged_observations",
)
#: The bookkeeping variables beside the state, all required: name -> dims.
ARRAYS = {"counts": ("arm",), "reward_sums": ("arm",), "label_counts": ("arm", "outcome"), "preference": ("outcome",)}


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


def agent_dataset(agent) -> xr.Dataset:
    """``agent`` as a Dataset of the agent file format (see the module docstring)."""
    config = {
        "policy": agent.policy_name,
        "policy_params": {f.name: getattr(agent.policy, f.name) for f in fields(agent.policy) if f.init},
        "backend": agent.backend_name,
        "backend_options": agent.backend_options,
        "model": agent.model.name,
        "model_options": agent.model_options,
        "capacity": agent.capacity,
        "bucket": agent.bucket,
        "horizon": agent.horizon,
        "seed": agent.seed,
        "precision": agent.precision,
        "prior_mean": agent.prior_mean,
        "prior_var": agent.prior_var,
        "n_features": agent.n_features,
        "unlogged_observations": agent.unlogged_observations,
    }
    values = {"counts": agent.counts, "reward_sums": agent.reward_sums, "label_counts": agent.label_counts, "preference": agent.preference}
    data = {name: (dims, values[name]) for name, dims in ARRAYS.items()}
    if agent.decisions:  # the decision log, so that a save and a load lose none of it
        rows = agent.decisions
        nan = np.full(agent.n_arms, np.nan)
        data["log_contexts"] = (("decision", "arm", "feature"), np.stack([r["contexts"] for r in rows]))
        data["log_choice"] = ("decision", np.array([r["choice"] for r in rows], dtype=np.int32))
        data["log_observed"] = ("decision", np.array([r["observed"] for r in rows], dtype=np.int32))
        data["log_preference"] = (("decision", "outcome"), np.stack([r["preference"] for r in rows]))
        props = [nan if r["propensity"] is None else r["propensity"] for r in rows]
        data["log_propensity"] = (("decision", "arm"), np.stack(props))
    lead = () if agent._arms.pooled else ("arm",)
    for name, leaf in zip(state_variable_names(agent.state), jax.tree.leaves(agent.state)):
        leaf = np.asarray(leaf)
        if leaf.dtype == bool:
            leaf = leaf.astype(np.int8)
        data[name] = (lead + tuple(f"{name}_{j}" for j in range(leaf.ndim - len(lead))), leaf)
    return xr.Dataset(
        data,
        coords={"outcome": list(agent.label_names), "arm": np.arange(agent.n_arms)},
        attrs={"aif_cmab_agent": json.dumps(config), **format_stamp("agent")},
    )


def _configuration(ds: xr.Dataset, path) -> dict:
    """The file's configuration, refused unless it is an agent file of this format with every key and array."""
    if "aif_cmab_agent" not in ds.attrs:
        raise ValueError(f"{path} is not an aif-cmab agent file (no aif_cmab_agent attribute)")
    check_format(ds.attrs, "agent", path)
    try:
        config = json.loads(ds.attrs["aif_cmab_agent"])
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: the agent's configuration is not valid JSON ({err})") from None
    if not isinstance(config, dict):
        raise ValueError(f"{path}: the agent's configuration is not a JSON object")
    missing = [k for k in CONFIG_KEYS if k not in config] + [v for v in ARRAYS if v not in ds]
    if missing or "arm" not in ds.sizes or "outcome" not in ds.coords:
        raise ValueError(f"{path}: not a complete agent file (missing {', '.join(missing) or 'arm/outcome'})")
    return config


def agent_from_dataset(cls, ds: xr.Dataset, path):
    """Rebuild an Agent (class ``cls``) from an agent file's Dataset ``ds`` read from ``path`` (named in every error).

    Raises
    ------
    ValueError
        See :meth:`bandits.agent.Agent.load`.
    """
    config = _configuration(ds, path)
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
            capacity=config["capacity"],
            bucket=config["bucket"],
            horizon=config["horizon"],
            seed=config["seed"],
            precision=config["precision"],
            backend_options=config["backend_options"],
            model=config["model"],
            model_options=config["model_options"],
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
    for name, shape in {"counts": (k,), "reward_sums": (k,), "label_counts": (k, f)}.items():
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
    agent.label_counts = ds["label_counts"].values.astype(np.int64)
    if "log_choice" in ds:
        agent.decisions = _read_decisions(ds, agent, path)
    agent.unlogged_observations = int(config["unlogged_observations"])
    return agent


def _check_state_invariants(agent, ds: xr.Dataset, path) -> None:
    """Refuse an agent file inconsistent with itself: counts against the label counts, rewards and the history; the
    history against its buffer and the capacity; outcomes in range; covariances symmetric positive definite."""
    counts = ds["counts"].values
    if not np.array_equal(ds["label_counts"].values.sum(-1), counts):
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
