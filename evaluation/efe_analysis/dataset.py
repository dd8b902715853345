"""The analysis Dataset assembled from the stages' outputs."""

import json
from dataclasses import asdict

import numpy as np
import xarray as xr

from bandits.netcdf import format_stamp
from evaluation.approximation_study.calibration import COEFFICIENT_MEASURES
from evaluation.efe_analysis.config import AnalysisConfig
from evaluation.efe_analysis.file_format import TITLE
from evaluation.efe_analysis.reference import Reference
from evaluation.efe_analysis.regret import with_regret
from evaluation.efe_analysis.trajectories import Inputs


def _kept_reference_draws(run, model, instance, n_out: int, keep_draws: int):
    """``(keep, variables)``: the indices of the reference NUTS draws kept (``keep_draws`` per chain, evenly
    thinned) and their posterior and sample-stats variables, ``theta`` for the softmax layout, else ``latent``."""
    ref = run.draws
    keep = np.unique(np.linspace(0, ref.shape[3] - 1, min(keep_draws, ref.shape[3])).round().astype(int))
    kept = {}
    if keep.size:
        draws = np.moveaxis(ref[:, :, :, keep], (2, 3), (0, 1))  # (chain, draw, state, arm, D)
        if model.softmax_layout and not model.binary and draws.shape[-1] == (instance.n_features + 1) * n_out:
            name, dims = "theta", ("coef", "outcome")
            draws = draws.reshape(draws.shape[:-1] + (instance.n_features + 1, n_out))
        else:
            name, dims = "latent", ("latent_dim",)
        kept[f"ref_{name}"] = (("chain", "draw", "state", "arm") + dims, draws)
        stat_dims = ("chain", "draw", "state", "arm")
        kept["ref_diverging"] = (stat_dims, np.moveaxis(run.diverging[:, :, :, keep], (2, 3), (0, 1)).astype(np.int8))
        kept["ref_accept_prob"] = (stat_dims, np.moveaxis(run.accept_prob[:, :, :, keep], (2, 3), (0, 1)))
        depth = np.ceil(np.log2(np.asarray(run.num_steps[:, :, :, keep], float) + 1.0)).astype(np.int16)
        kept["ref_tree_depth"] = (stat_dims, np.moveaxis(depth, (2, 3), (0, 1)))
        step = np.broadcast_to(run.step_size[:, :, :, None], run.accept_prob[:, :, :, keep].shape)
        kept["ref_step_size"] = (stat_dims, np.moveaxis(step, (2, 3), (0, 1)))
    return keep, kept


def analysis_dataset(
    inputs: Inputs, reference: Reference, out: dict, metrics: dict, regret, instance, config: AnalysisConfig, timings: dict
):
    """The analysis Dataset (analysis format, :data:`bandits.netcdf.FORMAT_VERSIONS`) from the stages' outputs.

    ``regret`` is :func:`regret_stage`'s dict, or None for the grid alone (the regret variables NaN, run 0 and no steps).
    """

    states, model, n_out = inputs.states, inputs.spec.model, inputs.spec.n_outcomes
    run, ref = reference.run, reference.run.draws
    n_states = states.contexts.shape[0]
    outcome_names = ["miss", "hit"] if model.binary else list(instance.label_names)
    dims4 = ("state", "arm", "backend", "approximation")
    keep, kept = _kept_reference_draws(run, model, instance, n_out, config.keep_draws)
    ds = xr.Dataset(
        {
            "G": (dims4, out["G"]),
            "risk": (dims4, out["risk"]),
            "ambiguity": (dims4, out["ambiguity"]),
            "q": (dims4 + ("outcome",), out["q"]),
            "relative_error": (dims4, metrics["relative_error"]),
            "G_ref": (("state", "arm"), reference.G),
            "G_ref_se": (("state", "arm"), reference.G_se),
            "q_ref": (("state", "arm", "outcome"), reference.q),
            "reference_rhat": (("state", "arm"), reference.rhat),
            "reference_ess_bulk": (("state", "arm"), reference.ess),
            "n_obs": (("state", "arm"), np.asarray(states.histories.count)),
            "history_context": (("state", "arm", "row", "feature"), np.asarray(states.histories.contexts)),
            "history_observed": (("state", "arm", "row"), np.asarray(states.histories.outcomes)),
            "history_mask": (("state", "arm", "row"), np.asarray(states.histories.mask).astype(np.int8)),
            "context": (("state", "arm", "feature"), np.asarray(states.contexts)),
            "preference": (("state", "outcome"), states.preference),
            "choice_agreement": (("state", "backend", "approximation"), metrics["choice_agreement"]),
            "rank_agreement": (("state", "backend", "approximation"), metrics["rank_agreement"]),
            "action_kl": (("state", "backend", "approximation"), metrics["action_kl"]),
            "risk_ref": (("state", "arm"), reference.risk),
            "ambiguity_ref": (("state", "arm"), reference.ambiguity),
            **{f"{v}_refbelief": (("state", "arm", "approximation"), reference.on_reference[v]) for v in ("G", "risk", "ambiguity")},
            "q_refbelief": (("state", "arm", "approximation", "outcome"), reference.on_reference["q"]),
            **{f"calib_{m}": (("state", "arm", "backend"), out[f"calib_{m}"]) for m in COEFFICIENT_MEASURES if f"calib_{m}" in out},
            **kept,
        },
        coords={
            "state": np.arange(n_states),
            "run": ("state", states.run),
            "step": ("state", states.step),
            "arm": list(instance.site_names),
            "backend": list(config.backends),
            "approximation": list(config.approximations),
            "outcome": outcome_names,
            **(
                {
                    "chain": np.arange(ref.shape[2]),
                    "draw": np.arange(keep.size),
                    "kept_draw": ("draw", keep),
                    "coef": [f"pc{i + 1}" for i in range(instance.n_features)] + ["bias"],
                }
                if keep.size
                else {}
            ),
        },
    )
    if "ref_latent" in ds:
        ds = ds.drop_vars("coef")
    if regret is None:
        pairs = (len(config.backends), len(config.approximations))
        regret = {"final_regret": np.full(pairs + (1,), np.nan), "regret_seconds": np.full(pairs, np.nan)}
    ds = with_regret(ds, regret, config)
    return _described(ds, inputs, instance, config, timings)


def _described(ds: xr.Dataset, inputs: Inputs, instance, config: AnalysisConfig, timings: dict) -> xr.Dataset:
    """``ds`` with the variables' long names and the file's attributes (format, config, timings, versions, provenance)."""
    from evaluation.results import package_versions

    ds["history_observed"].attrs["long_name"] = "labels seen at the arm before the state (rows with history_mask 1)"
    ds["relative_error"].attrs["long_name"] = "(G - G_ref) / |G_ref|, G_ref: MC over long NUTS draws"
    ds["action_kl"].attrs["long_name"] = "KL(softmax(-gamma G_ref) || softmax(-gamma G)) over arms"
    ds["G_refbelief"].attrs["long_name"] = (
        "each approximation's rule applied to the reference draws (G_refbelief - G_ref: the integral error)"
    )
    ds.attrs.update(
        {
            "title": TITLE,
            **format_stamp("analysis"),
            "config": json.dumps(asdict(config)),
            "timings": json.dumps(timings),
            "versions": json.dumps(package_versions()),
            "instance_provenance": json.dumps(instance.provenance),
            "prior_mean": float(inputs.scenario.prior_mean),  # the scenario's prior, so a reader needs no scenario file
            "prior_var": float(inputs.scenario.prior_var),
        }
    )
    return ds
