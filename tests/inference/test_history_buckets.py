"""History buckets of the batch back-ends and the batch Newton's convergence.

The runner grows each batch back-end's history buffer in buckets instead of
conditioning every update on ``n_steps`` rows. The reference for every check
here is the same computation on one fixed buffer: padding rows are masked, so
beliefs, EFE and choices must not change.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits import make_policy, synthetic_instance
from evaluation import ExperimentConfig, run_experiment, run_scenario
from evaluation.runner import chunk_length
from evaluation.scenarios import get_scenario
from inference.backends.batch_laplace import newton_map
from inference.belief import prior_belief
from inference.history import append, bucket_capacity, empty_history, history_length, resize_histories
from inference.model_density import flat_model

pytestmark = pytest.mark.slow  # long runs: make test runs them, make test-fast skips them


@pytest.fixture(scope="module")
def small():
    return synthetic_instance(5, n_arms=3, n_features=2, n_pixels=40)


def test_bucket_capacity_doubles_from_the_smallest_and_stops_at_the_capacity():
    assert [bucket_capacity(n, smallest=4, largest=24) for n in (0, 1, 4, 5, 8, 9, 17, 24)] == [4, 4, 4, 8, 8, 16, 24, 24]
    assert bucket_capacity(3, smallest=16, largest=150) == 16
    assert bucket_capacity(100, smallest=16, largest=150) == 128
    with pytest.raises(ValueError, match="must be positive"):
        bucket_capacity(3, smallest=0, largest=10)
    with pytest.raises(ValueError, match="do not fit"):
        bucket_capacity(11, smallest=4, largest=10)


def test_resized_history_has_the_same_potential_and_rows():
    """Padding adds masked rows only: the program's potential is unchanged to round-off, on stacked buffers too."""
    flat = flat_model("softmax_arm", 2, 3, prior_mean=0.5, prior_var=5.0)
    rng = np.random.default_rng(0)
    hist = empty_history(5, 2)
    for i in range(4):
        hist = append(hist, jnp.asarray(rng.normal(size=2)), jnp.asarray(i % 3))
    theta = jnp.asarray(rng.normal(size=flat.dim))
    for size in (4, 32):
        other = resize_histories(hist, size)
        assert history_length(other) == size and int(other.count) == 4
        np.testing.assert_allclose(flat.potential(theta, other), flat.potential(theta, hist), rtol=1e-14)
    stacked = jax.tree.map(lambda a: jnp.stack([a, a]), {"h": hist, "other": jnp.zeros(3)})
    grown = resize_histories(stacked, 9)
    assert grown["h"].contexts.shape == (2, 9, 2) and grown["h"].mask.shape == (2, 9)
    assert grown["other"].shape == (2, 3)
    assert history_length({"no": jnp.zeros(2)}) is None


def _buckets_from_choices(choice, n_arms: int, length: int, smallest: int, capacity: int) -> set:
    """The history lengths the runner must use, recomputed from the choices (counts at each chunk start)."""
    n_runs, n_steps = choice.shape
    sizes = set()
    for start in range(0, n_steps, length):
        counts = np.stack([(choice[:, :start] == k).sum(axis=1) for k in range(n_arms)], axis=1)
        sizes.add(bucket_capacity(min(int(counts.max()) + length, capacity), smallest=smallest, largest=capacity))
    return sizes


def test_buckets_give_the_same_choices_and_efe_as_one_fixed_buffer(small):
    """laplace-batch with buckets of 4, 8, 16, 24 rows against one buffer of 24 rows, on the same draws."""
    common = dict(policies="aif,ts", n_runs=3, n_steps=24, instance=small, progress=False, seed=2, backend="laplace-batch")
    fixed = run_scenario("dynamic", backend_options={"bucket": 24}, **common)
    grown = run_scenario("dynamic", backend_options={"bucket": 4}, **common)
    np.testing.assert_array_equal(grown["choice"].values, fixed["choice"].values)
    np.testing.assert_allclose(grown["efe"].sel(policy="aif").values, fixed["efe"].sel(policy="aif").values, rtol=0, atol=1e-8)
    sizes = _buckets_from_choices(grown["choice"].sel(policy="aif").values, 3, chunk_length(24), 4, 24)
    assert len(sizes) >= 3, sizes  # the test exercises several buckets


def test_one_compilation_per_bucket(small):
    """The decision loop is traced once per history length, and the lengths follow the counts."""
    traces = []

    class CountingTS(type(make_policy("ts"))):
        def select(self, key, view):
            traces.append(1)
            return super().select(key, view)

    prefs, targets = get_scenario("stationary").schedule(small, 24)
    config = ExperimentConfig(n_runs=2, n_steps=24, backend="laplace-batch", backend_options={"bucket": 4})
    _, res = run_experiment(small, {"ts": CountingTS()}, prefs, targets, config, progress=False)
    expected = _buckets_from_choices(res["ts"].choice, 3, chunk_length(24), 4, 24)
    assert len(traces) == len(expected) >= 2


def test_infeasible_history_options_are_errors_before_any_work():
    with pytest.raises(ValueError, match="capacity 10 is below the 20 steps"):
        ExperimentConfig(n_steps=20, backend="nuts", backend_options={"capacity": 10})
    for bad in (0, -4, 2.5, "8", True):
        with pytest.raises(ValueError, match="bucket must be a positive integer"):
            ExperimentConfig(n_steps=20, backend="vi", backend_options={"bucket": bad})
    with pytest.raises(ValueError, match="keeps no history"):
        ExperimentConfig(n_steps=20, backend="laplace", backend_options={"bucket": 8})
    config = ExperimentConfig(n_steps=20, backend="nuts", backend_options={"capacity": 40, "bucket": 8})
    assert config.history_options() == (40, 8)
    assert ExperimentConfig(n_steps=20, backend="laplace-batch").history_options() == (20, 16)


def test_batch_newton_never_crawls_near_the_minimum():
    """Forty sequential updates of one arm: Newton needs at most 8 iterations each.

    Before the round-off rule (take the full step when the predicted decrease
    is below round-off) some updates took 28-43 iterations of 2^-11 steps, and
    every vmapped run waited for them. The MAP is checked by its gradient.
    """
    instance = synthetic_instance(0)
    n_features, n_out = instance.n_features, instance.n_outcomes
    flat = flat_model("softmax_arm", n_features, n_out, prior_mean=0.5, prior_var=5.0)
    solve = jax.jit(lambda h, start: newton_map(flat, h, start, tol=1e-9, max_iter=50))
    hist, mean = empty_history(64, n_features), prior_belief(n_features, n_out).mean
    iterations = []
    for i in range(40):
        hist = append(hist, jnp.asarray(instance.contexts[3, i]), jnp.asarray(instance.labels[3, i]))
        mean, _, grad_norm, n_iter = solve(hist, mean)
        assert float(grad_norm) < 1e-9
        iterations.append(int(n_iter))
    assert max(iterations) <= 8, iterations


def test_agent_grows_its_buffer_and_keeps_the_fixed_buffer_beliefs(tmp_path):
    """An Agent with laplace-batch and buckets of 4 rows against one with a fixed 32-row buffer: same beliefs, saved and loaded."""
    from bandits import Agent

    instance = synthetic_instance(5, n_arms=3, n_features=2, n_pixels=40)
    labels = list(instance.label_names)
    grown = Agent(3, 2, labels, policy="ts", backend="laplace-batch", capacity=32, bucket=4)
    fixed = Agent(3, 2, labels, policy="ts", backend="laplace-batch", capacity=32, bucket=32)
    assert history_length(grown.state) == 4 and history_length(fixed.state) == 32
    for i in range(11):
        arm = i % 2  # arm 0 gets 6 rows, arm 1 gets 5
        for agent in (grown, fixed):
            agent.observe(arm, instance.contexts[arm, i], int(instance.labels[arm, i]))
    assert history_length(grown.state) == 8
    np.testing.assert_allclose(grown.belief.mean, fixed.belief.mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(grown.belief.cov, fixed.belief.cov, rtol=0, atol=1e-10)
    grown.save(tmp_path / "grown.nc")
    back = Agent.load(tmp_path / "grown.nc")
    assert back.bucket == 4 and history_length(back.state) == 8
    for agent in (back, fixed):
        for j in range(3):
            agent.observe(0, instance.contexts[0, 20 + j], int(instance.labels[0, 20 + j]))
    assert history_length(back.state) == 16
    np.testing.assert_allclose(back.belief.mean, fixed.belief.mean, rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match="bucket must be a positive integer"):
        Agent(3, 2, labels, policy="ts", backend="laplace-batch", bucket=0)
