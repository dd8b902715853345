r"""The beliefs of all K arms under one model and one back-end: what the runner and the Agent hold.

:func:`arm_beliefs` lifts a back-end (:mod:`inference.backends`) to the whole
bandit. For a model with one parameter per arm, the state is the back-end's
per-arm state stacked over K (``vmap`` of ``init``; ``update`` acts on the
chosen arm's slice). For a pooled model (:mod:`models.hierarchical_softmax`)
the state is one joint state whose history carries each row's arm.

``beliefs(state)`` is what the policies see, stacked over arms:

- the softmax arm: the back-end's belief over ``theta`` itself (a Gaussian
  for the Laplace and VI back-ends, draws for NUTS), so the exact logit-space
  predictive applies;
- any other model: draws of each arm's parameter, ``param = arm_params(T(u))``
  with ``u`` the back-end's unconstrained latent draws (NUTS) or ``S`` draws
  of its Gaussian, ``u = mu + L eps`` with ``eps`` drawn once per arm by
  ``init`` from its key and kept in the state (common random numbers across
  steps and, as the runner gives every policy the same keys, across
  policies), and ``T`` the bijection to the sites' supports. A softmax-layout parameter gives a
  :class:`~inference.belief.SampleBelief`, any other a
  :class:`~inference.belief.LatentBelief` with the model's logits.
"""

import math
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from inference.backends import Backend, backend_spec, build_backend
from inference.belief import GaussianBelief, LatentBelief, SampleBelief, is_draws, prior_belief
from inference.history import fit_histories
from inference.memo import Same, frozen, remember
from models import check_model_options, get_model

#: The ``fold_in`` tag of the key that starts the beliefs (``ArmBeliefs.init``), apart from the per-step
#: keys (the runner folds the step index t < T into each run's key, the Agent its update count).
INIT_STREAM = 2**31 - 1


class LatentDrawsState(NamedTuple):
    """The state of a general model under a batch back-end: the back-end's state and its fixed normal draws ``eps``.

    ``eps`` is (K, S, D) for a per-arm model (every leaf of the state leads with the arm axis) and (S, D) for a pooled one.
    """

    backend: Any
    eps: Array


class ArmBeliefs(NamedTuple):
    """All arms' beliefs under one back-end; every function is pure and jits.

    Attributes
    ----------
    init : ``key -> state``, the prior of every arm (the key seeds whatever the
        back-end draws at the start: NUTS's stand-in prior draws, the low-rank
        guide's first factor, a general model's ``eps``).
    update : ``(key, state, arm, context, outcome) -> (state, info)``; ``outcome``
        as the program sees it, ``info`` the back-end's NamedTuple about this update.
    beliefs : ``state -> belief`` stacked over K.
    model : the :class:`~models.contract.ArmModel`.
    n_outcomes : outcomes the program sees (2 for a binary model).
    capacity : longest history (of one arm, or of all arms when pooled); ``None`` for the online back-end.
    pooled : whether one state covers all arms.
    """

    init: Callable[[Array], Any]
    update: Callable
    beliefs: Callable
    model: Any
    n_outcomes: int
    capacity: int | None
    pooled: bool

    def is_full(self, counts, arm: int) -> bool:
        """Whether observing ``arm`` now would overflow the history buffer (``counts`` per arm)."""
        if self.capacity is None:
            return False
        return int(sum(counts) if self.pooled else counts[arm]) >= self.capacity

    def rows_held(self, counts) -> int:
        """The most history rows any buffer holds, from the counts per arm ``(..., K)`` (all arms' sum when pooled)."""
        counts = np.asarray(counts)
        return int(counts.sum(axis=-1).max() if self.pooled else counts.max())

    def sized(self, state, rows: int, bucket: int):
        """``state`` with its history buffers at the smallest bucket (``bucket * 2^j``, at most the capacity) that holds
        ``rows`` rows (:func:`inference.history.fit_histories`); the online back-end's state unchanged."""
        if self.capacity is None:
            return state
        return fit_histories(state, min(rows, self.capacity), smallest=bucket, largest=self.capacity)

    def state_bytes(self, n_runs: int | None = None) -> int:
        """Bytes of the state of every arm at full capacity (of ``n_runs`` such states), from its shapes: nothing is allocated."""
        init = self.init if n_runs is None else jax.vmap(self.init)
        keys = jax.random.PRNGKey(0) if n_runs is None else jax.ShapeDtypeStruct((n_runs, 2), jnp.uint32)
        shapes = jax.eval_shape(init, keys)
        return int(sum(math.prod(leaf.shape) * leaf.dtype.itemsize for leaf in jax.tree.leaves(shapes)))


def check_prior(prior_mean, prior_var) -> None:
    """Refuse a prior ``N(prior_mean, prior_var)`` that is not a distribution (NaN, infinite, a variance <= 0)."""
    for name, value in (("prior_mean", prior_mean), ("prior_var", prior_var)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
            raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(float(prior_mean)):
        raise ValueError(f"prior_mean must be finite, got {prior_mean}")
    if not (math.isfinite(float(prior_var)) and float(prior_var) > 0):
        raise ValueError(f"prior_var must be positive and finite, got {prior_var}")


#: Arm beliefs made in this process, by their arguments (:func:`arm_beliefs`); at most :data:`MAX_REMEMBERED`.
_MADE: OrderedDict = OrderedDict()
MAX_REMEMBERED = 32


def forget_arm_beliefs() -> None:
    """Forget the arm beliefs :func:`arm_beliefs` remembered (the next call builds anew)."""
    _MADE.clear()


def remembered_arm_beliefs() -> int:
    """How many arm beliefs :func:`arm_beliefs` remembers now."""
    return len(_MADE)


def arm_beliefs(backend: str, **arguments) -> ArmBeliefs:
    """Beliefs of ``n_arms`` arms of ``model`` under back-end ``backend`` (arguments: :func:`build_arm_beliefs`).

    Equal arguments give the very same object (its functions are pure), so
    every later experiment or Agent that asks for the same beliefs reuses what
    JAX traced and compiled for the first (:mod:`inference.memo`; the model and
    the back-end count by their registry entries, so registering a new one
    under an old name builds anew).
    """
    from inference.backends import BACKENDS

    model = arguments.get("model")
    try:
        entry = get_model(model)
    except (ValueError, TypeError):  # an unknown or broken model: build_arm_beliefs raises the error that names it
        entry = None
    parts = frozen({k: v for k, v in arguments.items() if k != "model"})
    key = (Same(entry), Same(BACKENDS.get(backend)), backend, jax.config.jax_enable_x64, parts) if entry is not None else None
    return remember(_MADE, MAX_REMEMBERED, key, lambda: build_arm_beliefs(backend, **arguments))


def construction_key(arms: ArmBeliefs):
    """What :func:`arm_beliefs` made ``arms`` from (the model, the back-end's entry and name, the arguments), or ``None``.

    ``None`` when ``arms`` was not made (or is no longer remembered) there, or
    when its back-end's factory lives outside the four packages: its code would
    then be known only by its name (:mod:`evaluation.program_store`, which
    writes the rest of the key as text, refuses what it cannot name).
    """
    for key, made in list(_MADE.items()):
        if made is arms:
            entry = key[1].obj
            factory = entry.factory if isinstance(entry.factory, str) else getattr(entry.factory, "__module__", "")
            if factory.split(".")[0].split(":")[0] not in ("bandits", "inference", "models", "evaluation"):
                return None
            return key
    return None


def build_arm_beliefs(
    backend: str,
    *,
    n_arms: int,
    n_features: int,
    n_labels: int,
    capacity: int | None = None,
    model=None,
    prior_mean: float = 0.5,
    prior_var: float = 5.0,
    model_options: dict | None = None,
    belief_draws: int = 512,
    dtype=None,
    **options,
) -> ArmBeliefs:
    """Beliefs of ``n_arms`` arms of ``model`` under back-end ``backend``.

    Parameters
    ----------
    backend : str
        A name of :data:`inference.backends.BACKENDS`.
    n_arms, n_features, n_labels : int
        K, C and the number of labels F of the instance.
    capacity : int, optional
        Longest history of one arm (the batch back-ends); a pooled model's
        joint history holds ``capacity`` rows in all.
    model : ArmModel or str, optional
        A registered model; the softmax arm by default.
    prior_mean, prior_var : float
        Passed to the program where it has them.
    model_options : dict, optional
        Further hyperparameters of the program.
    belief_draws : int
        Draws of a Gaussian belief over a general model's latent (see module docstring).
    **options
        Options of the back-end.

    Raises
    ------
    ValueError
        For an unknown back-end or model, a missing capacity, the online
        back-end with a model that has no online update, a prior mean that is
        not finite or a prior variance that is not positive and finite, or either among the model options.
    """
    check_prior(prior_mean, prior_var)
    check_model_options(model_options)
    spec = backend_spec(
        backend,
        model=model,
        n_features=n_features,
        n_outcomes=get_model(model).n_model_outcomes(n_labels),
        capacity=capacity,
        prior_mean=prior_mean,
        prior_var=prior_var,
        n_arms=n_arms,
        model_options=model_options,
        dtype=dtype,
    )
    base = build_backend(backend, spec, **options)
    model, n_out = spec.model, spec.n_outcomes
    dtype = dtype or jnp.result_type(float)
    if spec.flat is None:  # an online back-end: the exact Gaussian belief of every arm
        prior = prior_belief(n_features, n_out, prior_mean=prior_mean, prior_var=prior_var, n_arms=n_arms, dtype=dtype)
        return _jitted(_per_arm(base, prior, model, n_out, None))
    prior, to_belief = starting_belief(spec.flat, model, n_features, spec.hyperparameters, dtype)
    if model.pooled:
        arms = _joint(base, prior, model, n_out, int(capacity))
    else:
        stacked = jax.tree.map(lambda a: jnp.broadcast_to(a, (n_arms,) + a.shape), prior)
        arms = _per_arm(base, stacked, model, n_out, int(capacity))
    if to_belief is not None:
        shape = (belief_draws, spec.flat.dim) if model.pooled else (n_arms, belief_draws, spec.flat.dim)
        arms = with_latent_draws(arms, to_belief if model.pooled else jax.vmap(to_belief), shape, dtype)
    return _jitted(arms)


def _jitted(arms: ArmBeliefs) -> ArmBeliefs:
    """``arms`` with ``init``, ``update`` and ``beliefs`` under ``jax.jit``.

    Called outside a compiled loop (the runner's initial states, an Agent's
    step, a replay), each is then one compiled program for its shapes, where
    JAX would otherwise dispatch it operation by operation and compile a small
    program for every operation and shape (an SMC back-end's ``init`` alone
    was about 200 of them, 2-4 s in all). Inside a compiled loop they inline.
    """
    return arms._replace(init=jax.jit(arms.init), update=jax.jit(arms.update), beliefs=jax.jit(arms.beliefs))


def starting_belief(flat, model, n_features: int, hyperparameters: dict, dtype):
    """``(prior, to_belief)`` of a batch back-end over ``flat``.

    A model with the ``gaussian_prior`` flag: its exact Gaussian prior over
    theta, and ``None`` (the back-end's belief is the arm's). Any other model:
    the moment-matched prior in the unconstrained space
    (:func:`inference.model_density.moment_prior`), and :func:`param_belief`.
    """
    from inference.model_density import moment_prior

    if model.gaussian_prior:
        n_out = flat.dim // (n_features + 1)
        prior = prior_belief(
            n_features, n_out, prior_mean=hyperparameters["prior_mean"], prior_var=hyperparameters["prior_var"], dtype=dtype
        )
        return prior, None
    return moment_prior(flat, n_features, dtype=dtype), param_belief(flat, model)


def param_belief(flat, model) -> Callable:
    """``(belief over the unconstrained latent, eps) -> belief over each arm's parameter`` (see module docstring)."""

    def convert(belief, eps):
        if is_draws(belief):
            latent = belief.draws
        else:
            latent = belief.mean + eps @ jnp.linalg.cholesky(belief.cov).T
        params = jax.vmap(lambda u: model.arm_params(flat.constrain(u)))(latent)  # (S, P) or (S, K, P)
        if model.pooled:
            params = jnp.swapaxes(params, 0, 1)
        return SampleBelief(params) if model.softmax_layout else LatentBelief(params, model.logits)

    return convert


def _per_arm(base: Backend, prior, model, n_out: int, capacity) -> ArmBeliefs:
    n_arms = jax.tree.leaves(prior)[0].shape[0]

    def init(key):
        return jax.vmap(base.init)(jax.random.split(key, n_arms), prior)

    def update(key, state, arm, context, outcome):
        new, info = base.update(key, jax.tree.map(lambda a: a[arm], state), context, outcome)
        return jax.tree.map(lambda a, b: a.at[arm].set(b), state, new), info

    def beliefs(state):
        return jax.vmap(base.belief)(state)

    return ArmBeliefs(init, update, beliefs, model, n_out, capacity, False)


def _joint(base: Backend, prior: GaussianBelief, model, n_out: int, capacity) -> ArmBeliefs:
    def init(key):
        return base.init(key, prior)

    def update(key, state, arm, context, outcome):
        return base.update(key, state, context, outcome, jnp.asarray(arm, jnp.int32))

    def beliefs(state):
        return base.belief(state)

    return ArmBeliefs(init, update, beliefs, model, n_out, capacity, True)


def with_latent_draws(arms: ArmBeliefs, to_belief: Callable, shape: tuple[int, ...], dtype) -> ArmBeliefs:
    """``arms`` whose state also holds ``eps`` (drawn by ``init``) and whose beliefs are ``to_belief(belief, eps)``."""

    def init(key):
        key_backend, key_eps = jax.random.split(key)
        return LatentDrawsState(arms.init(key_backend), jax.random.normal(key_eps, shape, dtype))

    def update(key, state, arm, context, outcome):
        new, info = arms.update(key, state.backend, arm, context, outcome)
        return state._replace(backend=new), info

    def beliefs(state):
        return to_belief(arms.beliefs(state.backend), state.eps)

    return arms._replace(init=init, update=update, beliefs=beliefs)
