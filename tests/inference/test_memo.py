"""Objects of pure functions made once per set of arguments (inference.memo), and what JAX then reuses.

JAX reuses a trace or a compilation only for the very same function object, so
these tests check identity where the framework promises it, a new object where
an argument or a registry entry changed, and that a second Agent of the same
sizes compiles nothing and decides as one made after JAX's caches were cleared.
"""

import logging
from collections import OrderedDict

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from inference.arms import arm_beliefs
from inference.memo import Same, remember
from inference.outcome_integrals import get_integrals


def test_equal_arguments_give_the_same_arm_beliefs_and_other_arguments_new_ones():
    sizes = dict(n_arms=3, n_features=2, n_labels=4)
    first = arm_beliefs("laplace", **sizes)
    assert arm_beliefs("laplace", **sizes) is first
    assert arm_beliefs("laplace", **sizes, prior_var=2.0) is not first
    assert arm_beliefs("laplace-batch", **sizes, capacity=8) is not first
    options = arm_beliefs("vi", **sizes, capacity=8, num_steps=3)
    assert arm_beliefs("vi", **sizes, capacity=8, num_steps=3) is options
    assert arm_beliefs("vi", **sizes, capacity=8, num_steps=4) is not options
    with pytest.raises(ValueError):  # a bad argument is still refused, and nothing is remembered for it
        arm_beliefs("laplace", **sizes, prior_var=-1.0)


def test_a_model_registered_anew_under_its_name_builds_new_beliefs():
    from models import get_model, register_model

    softmax = get_model("softmax_arm")
    sizes = dict(n_arms=2, n_features=2, n_labels=3, capacity=4)
    first = arm_beliefs("laplace-batch", model="softmax_arm", **sizes)
    try:
        register_model(softmax._replace(description=softmax.description + " (again)"), replace=True)
        again = arm_beliefs("laplace-batch", model="softmax_arm", **sizes)
        assert again is not first and again.model is get_model("softmax_arm")
    finally:
        register_model(softmax, replace=True)
    assert arm_beliefs("laplace-batch", model="softmax_arm", **sizes) is first  # the original entry again


def test_remember_keeps_the_most_recent_and_never_stores_an_unhashable_key():
    store, built = OrderedDict(), []

    def build(value):
        built.append(value)
        return [value]

    a = remember(store, 2, "a", lambda: build("a"))
    assert remember(store, 2, "a", lambda: build("a")) is a and built == ["a"]
    remember(store, 2, "b", lambda: build("b"))
    remember(store, 2, "a", lambda: build("a"))  # "a" is now the most recent
    remember(store, 2, "c", lambda: build("c"))
    assert list(store) == ["a", "c"]  # "b", the least recently used, was dropped
    remember(store, 2, ["unhashable"], lambda: build("x"))
    remember(store, 2, ["unhashable"], lambda: build("x"))
    assert built.count("x") == 2 and len(store) == 2
    one, other = object(), object()
    assert Same(one) == Same(one) and Same(one) != Same(other) and hash(Same(one)) == id(one)


def test_integrals_of_one_name_and_options_are_one_object():
    assert get_integrals("mc", n_samples=64) is get_integrals("mc", n_samples=64)
    assert get_integrals("mc", n_samples=32) is not get_integrals("mc", n_samples=64)
    assert get_integrals("laplace") is get_integrals("laplace")


def _agent_choice(seed: int):
    from bandits import Agent

    agent = Agent(n_arms=3, n_features=2, label_names=["a", "b", "c", "d"], policy="aif", seed=seed)
    contexts = jnp.asarray([[0.2, -0.4], [1.0, 0.3], [-0.7, 0.9]])
    arm = agent.decide(jax.random.PRNGKey(seed), contexts)
    agent.observe(arm, contexts[arm], 2)
    return arm, agent.last_info, np.asarray(agent.belief.mean)


def test_a_second_agent_of_the_same_sizes_compiles_nothing_and_decides_as_a_fresh_one(caplog):
    _agent_choice(0)
    with jax.log_compiles(True), caplog.at_level(logging.WARNING, logger="jax"):
        caplog.clear()
        arm, info, mean = _agent_choice(1)
    messages = [r.getMessage() for r in caplog.records]
    compiled = [m for m in messages if "ompil" in m and ("select" in m or "update" in m)]
    assert not compiled, compiled
    jax.clear_caches()
    fresh_arm, fresh_info, fresh_mean = _agent_choice(1)
    assert arm == fresh_arm
    np.testing.assert_allclose(np.asarray(info.efe), np.asarray(fresh_info.efe), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mean, fresh_mean, rtol=1e-12, atol=1e-12)


def test_a_miss_trims_every_store_when_memory_mappings_run_short(monkeypatch):
    """With the map limit set below what the process holds, a miss first drops the older half of every store."""
    import inference.memo as memo

    first, second = OrderedDict(), OrderedDict()
    for i in range(4):
        remember(first, 10, ("a", i), lambda i=i: i)
    remember(second, 10, "b", lambda: "b")
    used = memo.maps_in_use()
    assert used is not None and memo.map_limit() is not None  # Linux, where the limit exists
    monkeypatch.setattr(memo, "map_limit", lambda: 10 * used)  # plenty: nothing dropped
    remember(first, 10, ("a", 4), lambda: 4)
    assert len(first) == 5 and len(second) == 1
    monkeypatch.setattr(memo, "map_limit", lambda: used // 4)  # short
    assert remember(first, 10, ("a", 5), lambda: 5) == 5
    assert list(first) == [("a", 3), ("a", 4), ("a", 5)] and len(second) == 0  # the older 3 of 5, and 1 of 1, dropped


def test_the_trim_gives_compiled_programs_memory_mappings_back(monkeypatch):
    """The premise of the trim, measured: executables held by a store and by JAX's caches free their mappings with it."""
    import inference.memo as memo

    def program(x):
        for k in range(40):  # many small kernels
            x = jnp.sin(x + k) * jnp.cos(x - k)
        return x

    store = OrderedDict()
    before = memo.maps_in_use()
    for n in range(12):
        remember(store, 64, n, lambda n=n: jax.jit(program).lower(jnp.ones(3 + n)).compile())
    held = memo.maps_in_use()
    monkeypatch.setattr(memo, "map_limit", lambda: held)  # more than half of it in use
    assert memo.trim_if_maps_run_short() and len(store) == 6
    store.clear()
    memo.trim_if_maps_run_short()  # nothing left of ours: JAX's caches go again
    after = memo.maps_in_use()
    assert held - before > 24, (before, held)
    assert after < before + (held - before) // 2, (before, held, after)


def test_the_mappings_are_counted_only_when_they_could_have_passed_the_share(monkeypatch):
    """Each call may add :data:`MAPS_PER_CALL` mappings: with 10,000 of a 100,000 limit in use and a 50 % share,
    the 21st call after a count is the first that could be past 50,000 (10,000 + 21 x 2,000 = 52,000), so calls
    1-20 count nothing; a caller with a lower limit in view counts at once, and a trim makes the next call count."""
    import inference.memo as memo

    counts = []

    def count():
        counts.append(1)
        return 10_000

    monkeypatch.setattr(memo, "maps_in_use", count)
    monkeypatch.setattr(memo, "map_limit", lambda: 100_000)
    monkeypatch.setattr(memo, "_LAST_COUNT", {"used": None, "calls": 0})
    assert memo.MAPS_PER_CALL == 2000
    assert not memo.trim_if_maps_run_short(0.5) and len(counts) == 1  # nothing counted yet: the first call counts
    for _ in range(20):
        assert not memo.trim_if_maps_run_short(0.5)
    assert len(counts) == 1
    assert not memo.trim_if_maps_run_short(0.5) and len(counts) == 2
    assert not memo.trim_if_maps_run_short(0.6) and len(counts) == 2  # a higher share: its own, later bound
    monkeypatch.setattr(memo, "map_limit", lambda: 15_000)
    assert memo.trim_if_maps_run_short(0.5) and len(counts) == 3  # 10,000 + 2 x 2,000 > 7,500: counted, trimmed
    assert not memo.trim_if_maps_run_short(0.9) and len(counts) == 4  # after a trim the next call counts
