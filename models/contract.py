"""The arm-model contract: what a NumPyro program must offer to run in the framework.

An arm model is an :class:`ArmModel`: a NumPyro program plus three small
facts about it. The program is the only source of the log density (the batch
back-ends read it through :func:`numpyro.infer.util.potential_energy`); the
facts tell the framework how to get outcome probabilities from a posterior
draw.

The program
-----------
``program(contexts, outcomes=None, *, mask=None, n_outcomes, **hyperparameters)``

- ``contexts`` ``(N, C)``, ``outcomes`` ``(N,)`` int (``None`` samples them),
  ``mask`` ``(N,)`` bool: rows with ``False`` must add exactly zero
  log-likelihood (wrap the observation in ``numpyro.handlers.mask``);
- the observation is the sample site ``"outcome"`` of shape ``(N,)``, a
  distribution over ``0..n_outcomes-1``;
- every other sample site is a latent parameter, listed in ``latent``;
- a pooled model (arms that share parameters) also takes ``arms`` ``(N,)``
  int, the arm of each row, and ``n_arms``.

The facts
---------
``arm_params(latents) -> (P,)`` (``(K, P)`` when pooled)
    The parameter of one arm (or of every arm) from a dict of the latent
    sites' values (constrained space).
``logits(param, context) -> (F,)``
    Log outcome probabilities of one arm at one context, up to a constant:
    ``p(o | param, x) = softmax(logits(param, x))_o``. The registration check
    asserts that these are the probabilities of the program's ``outcome`` site.
``softmax_layout``
    ``True`` when ``param`` is the flattened ``Theta`` of :mod:`models.layout`
    and ``logits`` is ``x~ @ Theta``: the logits are then linear in the
    parameter, and the exact logit-space predictive applies to a Gaussian
    belief over it.
``log_concave``
    ``True`` when the posterior is log-concave in the unconstrained latent
    (a log-concave likelihood with a Gaussian prior): the batch Laplace back-end
    then uses plain Newton steps, otherwise steps with a modified Cholesky
    factor of the Hessian shifted to be positive definite
    (:func:`inference.backends.batch_laplace.modified_cholesky`).
``gaussian_prior``
    ``True`` for the paper's arm: an independent Gaussian prior
    ``N(prior_mean 1, prior_var I)`` over one arm's flat ``Theta``. The exact
    Gaussian belief and the online logit-space Laplace back-end apply; the
    framework asks this flag, never the model's name.
``binary``
    ``True`` when the outcome is a hit (1) or a miss (0) of the current target
    label (the ICRA 2023 formulation); the framework codes labels and the
    preference accordingly (:func:`code_outcome`, :func:`code_preference`).

:func:`check_model` traces the program on a two-row history and raises
:class:`ModelContractError` saying what is missing; :func:`models.register_model`
calls it.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from numpyro import handlers
from numpyro.infer.util import log_density


class ModelContractError(ValueError):
    """A program does not follow the arm-model contract (the message says how)."""


class ArmModel(NamedTuple):
    """A NumPyro arm program and what the framework needs to know about it (see the module docstring).

    Attributes
    ----------
    name : str
        Registry name (``aif-cmab run --model NAME``).
    program : callable
        The NumPyro program.
    latent : tuple of str
        The latent sample sites.
    arm_params : callable
        ``dict of latent values -> (P,)``, or ``(K, P)`` when ``pooled``.
    logits : callable
        ``(param (P,), context (C,)) -> (F,)`` log outcome probabilities up to a constant.
    hyperparameters : dict
        Names and defaults of the program's keyword hyperparameters.
    softmax_layout : bool
        The parameter is the flat softmax ``Theta`` (exact logit-space predictive).
    binary : bool
        Outcomes are hit (1) / miss (0) of the target label, ``F = 2``.
    pooled : bool
        One latent over all arms; the program takes ``arms`` and ``n_arms``.
    log_concave : bool
        The log posterior is concave in the unconstrained latent.
    description : str
        One line for ``--help`` and listings.
    gaussian_prior : bool
        The program is the paper's arm: a Gaussian prior ``N(prior_mean 1, prior_var I)`` over the
        flat softmax ``Theta`` of one arm (``softmax_layout`` and not ``pooled``). The exact Gaussian
        belief over ``Theta`` and the online logit-space Laplace (``laplace``) then apply.
    constraints : dict, optional
        Hyperparameter name -> the NumPyro constraint its value must satisfy
        (``numpyro.distributions.constraints.positive`` for a scale or a concentration); :meth:`bind`
        refuses a value outside it by name, before anything is traced.
    """

    name: str
    program: Callable
    latent: tuple
    arm_params: Callable
    logits: Callable
    hyperparameters: dict
    softmax_layout: bool = False
    binary: bool = False
    pooled: bool = False
    log_concave: bool = False
    description: str = ""
    gaussian_prior: bool = False
    constraints: dict | None = None

    def n_model_outcomes(self, n_labels: int) -> int:
        """Number of outcomes the program sees: 2 for a binary model, else the number of labels."""
        return 2 if self.binary else int(n_labels)

    def bind(self, n_outcomes: int, n_arms: int | None = None, **hyperparameters) -> Callable:
        """The program with its hyperparameters bound: ``bound(contexts, outcomes=None, mask=None, arms=None)``.

        Raises
        ------
        ValueError
            For a hyperparameter the model does not have, or a value that is not a finite number where the
            model's default is a number (``pool_scale=abc`` was NumPy's "could not convert string to float").
        """
        unknown = set(hyperparameters) - set(self.hyperparameters)
        if unknown:
            known = ", ".join(self.hyperparameters) or "none"
            raise ValueError(f"model {self.name!r} has no hyperparameter {', '.join(sorted(unknown))}; it has: {known}")
        for key, value in hyperparameters.items():
            default = self.hyperparameters[key]
            if isinstance(default, bool) or not isinstance(default, int | float) or isinstance(value, jax.core.Tracer):
                continue
            try:
                finite = not isinstance(value, bool | str) and bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
            except (TypeError, ValueError):
                finite = False
            if not finite:
                raise ValueError(f"model {self.name!r}: hyperparameter {key} must be a finite number, got {value!r}")
            constraint = (self.constraints or {}).get(key)
            if constraint is not None and not satisfies(constraint, value):
                raise ValueError(f"model {self.name!r}: hyperparameter {key} must be {describe_constraint(constraint)}, got {value!r}")
        kwargs = {**self.hyperparameters, **hyperparameters, "n_outcomes": int(n_outcomes)}
        if self.pooled:
            if n_arms is None:
                raise ValueError(f"the pooled model {self.name!r} needs n_arms")
            kwargs["n_arms"] = int(n_arms)

            def bound(contexts, outcomes=None, mask=None, arms=None):
                return self.program(contexts, outcomes, mask=mask, arms=arms, **kwargs)
        else:

            def bound(contexts, outcomes=None, mask=None, arms=None):
                return self.program(contexts, outcomes, mask=mask, **kwargs)

        return bound


def satisfies(constraint, value) -> bool:
    """Whether every element of the number or array ``value`` lies in the NumPyro ``constraint``."""
    return bool(np.all(constraint.check(np.asarray(value, dtype=float))))


def describe_constraint(constraint) -> str:
    """A NumPyro constraint in words: ``"> 0"`` for ``constraints.positive``, ``">= 0"`` for ``nonnegative``,
    ``"in [0, 1]"`` for ``unit_interval``; a bound counts as included when the constraint holds at it."""
    lower, upper = getattr(constraint, "lower_bound", None), getattr(constraint, "upper_bound", None)
    closed = {b: b is not None and satisfies(constraint, b) for b in (lower, upper)}
    if lower is not None and upper is not None:
        return f"in {'[' if closed[lower] else '('}{lower:g}, {upper:g}{']' if closed[upper] else ')'}"
    if lower is not None:
        return f"{'>=' if closed[lower] else '>'} {lower:g}"
    if upper is not None:
        return f"{'<=' if closed[upper] else '<'} {upper:g}"
    return f"in the support {constraint!r}"


def code_outcome(model: ArmModel, outcome: Array, target: Array) -> Array:
    """The outcome the program sees: the label, or ``1[label == target]`` for a binary model."""
    return (outcome == target).astype(jnp.int32) if model.binary else outcome


def code_preference(model: ArmModel, preference: Array, target: Array) -> Array:
    """The preference over the program's outcomes: ``(1 - p_t, p_t)`` for a binary model."""
    if not model.binary:
        return preference
    hit = preference[target]
    return jnp.stack([1.0 - hit, hit])


def code_label_counts(model: ArmModel, label_counts: Array, target: Array) -> Array:
    """Per-arm outcome counts ``(K, F)`` in the program's coding: ``(n_k - hits_k, hits_k)`` for a binary model."""
    if not model.binary:
        return label_counts
    hits = label_counts[:, target]
    return jnp.stack([label_counts.sum(axis=-1) - hits, hits], axis=-1)


def _fail(model_name: str, what: str) -> None:
    raise ModelContractError(f"arm model {model_name!r} breaks the contract (models/contract.py): {what}")


def check_model(model: ArmModel, *, n_features: int = 2, n_labels: int = 3, n_arms: int = 3) -> None:
    """Trace the program on a two-row history and check every clause of the contract.

    Checks: the signature (it runs with ``contexts, outcomes, mask`` and the
    hyperparameters); the latent sites exist and are not observed; the
    ``outcome`` site is observed with shape ``(N,)``; ``arm_params`` and
    ``logits`` give finite arrays of the stated shapes; ``softmax(logits)``
    equals the ``outcome`` site's probabilities (to 1e-6); a masked row adds
    zero log-likelihood.

    Raises
    ------
    ModelContractError
        Naming the first clause that fails.
    """
    name = getattr(model, "name", repr(model))
    if not isinstance(model, ArmModel):
        _fail(name, f"expected an ArmModel, got {type(model).__name__}")
    if not callable(model.program) or not callable(model.arm_params) or not callable(model.logits):
        _fail(name, "program, arm_params and logits must be callables")
    if not model.latent:
        _fail(name, "latent must name at least one sample site")
    if model.gaussian_prior and (
        not model.softmax_layout or model.pooled or model.binary or not {"prior_mean", "prior_var"} <= set(model.hyperparameters)
    ):
        _fail(
            name,
            "gaussian_prior needs softmax_layout, one arm (not pooled), labels (not binary) and the "
            "hyperparameters prior_mean and prior_var",
        )
    for key, constraint in (model.constraints or {}).items():
        if key not in model.hyperparameters:
            _fail(name, f"constraints names {key!r}, which is not one of its hyperparameters ({', '.join(model.hyperparameters)})")
        if not callable(getattr(constraint, "check", None)):
            _fail(name, f"the constraint of {key!r} must be a NumPyro constraint (with .check), got {constraint!r}")
        if not satisfies(constraint, model.hyperparameters[key]):
            _fail(name, f"the default {key}={model.hyperparameters[key]!r} is not {describe_constraint(constraint)}")
    n_out = model.n_model_outcomes(n_labels)
    rng = np.random.default_rng(0)
    contexts = jnp.asarray(rng.normal(size=(2, n_features)))
    outcomes = jnp.asarray([0, n_out - 1], jnp.int32)
    arms = jnp.asarray([0, n_arms - 1], jnp.int32)
    bound = model.bind(n_out, n_arms if model.pooled else None)
    try:
        trace = handlers.trace(handlers.seed(bound, 0)).get_trace(contexts, outcomes, mask=jnp.asarray([True, True]), arms=arms)
    except Exception as err:  # noqa: BLE001  (any failure of user code is a contract failure)
        _fail(name, f"the program does not run as program(contexts, outcomes, mask=..., n_outcomes=..., **hyperparameters): {err}")
    for site in model.latent:
        if site not in trace or trace[site]["type"] != "sample":
            _fail(name, f"no sample site {site!r} (the latent sites it lists); sites: {', '.join(trace)}")
        if trace[site]["is_observed"]:
            _fail(name, f"latent site {site!r} is observed")
    extra = [s for s, v in trace.items() if v["type"] == "sample" and not v["is_observed"] and s not in model.latent]
    if extra:
        _fail(name, f"sample sites {', '.join(extra)} are latent but not listed in latent")
    if "outcome" not in trace or not trace["outcome"]["is_observed"]:
        _fail(name, "no observed sample site 'outcome'")
    site = trace["outcome"]
    if jnp.shape(site["value"]) != (2,):
        _fail(name, f"the 'outcome' site must have shape (N,) = (2,), got {jnp.shape(site['value'])}")
    latents = {s: trace[s]["value"] for s in model.latent}
    try:
        params = jnp.asarray(model.arm_params(latents))
    except Exception as err:  # noqa: BLE001
        _fail(name, f"arm_params(latents) failed: {err}")
    want_ndim = 2 if model.pooled else 1
    if params.ndim != want_ndim or (model.pooled and params.shape[0] != n_arms):
        shape = "(K, P)" if model.pooled else "(P,)"
        _fail(name, f"arm_params must return {shape}, got shape {params.shape}")
    row_params = params[arms] if model.pooled else jnp.broadcast_to(params, (2,) + params.shape)
    try:
        logits = jax.vmap(model.logits)(row_params, contexts)
    except Exception as err:  # noqa: BLE001
        _fail(name, f"logits(param, context) failed: {err}")
    if logits.shape != (2, n_out):
        _fail(name, f"logits must return (F,) = ({n_out},) per context, got {logits.shape[1:]}")
    if not bool(jnp.all(jnp.isfinite(logits))):
        _fail(name, "logits are not finite at a prior draw")
    fn = site["fn"]
    program_lp = jnp.stack([fn.log_prob(jnp.full((2,), o, jnp.int32)) for o in range(n_out)], axis=-1)
    declared_lp = jax.nn.log_softmax(logits, axis=-1)
    gap = float(jnp.max(jnp.abs(program_lp - declared_lp)))
    if not gap < 1e-6:
        _fail(name, f"softmax(logits(param, x)) differs from the 'outcome' site's probabilities by {gap:.3g} (log scale)")
    both, _ = log_density(bound, (contexts, outcomes), {"mask": jnp.asarray([True, False]), "arms": arms}, latents)
    first, _ = log_density(bound, (contexts[:1], outcomes[:1]), {"mask": jnp.asarray([True]), "arms": arms[:1]}, latents)
    if not bool(jnp.isclose(both, first, rtol=1e-9, atol=1e-9)):
        _fail(name, "a row with mask False must add zero log-likelihood (wrap 'outcome' in numpyro.handlers.mask(mask=mask))")
