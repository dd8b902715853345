"""The back-end contract, checked for every entry of the registry (``inference.backends.BACKENDS``).

Each back-end is built with its entry's ``smoke_options`` on the paper's softmax arm (K = 2, C = 2, F = 3):
``init(key, prior)`` and ``update(key, state, context, outcome) -> (state,
info)`` jit and vmap over runs, an update keeps the state's structure, shapes and dtypes, ``info`` is a NamedTuple
of scalars, and the belief of every arm is one that every registered policy reads (each selects a valid arm
with finite probabilities where it has them). A new entry is tested here without editing this file.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits.policies import POLICIES, decision_view, make_policy
from bandits.policies.base import has_action_probs
from inference.arms import arm_beliefs
from inference.backends import BACKENDS, batch_backends, factory_options, get_backend
from inference.backends.base import with_history
from inference.belief import prior_belief
from inference.history import History, append
from models import get_model

K, C, F, RUNS = 2, 2, 3, 3


@pytest.fixture(scope="module", params=list(BACKENDS))
def built(request):
    name = request.param
    entry = BACKENDS[name]
    arms = arm_beliefs(name, n_arms=K, n_features=C, n_labels=F, capacity=None if not entry.history else 8, **entry.smoke_options)
    keys = jax.random.split(jax.random.PRNGKey(0), RUNS)
    states = jax.jit(jax.vmap(arms.init))(keys)
    rng = np.random.default_rng(0)
    contexts = jnp.asarray(rng.normal(size=(RUNS, C)))
    update = jax.jit(jax.vmap(arms.update, in_axes=(0, 0, None, 0, None)))
    after, info = update(keys, states, jnp.asarray(1), contexts, jnp.asarray(2))
    return name, arms, states, after, info


def test_init_and_update_jit_and_vmap_and_keep_the_state_structure(built):
    name, arms, states, after, info = built
    assert jax.tree.structure(states) == jax.tree.structure(after), name
    for a, b in zip(jax.tree.leaves(states), jax.tree.leaves(after)):
        assert a.shape == b.shape and a.dtype == b.dtype, name
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(after) if jnp.issubdtype(x.dtype, jnp.floating))
    assert hasattr(info, "_fields") and all(np.shape(v) == (RUNS,) for v in info), (name, info)


def test_the_update_changes_only_the_chosen_arm(built):
    name, arms, states, after, _ = built
    if arms.pooled:
        pytest.skip("a pooled model's joint state has no per-arm part")
    for a, b in zip(jax.tree.leaves(states), jax.tree.leaves(after)):
        np.testing.assert_array_equal(np.asarray(a)[:, 0], np.asarray(b)[:, 0], err_msg=name)


@pytest.mark.parametrize("policy_name", [p for p in POLICIES if not POLICIES[p].uses_truth])
def test_every_policy_reads_the_belief(built, policy_name):
    name, arms, _, after, _ = built
    policy = make_policy(policy_name)
    state = jax.tree.map(lambda a: a[0], after)
    view = decision_view(
        get_model("softmax_arm"),
        contexts=jnp.asarray(np.random.default_rng(1).normal(size=(K, C))),
        belief=arms.beliefs(state),
        preference=jnp.asarray([0.1, 0.1, 0.8]),
        target=jnp.asarray(2),
        counts=jnp.asarray([0, 1]),
        reward_sums=jnp.zeros(K),
        label_counts=jnp.asarray([[0, 0, 0], [0, 0, 1]]),
        step=jnp.asarray(1),
        horizon=jnp.asarray(10),
    )
    arm, info = jax.jit(policy.select)(jax.random.PRNGKey(2), view)
    assert 0 <= int(arm) < K, (name, policy_name)
    if has_action_probs(policy):
        probs = np.asarray(info.action_probs)
        assert np.all(np.isfinite(probs)) and abs(probs.sum() - 1) < 1e-9, (name, policy_name, probs)


@pytest.mark.parametrize("name", list(BACKENDS))
def test_every_entry_declares_its_factorys_options(name):
    """The options the CLI's help lists are the factory's keyword options, and its smoke options are among them."""
    entry = BACKENDS[name]
    assert entry.options == factory_options(name)
    assert set(entry.smoke_options) <= set(entry.options), name
    assert entry.description and "\n" not in entry.description


@pytest.mark.parametrize("name", batch_backends())
def test_a_history_backend_keeps_its_rows_in_its_states_history_field(name):
    """The contract's history clause (inference.backends.base): the rows sit in ``state.history``, ``with_history``
    puts stored rows there, and the next update appends to them; for laplace-batch (a function of the whole history)
    one update on two stored rows gives the belief of three sequential updates."""
    backend = get_backend(name, n_features=C, n_outcomes=F, capacity=8, **BACKENDS[name].smoke_options)
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    assert isinstance(state.history, History), name
    rng = np.random.default_rng(1)
    rows = [(jnp.asarray(rng.normal(size=C)), jnp.asarray(o)) for o in (2, 0, 1)]
    update = jax.jit(backend.update)
    stored = append(append(state.history, *rows[0]), *rows[1])
    after, _ = update(jax.random.PRNGKey(1), with_history(state, stored), *rows[2])
    assert int(after.history.count) == 3 and np.asarray(after.history.outcomes)[:3].tolist() == [2, 0, 1], name
    if name == "laplace-batch":
        sequential = state
        for i, row in enumerate(rows):
            sequential, _ = update(jax.random.PRNGKey(i), sequential, *row)
        np.testing.assert_allclose(backend.belief(after).mean, backend.belief(sequential).mean, atol=1e-6)
        np.testing.assert_allclose(backend.belief(after).cov, backend.belief(sequential).cov, atol=1e-6)


def test_with_history_refuses_a_state_that_keeps_none():
    backend = get_backend("laplace", n_features=C, n_outcomes=F)
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    with pytest.raises(ValueError, match="'history' field; a GaussianBelief has none"):
        with_history(state, None)


def test_every_entry_has_a_colour_of_its_own():
    from matplotlib.colors import is_color_like

    from evaluation.efe_plots import backend_color

    colors = [backend_color(name) for name in BACKENDS]
    assert all(is_color_like(c) for c in colors) and len(set(colors)) == len(colors)
    assert backend_color("not-registered") is None
