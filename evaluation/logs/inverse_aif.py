"""Inverse active inference: the precision and preferences that explain a log's choices.

An active-inference agent chooses site k with probability
``q_t(k) = softmax_k(-gamma G_t(k; p))`` (the paper's eqs. 7-8). With the
beliefs replayed from the log (:func:`evaluation.logs.replay.replay_log`),
``G_t(k; p) = A_t(k) - sum_o q_t(o|k) log p(o)`` is known up to the
preference ``p``, so the choices are a NumPyro model in ``gamma`` and ``p``
(docs/design.md, section "Learning from logs"):

.. math::

    a_t \\sim \\mathrm{Categorical}\\big(\\mathrm{softmax}_k(-\\gamma A_t(k)
            + \\gamma \\textstyle\\sum_o q_t(o|k) \\log p_{s(t)}(o))\\big),
    \\qquad \\gamma \\sim \\mathrm{LogNormal}(\\log 10, 1.5),

with one preference per *segment* ``s(t)`` (a stretch of steps over which
the log's own target stays the same: the whole log for a stationary mission,
each period of a schedule). Two priors over a segment's preference:

- ``"target"`` (the paper's family): an unknown target label ``j`` (uniform,
  summed out exactly) with probability ``p_target ~ Uniform(1/F, 1)`` and
  ``(1 - p_target) / (F - 1)`` on every other label, so the target is the
  most preferred label. Only ``d = log p_target - log((1 - p_target)/(F - 1))``
  enters (a constant added to ``log p`` cancels in the softmax), so the
  likelihood of segment s is ``logsumexp_j sum_{t in s} log softmax(-gamma A_t
  + gamma d Q_t(., j))[a_t] - log F``. The posterior probability of each
  target comes with the draws (``target_probs``).
- ``"dirichlet"``: ``p_s ~ Dirichlet(alpha)``, any preference; ``alpha`` is
  ``concentration 1_F`` for a number, or a vector of F concentrations.

``runs="each"`` gives every run of the log its own parameters, each run's
posterior by its own NUTS chains (:mod:`evaluation.logs.fit_each`; how
recovery is checked over repeated logs); ``"joint"`` one operator for all
runs, by one NUTS.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import xarray as xr
from numpyro.infer import MCMC, NUTS

from evaluation.logs.fit_each import fit_each_run, per_run_segments, unpad_segments
from evaluation.logs.replay import Replay
from inference.validation import check_memory
from models import get_model, with_precision

#: The preference priors of :func:`fit_preferences`.
PREFERENCE_PRIORS = ("target", "dirichlet")
#: The log-normal prior of the precision: ``(loc, scale)`` of ``log gamma``, centred at 10, 90 % within 0.85 .. 118.
GAMMA_PRIOR = (math.log(10.0), 1.5)


def segments(targets: np.ndarray, runs: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment index of each decision, the group (run or all runs) of each segment, and its logged target.

    ``targets`` is the log's (R, T) target. A segment is a stretch of steps
    with one logged target; with ``runs="joint"`` the runs' k-th stretches of
    the same target are one segment (one operator, one schedule).

    Returns
    -------
    segment : (R, T) int, index into the segments
    group : (S,) int, the parameter group of each segment (0 for ``"joint"``, the run for ``"each"``)
    logged : (S,) int, each segment's logged target
    """
    if runs not in ("each", "joint"):
        raise ValueError(f"runs must be 'each' or 'joint', got {runs!r}")
    keys, segment = {}, np.zeros(targets.shape, dtype=np.int64)
    groups, logged = [], []
    for r, row in enumerate(np.asarray(targets)):
        ordinal = np.concatenate([[0], np.cumsum(row[1:] != row[:-1])])
        for t, (o, target) in enumerate(zip(ordinal, row)):
            key = (r if runs == "each" else 0, int(o), int(target))
            if key not in keys:
                keys[key] = len(keys)
                groups.append(key[0])
                logged.append(int(target))
            segment[r, t] = keys[key]
    return segment, np.asarray(groups), np.asarray(logged)


def choice_model(offset, q, choice, segment, group, n_groups, *, prior="target", concentration=1.0, gamma_prior=GAMMA_PRIOR):
    """The NumPyro program of the choices (module docstring); flat over decisions N.

    Parameters
    ----------
    offset : (N, K) ``A_t(k)``
    q : (N, K, F) ``q_t(o | k)``
    choice : (N,) int
    segment : (N,) int, each decision's segment
    group : (S,) int, each segment's parameter group
    n_groups : int
    """
    n_labels = q.shape[-1]
    n_segments = group.shape[0]
    with numpyro.plate("group", n_groups):
        gamma = numpyro.sample("gamma", dist.LogNormal(*gamma_prior))
        if prior == "target":
            p_target = numpyro.sample("p_target", dist.Uniform(1.0 / n_labels, 1.0))
    g = gamma[group][segment][:, None]  # (N, 1)
    if prior == "target":
        d = jnp.log(p_target) - jnp.log((1.0 - p_target) / (n_labels - 1))
        gd = (gamma * d)[group][segment][:, None, None]
        logits = -g[..., None] * offset[..., None] + gd * q  # (N, K, F): candidate target j last
        ll = jnp.take_along_axis(logits, choice[:, None, None], axis=1)[:, 0] - jax.nn.logsumexp(logits, axis=1)  # (N, F)
        seg_ll = jax.ops.segment_sum(ll, segment, num_segments=n_segments)  # (S, F)
        numpyro.deterministic("target_probs", jax.nn.softmax(seg_ll, axis=-1))
        numpyro.factor("choices", jnp.sum(jax.nn.logsumexp(seg_ll, axis=-1) - jnp.log(n_labels)))
    else:
        with numpyro.plate("segment", n_segments):
            pref = numpyro.sample("preference", dist.Dirichlet(jnp.broadcast_to(jnp.asarray(concentration, q.dtype), (n_labels,))))
        log_pref = jnp.log(pref)[segment]  # (N, F)
        logits = -g * (offset - jnp.einsum("nkf,nf->nk", q, log_pref))
        numpyro.sample("choice", dist.Categorical(logits=logits), obs=choice)


def check_fit_inputs(
    log: xr.Dataset, replay: Replay | None, model: str, prior: str, concentration, *, runs="joint", num_chains=None, num_samples=None
) -> None:
    """Refuse, with one line, what the fit cannot use (``replay=None``: before the replay is made).

    With ``num_chains`` and ``num_samples``, also draws that would not fit the
    machine's memory (:func:`inference.validation.check_memory`).
    """
    if num_chains is not None and num_samples is not None:
        _, group, _ = segments(log["target"].values, runs)
        # the draws kept: gamma and p_target per group, a label distribution per segment (float64), held about
        # three times over (NumPyro's samples, their constrained copy, the DataTree)
        per_draw = 2 * (int(group.max()) + 1) + len(group) * log.sizes["outcome"]
        check_memory(
            3 * 8 * float(num_chains) * float(num_samples) * per_draw,
            f"the fit's {num_chains} x {num_samples} draws",
            hint="fewer --samples or --chains",
        )
    if prior not in PREFERENCE_PRIORS:
        raise ValueError(f"unknown preference prior {prior!r}; choose one of {', '.join(PREFERENCE_PRIORS)}")
    alpha = np.asarray(concentration, dtype=float)
    n_labels = log.sizes["outcome"]
    if alpha.ndim > 1 or (alpha.ndim == 1 and alpha.shape[0] != n_labels):
        raise ValueError(
            f"a Dirichlet concentration of shape {alpha.shape} for a log over {n_labels} labels: give one number or {n_labels}"
        )
    if not (np.all(np.isfinite(alpha)) and np.all(alpha > 0)):
        raise ValueError(f"the Dirichlet concentration must be positive and finite, got {concentration}")
    if get_model(model).binary:
        raise ValueError(f"model {model!r} sees only hit or miss of the logged target, so its EFE cannot tell one preference from another")
    if replay is not None and replay.q.shape[:3] != log["propensity"].shape:
        raise ValueError(f"the replay is {replay.q.shape[:3]} (run, step, arm), the log {log['propensity'].shape}")


@with_precision
def fit_preferences(
    log: xr.Dataset,
    replay: Replay,
    *,
    prior: str = "target",
    runs: str = "joint",
    concentration=1.0,
    model: str = "softmax_arm",
    num_warmup: int = 500,
    num_samples: int = 500,
    num_chains: int = 2,
    seed: int = 0,
    progress: bool = False,
    precision: str = "float64",
) -> xr.DataTree:
    """NUTS over the choice model of ``log`` with its replayed beliefs; the posterior as an ArviZ DataTree.

    Parameters
    ----------
    log : Dataset
        A decision log.
    replay : Replay
        :func:`~evaluation.logs.replay.replay_log` of ``log`` (any approximation and back-end).
    prior : {"target", "dirichlet"}
    runs : {"joint", "each"}
    concentration : float or sequence of F floats
        The Dirichlet prior's concentration (``prior="dirichlet"``).
    model : str
        The arm model the replay used (a binary model is refused).
    num_warmup, num_samples, num_chains, seed : NUTS settings (chains vectorised).
    progress : bool
        NumPyro's progress bar of the joint fit (``runs="each"`` is one compiled program, seconds long).
    precision : {"float64", "float32"}

    Returns
    -------
    DataTree
        ``posterior`` with ``gamma`` (group), ``p_target`` (group) and
        ``target_probs`` (segment, outcome), or ``preference`` (segment,
        outcome); ``sample_stats`` (``diverging``, ``acceptance_rate``; per run too for
        ``runs="each"``, whose runs have their own chains); attrs with each segment's group and logged target.
    """
    import arviz as az

    check_fit_inputs(log, replay, model, prior, concentration, runs=runs, num_chains=num_chains, num_samples=num_samples)
    segment, group, logged = segments(log["target"].values, runs)
    n_groups = int(group.max()) + 1
    alpha = tuple(np.atleast_1d(np.asarray(concentration, float)).tolist())  # static for the jitted program
    sizes = {"num_warmup": num_warmup, "num_samples": num_samples, "num_chains": num_chains, "seed": seed}
    if runs == "each":
        posterior, stats = _fit_each(log, replay, segment, prior, alpha, sizes)
    else:
        posterior, stats = _fit_joint(log, replay, segment, group, prior, alpha, sizes, progress)
    group_name = "run" if runs == "each" else "group"
    dims = {"gamma": [group_name], "p_target": [group_name], "target_probs": ["segment", "outcome"], "preference": ["segment", "outcome"]}
    dims.update({name: [group_name] for name in stats if runs == "each"})  # each run's own chains
    dims = {k: v for k, v in dims.items() if k in posterior or k in stats}
    coords = {group_name: np.arange(n_groups), "segment": np.arange(len(group)), "outcome": list(log["outcome"].values)}
    tree = az.from_dict({"posterior": posterior, "sample_stats": stats}, dims=dims, coords=coords)
    tree.attrs.update(
        {
            "prior": prior,
            "runs": runs,
            "concentration": list(alpha),
            "gamma_prior": f"LogNormal({GAMMA_PRIOR[0]:.4f}, {GAMMA_PRIOR[1]})",
            "segment_group": group.astype(np.int64).tolist(),
            "segment_logged_target": logged.astype(np.int64).tolist(),
            "behaviour": str(log.attrs.get("behaviour", "unknown")),
        }
    )
    return tree


def _fit_joint(log, replay, segment, group, prior, alpha, sizes, progress):
    """One NUTS over all groups' parameters (NumPyro's ``MCMC``, chains vectorised): the posterior and sample stats, chain first."""
    flat = lambda a: jnp.asarray(a.reshape((-1,) + a.shape[2:]))  # noqa: E731
    choices = flat(log["choice"].values.astype(np.int32))
    args = (flat(replay.offset()), flat(replay.q), choices, flat(segment), jnp.asarray(group), int(group.max()) + 1)
    nuts = NUTS(choice_model)
    mcmc = MCMC(
        nuts, num_warmup=sizes["num_warmup"], num_samples=sizes["num_samples"], num_chains=sizes["num_chains"],
        chain_method="vectorized", progress_bar=progress,
    )  # fmt: skip
    mcmc.run(jax.random.PRNGKey(sizes["seed"]), *args, prior=prior, concentration=alpha, extra_fields=("accept_prob",))
    extra = mcmc.get_extra_fields(group_by_chain=True)
    stats = {"diverging": np.asarray(extra["diverging"]), "acceptance_rate": np.asarray(extra["accept_prob"])}
    return {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}, stats


def _fit_each(log, replay, segment, prior, alpha, sizes):
    """Each run by its own NUTS chains (:mod:`evaluation.logs.fit_each`): the posterior and sample stats, chain first."""
    local, n_segments = per_run_segments(segment)
    data = (jnp.asarray(replay.offset()), jnp.asarray(replay.q), jnp.asarray(log["choice"].values.astype(np.int32)), jnp.asarray(local))
    samples, stats = fit_each_run(choice_model, data, n_segments, {"prior": prior, "concentration": alpha}, **sizes)
    posterior = {name: samples[name][..., 0] for name in ("gamma", "p_target") if name in samples}  # each run's one group
    posterior.update({name: unpad_segments(samples[name], n_segments) for name in ("target_probs", "preference") if name in samples})
    return posterior, stats
