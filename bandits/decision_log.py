"""The decision log: what an agent saw, chose and observed, as an xarray Dataset in netCDF.

A log is what a rover (or a person choosing sites by hand) leaves behind, and
all that :mod:`evaluation.logs.inverse_aif` and :mod:`evaluation.logs.off_policy`
read. Dims ``run, step, arm, feature, outcome`` (a run is one episode; a log
from a single mission has one). Variables:

- ``contexts`` (run, step, arm, feature): the context every site showed at the decision;
- ``choice`` (run, step): the site chosen; ``observed`` (run, step): the label seen there;
- ``preference`` (run, step, outcome): the preference in force; ``target``
  (run, step), its most preferred label; ``reward`` (run, step): ``observed == target``;
- ``propensity`` (run, step, arm): the behaviour policy's probability of
  each site at the decision, when it has one (the ``has_propensity`` attribute
  is 1), all NaN otherwise (Thompson sampling has no closed form);
- ``psi`` (run, step, arm) and ``counterfactual_outcome`` (run, step, arm),
  optional: ``p(target | Theta*_k, x_k)`` and the label every site would have
  given, which only a simulator knows; off-policy estimates are checked
  against them.

``attrs``: the format stamp (``log/1``), ``behaviour`` (the policy's label),
``horizon`` (the decisions planned, T unless given), and free-form provenance.
Every log is checked on write and on read (:func:`check_log`): an
inconsistent file is refused with one line naming the problem.
"""

import json

import numpy as np
import xarray as xr

from bandits import netcdf

#: How far a row of propensities or of a preference may sum from one.
SUM_TOLERANCE = 1e-6


def _check_finite(name: str, a: np.ndarray) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} must be finite; the first bad entry is at index {tuple(int(i) for i in bad)}")


def _check_labels(name: str, a: np.ndarray, size: int, what: str) -> np.ndarray:
    if not np.issubdtype(a.dtype, np.integer):
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise ValueError(f"{name} must hold integer {what} indices")
    a = a.astype(np.int64)
    if a.size and (a.min() < 0 or a.max() >= size):
        raise ValueError(f"{name} must be {what} indices in 0..{size - 1}, found {a.min()}..{a.max()}")
    return a


def _check_distributions(name: str, p: np.ndarray, *, positive: bool) -> None:
    _check_finite(name, p)
    if positive and np.any(p <= 0):
        raise ValueError(f"{name} must be positive everywhere (log p enters the EFE); min is {p.min():.3g}")
    if np.any(p < 0):
        raise ValueError(f"{name} must be non-negative; min is {p.min():.3g}")
    err = np.abs(p.sum(axis=-1) - 1.0)
    if np.any(err > SUM_TOLERANCE):
        where = tuple(int(i) for i in np.argwhere(err > SUM_TOLERANCE)[0])
        raise ValueError(f"{name} must sum to 1 over its last axis; at {where} it sums to {p.sum(axis=-1)[where]:.6g}")


def make_log(
    contexts,
    choice,
    observed,
    preference,
    *,
    label_names,
    propensity=None,
    psi=None,
    counterfactual_outcome=None,
    arm_names=None,
    behaviour: str = "unknown",
    horizon: int | None = None,
    attrs: dict | None = None,
) -> xr.Dataset:
    """Build a checked decision log.

    Parameters
    ----------
    contexts : array, (R, T, K, C)
    choice, observed : int arrays, (R, T)
    preference : array, (R, T, F) or (T, F) (the same schedule in every run)
    label_names : sequence of F str
    propensity : array, (R, T, K), optional
        The behaviour policy's choice probabilities; omitted or all NaN: absent.
    psi : array, (R, T, K), optional
        The simulator's ``p(target | Theta*_k, x_k)``.
    counterfactual_outcome : int array, (R, T, K), optional
        The label every site would have given at each decision (the simulator's
        draws; the chosen site's is ``observed``).
    arm_names : sequence of K str, optional
    behaviour : str
        The behaviour policy's label.
    horizon : int, optional
        The decisions the behaviour policy planned for (T by default; UCB-type policies read it).
    attrs : dict, optional
        Provenance, stored as JSON strings.

    Raises
    ------
    ValueError
        One line naming the problem: wrong shapes, non-finite contexts, choices
        or labels out of range, a preference that is not a distribution,
        propensities that do not sum to one or are zero at the chosen site,
        ``psi`` outside [0, 1], repeated names.
    """
    contexts = np.asarray(contexts, dtype=float)
    if contexts.ndim != 4:
        raise ValueError(f"contexts must be (run, step, arm, feature), got shape {contexts.shape}")
    n_runs, n_steps, n_arms, n_features = contexts.shape
    if min(contexts.shape) < 1:
        raise ValueError(f"a log needs at least one run, step, arm and feature, got contexts of shape {contexts.shape}")
    labels = [str(x) for x in label_names]
    arms = [f"site {k}" for k in range(n_arms)] if arm_names is None else [str(x) for x in arm_names]
    for what, names, size in (("label", labels, None), ("arm", arms, n_arms)):
        if size is not None and len(names) != size:
            raise ValueError(f"{len(names)} {what} names for {size} {what}s")
        if len(set(names)) != len(names):
            raise ValueError(f"{what} names must be unique, got {names}")
    n_labels = len(labels)
    if n_labels < 2:
        raise ValueError(f"a log needs at least two labels, got {n_labels}")
    data = {"contexts": (("run", "step", "arm", "feature"), contexts)}
    for name, values, size, what in (("choice", choice, n_arms, "site"), ("observed", observed, n_labels, "label")):
        a = np.asarray(values)
        if a.shape != (n_runs, n_steps):
            raise ValueError(f"{name} must be (run, step) = {(n_runs, n_steps)}, got shape {a.shape}")
        data[name] = (("run", "step"), _check_labels(name, a, size, what).astype(np.int32))
    pref = np.asarray(preference, dtype=float)
    if pref.ndim == 2:
        pref = np.broadcast_to(pref, (n_runs,) + pref.shape)
    if pref.shape != (n_runs, n_steps, n_labels):
        raise ValueError(f"preference must be (run, step, outcome) = {(n_runs, n_steps, n_labels)} or (step, outcome), got {pref.shape}")
    data["preference"] = (("run", "step", "outcome"), np.array(pref))
    has_propensity = propensity is not None and not np.all(np.isnan(np.asarray(propensity, dtype=float)))
    if has_propensity:
        prop = np.asarray(propensity, dtype=float)
        if prop.shape != (n_runs, n_steps, n_arms):
            raise ValueError(f"propensity must be (run, step, arm) = {(n_runs, n_steps, n_arms)}, got {prop.shape}")
    else:
        prop = np.full((n_runs, n_steps, n_arms), np.nan)
    data["propensity"] = (("run", "step", "arm"), prop)
    if psi is not None:
        psi = np.asarray(psi, dtype=float)
        if psi.shape != (n_runs, n_steps, n_arms):
            raise ValueError(f"psi must be (run, step, arm) = {(n_runs, n_steps, n_arms)}, got {psi.shape}")
        data["psi"] = (("run", "step", "arm"), psi)
    if counterfactual_outcome is not None:
        cf = np.asarray(counterfactual_outcome)
        if cf.shape != (n_runs, n_steps, n_arms):
            raise ValueError(f"counterfactual_outcome must be (run, step, arm) = {(n_runs, n_steps, n_arms)}, got {cf.shape}")
        data["counterfactual_outcome"] = (
            ("run", "step", "arm"),
            _check_labels("counterfactual_outcome", cf, n_labels, "label").astype(np.int32),
        )
    ds = xr.Dataset(data, coords={"run": np.arange(n_runs), "step": np.arange(n_steps), "arm": arms, "outcome": labels})
    ds["target"] = ds["preference"].argmax("outcome").astype(np.int32)
    ds["reward"] = (ds["observed"] == ds["target"]).astype(np.int8)
    ds.attrs.update(
        {
            "title": "aif-cmab decision log",
            **netcdf.format_stamp("log"),
            "behaviour": str(behaviour),
            "has_propensity": int(has_propensity),
            "horizon": int(n_steps if horizon is None else horizon),
        }
    )
    for k, v in (attrs or {}).items():
        ds.attrs[k] = v if isinstance(v, (str, int, float)) else json.dumps(v)
    return check_log(ds)


def check_log(ds: xr.Dataset, where: str = "the log") -> xr.Dataset:
    """Check a log against its own invariants (shapes, ranges, distributions); return it.

    Raises
    ------
    ValueError
        ``"{where}: ..."`` naming the first broken invariant.
    """
    try:
        for name in ("contexts", "choice", "observed", "preference", "propensity", "target", "reward"):
            if name not in ds:
                raise ValueError(f"it has no variable {name!r}; is it a decision log?")
        n_arms, n_labels = ds.sizes["arm"], ds.sizes["outcome"]
        _check_finite("contexts", ds["contexts"].values)
        choice = _check_labels("choice", ds["choice"].values, n_arms, "site")
        _check_labels("observed", ds["observed"].values, n_labels, "label")
        _check_distributions("preference", ds["preference"].values, positive=True)
        if np.any(ds["target"].values != ds["preference"].values.argmax(-1)):
            raise ValueError("target is not the most preferred label of the preference")
        wrong_reward = ds["reward"].values != (ds["observed"].values == ds["target"].values)
        if wrong_reward.any():
            r, t = (int(i) for i in np.argwhere(wrong_reward)[0])
            raise ValueError(f"reward at run {r}, step {t} is not whether the observed label was the target")
        marked = int(ds.attrs.get("has_propensity", 0))
        if marked not in (0, 1) or bool(marked) != bool(np.isfinite(ds["propensity"].values).any()):
            raise ValueError(f"has_propensity = {marked} disagrees with the propensity values (finite ones must be marked 1, all NaN 0)")
        if marked:
            prop = ds["propensity"].values
            _check_distributions("propensity", prop, positive=False)
            chosen = np.take_along_axis(prop, choice[..., None], axis=-1)[..., 0]
            if np.any(chosen <= 0):
                r, t = (int(i) for i in np.argwhere(chosen <= 0)[0])
                raise ValueError(
                    f"the propensity of the chosen site is zero at run {r}, step {t}: the log cannot come from its behaviour policy"
                )
        if "psi" in ds:
            psi = ds["psi"].values
            if not np.all((psi >= 0) & (psi <= 1)):
                raise ValueError("psi must be probabilities in [0, 1]")
        if "counterfactual_outcome" in ds:
            cf = _check_labels("counterfactual_outcome", ds["counterfactual_outcome"].values, n_labels, "label")
            if np.any(np.take_along_axis(cf, choice[..., None], axis=-1)[..., 0] != ds["observed"].values):
                raise ValueError("counterfactual_outcome at the chosen site differs from observed")
        if int(ds.attrs.get("horizon", ds.sizes["step"])) < 1:
            raise ValueError("horizon must be positive")
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    return ds


def has_propensity(ds: xr.Dataset) -> bool:
    """Whether the log holds the behaviour policy's propensities."""
    return bool(int(ds.attrs.get("has_propensity", 0)))


def write_log(ds: xr.Dataset, path):
    """Check ``ds`` and write it atomically to ``path`` (netCDF4)."""
    check_log(ds, where=str(path))
    return netcdf.write_netcdf(ds, path)


def read_log(path) -> xr.Dataset:
    """Read and check a decision log written by :func:`write_log`.

    Raises
    ------
    ValueError
        For a missing or unreadable file, another kind of file, another format
        version, or a log that breaks its invariants (:func:`check_log`).
    """
    ds = netcdf.open_netcdf(path, "decision log", hint="write one with 'aif-cmab run --log' or 'aif-cmab log convert'")
    netcdf.check_format(ds.attrs, "log", path)
    return check_log(ds, where=str(path))


def log_file_name(policy: str) -> str:
    """``egreedy (running)`` -> ``egreedy-running.nc``: a policy label as a file name."""
    stem = "".join(c if c.isalnum() or c in "-_." else "-" for c in policy.strip()).strip("-.")
    while "--" in stem:
        stem = stem.replace("--", "-")
    return f"{stem or 'policy'}.nc"


def logs_from_experiment(instance, draws, results: dict, preferences, targets, *, horizon: int | None = None) -> dict:
    """One log per policy of :func:`evaluation.runner.run_experiment`'s output, ``psi`` included.

    A policy whose action probabilities are NaN (Thompson sampling) gets a log without propensities.
    """
    del targets  # the log's targets follow from the preferences
    contexts = np.asarray(draws.contexts)
    logs = {}
    for name, result in results.items():
        prop = np.asarray(result.info.action_probs, dtype=float)
        logs[name] = make_log(
            contexts,
            np.asarray(result.choice),
            np.asarray(result.outcome),
            np.asarray(preferences),
            label_names=instance.label_names,
            arm_names=instance.site_names,
            propensity=None if np.any(np.isnan(prop)) else prop,
            psi=np.asarray(draws.psi),
            counterfactual_outcome=np.asarray(draws.outcomes),
            behaviour=name,
            horizon=horizon,
            attrs={"instance_provenance": instance.provenance},
        )
    return logs
