"""Adding a back-end is one module and one registry line: a MAP-only back-end, registered here, must find the mode
that laplace-batch finds, and runs in the runner like any other."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import inference.backends as registry
from bandits import make_policy, synthetic_instance
from evaluation import ExperimentConfig, run_experiment
from evaluation.scenarios import get_scenario
from inference.backends import BackendEntry, batch_backends, get_backend
from inference.backends.base import Backend, NoInfo, history_sizes
from inference.belief import SampleBelief
from inference.history import History, append, empty_history


class MapState(NamedTuple):
    history: History
    theta: jax.Array


def map_point(spec, *, num_steps=3000, learning_rate=0.05):
    """A point mass at the MAP of the arm's whole history, found by Adam with a decaying rate (independently of laplace-batch's Newton)."""
    flat, capacity, n_features = history_sizes(spec, "map")

    def init(key, prior):
        del key
        return MapState(empty_history(capacity, n_features, prior.mean.dtype, pooled=flat.pooled), prior.mean)

    def update(key, state, context, outcome, arm=None):
        del key
        history = append(state.history, context, outcome) if arm is None else append(state.history, context, outcome, arm)
        optimizer = optax.adam(optax.exponential_decay(learning_rate, num_steps // 3, 0.1))  # settles to 1e-6
        grad = jax.grad(flat.potential)

        def step(carry, _):
            theta, opt = carry
            updates, opt = optimizer.update(grad(theta, history), opt)
            return (optax.apply_updates(theta, updates), opt), None

        (theta, _), _ = jax.lax.scan(step, (state.theta, optimizer.init(state.theta)), None, length=num_steps)
        return MapState(history, theta), NoInfo()

    def belief(state):
        return SampleBelief(state.theta[None])

    return Backend(init, update, belief)


@pytest.fixture
def with_map_backend(monkeypatch):
    # the one registry line a new back-end needs (here as a callable; a module would be "package.module:map_point")
    monkeypatch.setitem(registry.BACKENDS, "map", BackendEntry("MAP point mass (test)", map_point, history=True))


def test_a_registered_map_backend_finds_the_batch_laplace_mode(with_map_backend):
    assert "map" in batch_backends()
    sizes = dict(n_features=2, n_outcomes=3, capacity=8)
    rng = np.random.default_rng(0)
    contexts, outcomes = rng.normal(size=(6, 2)), rng.integers(0, 3, 6)
    states = {}
    for name in ("map", "laplace-batch"):
        backend = get_backend(name, **sizes)
        from inference.belief import prior_belief

        state = backend.init(jax.random.PRNGKey(1), prior_belief(2, 3))
        for x, o in zip(contexts, outcomes):
            state, _ = jax.jit(backend.update)(jax.random.PRNGKey(0), state, jnp.asarray(x), jnp.asarray(o))
        states[name] = backend.belief(state)
    np.testing.assert_allclose(states["map"].draws[0], states["laplace-batch"].mean, atol=1e-5)


def test_a_registered_backend_runs_in_the_runner(with_map_backend):
    instance = synthetic_instance(1, n_arms=3, n_features=2, n_pixels=20)
    prefs, targets = get_scenario("stationary").schedule(instance, 4)
    config = ExperimentConfig(n_runs=2, n_steps=4, backend="map", backend_options={"num_steps": 200})
    _, res = run_experiment(instance, {"ts": make_policy("ts")}, prefs, targets, config, progress=False)
    assert res["ts"].choice.shape == (2, 4)
