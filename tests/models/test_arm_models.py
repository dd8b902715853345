"""Any NumPyro arm model: the contract, conformance of every (model x back-end), the Dirichlet oracle, pooling."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest
from numpyro.distributions import constraints
from numpyro.infer import MCMC, NUTS

from bandits import Agent
from bandits.efe import METHODS, expected_free_energy
from bandits.instance import synthetic_instance
from evaluation.experiment import run_scenario
from inference import get_backend
from inference.arms import arm_beliefs
from inference.belief import LatentBelief, SampleBelief
from inference.outcome_integrals import get_integrals
from inference.predictive import outcome_moments, sample_outcome_probs
from models import (
    DIRICHLET_ARM,
    ArmModel,
    ModelContractError,
    available_models,
    check_model,
    get_model,
    register_model,
    unregister_model,
)
from models.dirichlet_arm import exact_efe
from models.hierarchical_softmax import hierarchical_softmax
from models.layout import augment

pytestmark = pytest.mark.slow  # long runs: make test runs them, make test-fast skips them

BATCH = ("laplace-batch", "nuts", "vi", "smc")
#: The models registered by the package itself (collected before any test registers its own), and those besides the
#: paper's softmax arm, which its own tests cover: a new built-in model is tested here without editing this file.
BUILTIN = available_models()
OTHERS = [name for name in BUILTIN if name != "softmax_arm"]
FAST = {
    "nuts": {"num_warmup": 20, "num_samples": 20, "max_tree_depth": 3},
    "vi": {"num_steps": 20},
    "laplace-batch": {},
    "smc": {"num_particles": 32},
}


# --- the contract ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", BUILTIN)
def test_registered_models_pass_the_contract(name):
    assert name in available_models()
    check_model(get_model(name))


def _good_program(contexts, outcomes=None, *, n_outcomes, scale=1.0, mask=None):
    w = numpyro.sample("w", dist.Normal(0.0, scale).expand((contexts.shape[1] + 1, n_outcomes)).to_event(2))
    with numpyro.plate("obs", contexts.shape[0]), numpyro.handlers.mask(mask=True if mask is None else mask):
        numpyro.sample("outcome", dist.Categorical(logits=augment(contexts) @ w), obs=outcomes)


def _logits(param, context):
    n_aug = context.shape[0] + 1
    return augment(context) @ param.reshape(n_aug, -1)


GOOD = ArmModel("test_good", _good_program, ("w",), lambda latent: latent["w"].ravel(), _logits, {"scale": 1.0})


def test_a_new_model_registers_and_runs():
    model = register_model(GOOD, replace=True)
    try:
        ab = arm_beliefs("laplace-batch", n_arms=2, n_features=2, n_labels=3, capacity=4, model=model)
        state, _ = ab.update(jax.random.PRNGKey(0), ab.init(jax.random.PRNGKey(1)), 1, jnp.array([0.5, -1.0]), jnp.asarray(2))
        assert isinstance(ab.beliefs(state), LatentBelief)
        with pytest.raises(ValueError, match="no hyperparameter prior_scale"):
            arm_beliefs("laplace-batch", n_arms=2, n_features=2, n_labels=3, capacity=4, model=model, model_options={"prior_scale": 2.0})
    finally:  # a later module in this worker sees the registry as a new process does (test_catalog counts it)
        unregister_model(GOOD.name)


@pytest.mark.parametrize("value", ["abc", float("nan"), float("inf"), True, None, [1.0, "x"]])
def test_a_numeric_hyperparameter_must_be_a_finite_number(value):
    """``--model-option pool_scale=abc`` reached the program and failed there ("could not convert string to float")."""
    from models import get_model

    with pytest.raises(ValueError, match=f"hyperparameter pool_scale must be a finite number, got {re.escape(repr(value))}"):
        get_model("hierarchical_softmax").bind(3, 2, pool_scale=value)
    get_model("hierarchical_softmax").bind(3, 2, pool_scale=2)  # an integer is a number


@pytest.mark.parametrize(
    "model, key, value, words",
    [
        ("dirichlet_arm", "concentration", 0.0, "> 0"),
        ("dirichlet_arm", "concentration", -1, "> 0"),
        ("hierarchical_softmax", "pool_scale", -0.5, "> 0"),
    ],
)
def test_a_hyperparameter_outside_its_constraint_is_refused_by_name(model, key, value, words):
    """``--model-option concentration=0`` was NumPyro's "Dirichlet distribution got invalid concentration parameter."
    from inside the traced program, and ``pool_scale=-1`` its "Normal distribution got invalid scale parameter.",
    neither naming the option; now one line names it, before anything is traced."""
    from models import get_model

    with pytest.raises(ValueError, match=f"hyperparameter {key} must be {words}, got {re.escape(repr(value))}"):
        get_model(model).bind(3, 2, **{key: value})
    get_model(model).bind(3, 2, **{key: 0.25})  # inside it


def test_a_constraint_in_words_says_whether_its_bounds_are_included():
    from models.contract import describe_constraint

    assert [describe_constraint(c) for c in (constraints.positive, constraints.nonnegative, constraints.unit_interval)] == [
        "> 0",
        ">= 0",
        "in [0, 1]",
    ]
    assert describe_constraint(constraints.open_interval(0.0, 2.0)) == "in (0, 2)"


def _no_mask(contexts, outcomes=None, *, n_outcomes, scale=1.0, mask=None):
    w = numpyro.sample("w", dist.Normal(0.0, scale).expand((contexts.shape[1] + 1, n_outcomes)).to_event(2))
    with numpyro.plate("obs", contexts.shape[0]):
        numpyro.sample("outcome", dist.Categorical(logits=augment(contexts) @ w), obs=outcomes)


def _extra_site(contexts, outcomes=None, *, n_outcomes, scale=1.0, mask=None):
    numpyro.sample("noise", dist.Normal(0.0, 1.0))
    _good_program(contexts, outcomes, n_outcomes=n_outcomes, scale=scale, mask=mask)


@pytest.mark.parametrize(
    "broken, message",
    [
        (GOOD._replace(latent=("theta",)), "no sample site 'theta'"),
        (GOOD._replace(program=_extra_site), "noise are latent but not listed"),
        (GOOD._replace(logits=lambda p, x: 2.0 * _logits(p, x)), "differs from the 'outcome' site's probabilities"),
        (GOOD._replace(program=_no_mask), "mask False must add zero log-likelihood"),
        (GOOD._replace(arm_params=lambda latent: latent["w"]), "arm_params must return \\(P,\\)"),
        (GOOD._replace(hyperparameters={"width": 1.0}), "does not run as program"),
        (GOOD._replace(logits=lambda p, x: p[:2]), "logits must return"),
        (GOOD._replace(constraints={"width": constraints.positive}), "constraints names 'width'"),
        (GOOD._replace(constraints={"scale": "positive"}), "must be a NumPyro constraint"),
        (GOOD._replace(constraints={"scale": constraints.greater_than(2.0)}), "the default scale=1.0 is not > 2"),
    ],
)
def test_contract_violations_are_named(broken, message):
    with pytest.raises(ModelContractError, match=message):
        register_model(broken._replace(name="test_broken"))
    assert "test_broken" not in available_models()


def test_unknown_model_and_online_laplace_refusal():
    with pytest.raises(ValueError, match="unknown model 'nope'; registered: softmax_arm"):
        get_model("nope")
    with pytest.raises(ValueError, match="has no online update"):
        get_backend("laplace", model="dirichlet_arm")
    with pytest.raises(ValueError, match="has no online update"):
        arm_beliefs("laplace", n_arms=2, n_features=1, n_labels=3, model="logistic_arm")
    with pytest.warns(UserWarning, match="no online update; using back-end 'laplace-batch'"):
        agent = Agent(2, 1, ["a", "b", "c"], model="dirichlet_arm", capacity=4)
    assert agent.backend_name == "laplace-batch"


# --- conformance: every model with every back-end ----------------------------------------------


@pytest.mark.parametrize("backend", BATCH)
@pytest.mark.parametrize("name", OTHERS)
def test_every_model_runs_with_every_batch_backend(name, backend):
    """Updates run; beliefs, EFE, Thompson draws and diagnostics are finite with the stated shapes.

    Two approximations here (a Gaussian rule and Monte Carlo); all five meet the Dirichlet oracle below.
    The softmax arm with every back-end is covered by test_backends.py and test_runner.py.
    """
    n_arms, n_features, n_labels = 3, 2, 3
    ab = arm_beliefs(backend, n_arms=n_arms, n_features=n_features, n_labels=n_labels, capacity=6, model=name, **FAST[backend])
    rng = np.random.default_rng(0)
    update = jax.jit(ab.update)
    state = ab.init(jax.random.PRNGKey(4))
    for i in range(4):
        state, info = update(
            jax.random.PRNGKey(i), state, i % n_arms, jnp.asarray(rng.normal(size=n_features)), jnp.asarray(i % ab.n_outcomes)
        )
    beliefs = ab.beliefs(state)
    model = get_model(name)
    expected_type = SampleBelief if model.softmax_layout else LatentBelief
    assert isinstance(beliefs, expected_type)
    assert all(leaf.shape[0] == n_arms for leaf in jax.tree.leaves(beliefs))
    assert ab.n_outcomes == (2 if name == "logistic_arm" else n_labels)
    contexts = jnp.asarray(rng.normal(size=(n_arms, n_features)))
    preference = jnp.full((ab.n_outcomes,), 1.0 / ab.n_outcomes)
    for method in ("laplace", "mc"):
        efe = expected_free_energy(beliefs, contexts, preference, method=method, key=jax.random.PRNGKey(1))
        assert efe.G.shape == (n_arms,) and bool(jnp.all(jnp.isfinite(efe.G))), (method, efe.G)
        np.testing.assert_allclose(jnp.sum(efe.q, -1), 1.0, atol=1e-9)
    probs = jax.vmap(lambda b, x: sample_outcome_probs(jax.random.PRNGKey(2), b, x, 5))(beliefs, contexts)
    assert probs.shape == (n_arms, 5, ab.n_outcomes) and bool(jnp.all(jnp.isfinite(probs)))
    # every diagnostic is finite
    assert all(np.isfinite(float(v)) for v in info._asdict().values())


@pytest.mark.parametrize("name", OTHERS)
def test_models_run_through_the_runner_and_the_agent(name, tmp_path):
    """A tiny AIF experiment and an Agent that decides, observes, saves and loads exactly."""
    inst = synthetic_instance(0, n_arms=3, n_features=2, n_pixels=40)
    ds = run_scenario(
        "dynamic", policies="aif", n_runs=2, n_steps=3, instance=inst, progress=False, backend="laplace-batch", model=name, efe="mc"
    )
    assert np.all(np.isfinite(ds["cumulative_regret"].values))
    assert np.isfinite(ds["backend_grad_norm"].sel(policy="aif").values).all()
    assert f'"model": "{name}"' in ds.attrs["config"]
    agent = Agent(3, 2, ["a", "b", "c", "d"], policy="aif", preference="c", backend="laplace-batch", model=name, capacity=8)
    x = np.random.default_rng(0).normal(size=(3, 2))
    for i in range(3):
        arm = agent.decide(jax.random.PRNGKey(i), x)
        agent.observe(arm, x[arm], 2)
    path = tmp_path / "agent.nc"
    agent.save(path)
    back = Agent.load(path)
    assert back.model.name == name
    for a, b in zip(jax.tree.leaves(agent.state), jax.tree.leaves(back.state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    if name == "logistic_arm":  # label 2 was the target: the model saw hits
        history = agent.state.backend.history  # a general model: the back-end state beside its eps (inference.arms.LatentDrawsState)
        assert np.asarray(history.outcomes)[np.asarray(history.mask)].tolist() == [1, 1, 1]
    if name == "hierarchical_softmax":  # one joint history of every arm's observations
        assert int(agent.state.backend.history.count) == 3


# --- the Dirichlet oracle ----------------------------------------------------------------------

#: Worst |G - G_exact| / G_exact over the two count vectors below, measured with the back-ends' defaults
#: (F = 3, alpha = 1, preference (0.1, 0.2, 0.7)); budgets about 1.5x with a floor of 0.01 (NUTS: its 100 draws
#: give a Monte Carlo error of 0.03 in the notebook 06 run with another buffer size, so about 2x).
#: laplace-batch: laplace 0.043, mc 0.044, unscented 0.041, probit 0.044, laplace-bridge 0.009
#: nuts:          laplace 0.022, mc 0.027, unscented 0.024, probit 0.065, laplace-bridge 0.089 (max_tree_depth 6;
#:                at the default 5: 0.022, 0.027, 0.022, 0.065, 0.106)
#: vi:            laplace 0.007, mc 0.002, unscented 0.008, probit 0.027, laplace-bridge 0.146
#: smc (256 particles, moved at every update under the particles' covariance; worst over init keys 100, 7, 0, 1):
#:                laplace 0.016, mc 0.019, unscented 0.022, probit 0.052, laplace-bridge 0.113 (the earlier
#:                ESS-triggered smc: 0.009, 0.014, 0.011, 0.045, 0.050 over keys 100 and 7); budgets 1.25x
ORACLE_BUDGET = {
    # laplace-bridge: 0.015 held for the one eps of the old fixed PRNGKey(0) at 512 draws; over init keys
    # 0, 1, 2, 100 it is 0.036-0.047 at 512 draws and 0.003-0.027 at 4096, so the test takes 4096 and 0.03.
    "laplace-batch": {"laplace": 0.065, "mc": 0.066, "unscented": 0.062, "probit": 0.066, "laplace-bridge": 0.03},
    "nuts": {"laplace": 0.06, "mc": 0.06, "unscented": 0.06, "probit": 0.12, "laplace-bridge": 0.15},  # 400 draws: MC noise
    "vi": {"laplace": 0.011, "mc": 0.01, "unscented": 0.012, "probit": 0.04, "laplace-bridge": 0.22},
    "smc": {"laplace": 0.02, "mc": 0.024, "unscented": 0.028, "probit": 0.065, "laplace-bridge": 0.14},
}
#: Worst error of the posterior mean of p, measured 0.022 (laplace-batch), 0.033 (nuts), 0.014 (vi), 0.016 (smc, over
#: the four keys above; 0.013 with the earlier smc).
MEAN_BUDGET = {"laplace-batch": 0.033, "nuts": 0.05, "vi": 0.021, "smc": 0.02}
#: The budgets of smc are for 256 particles (its default is 128, whose Monte Carlo error of the mean of p alone is
#: about 0.012 per component here).
#: nuts takes 400 draws (its default is 100): at 100 the laplace-bridge error is Monte Carlo noise that reaches the
#: budget (0.154 for this test's keys on a Zen 5 CPU, whose XLA code rounds differently and so moves the chains; the
#: machines before passed); at 400 it is 0.043 for this test's keys and 0.002-0.128 over eight init and update keys.
ORACLE_OPTIONS = {"smc": {"num_particles": 256}, "nuts": {"num_samples": 400}}


@pytest.mark.parametrize("backend", BATCH)
def test_dirichlet_oracle_posterior_and_efe(backend):
    """Posterior mean and EFE under every approximation against the closed form Dir(alpha + n)."""
    preference = jnp.array([0.1, 0.2, 0.7])
    ab = arm_beliefs(
        backend, n_arms=1, n_features=1, n_labels=3, capacity=32, model=DIRICHLET_ARM, belief_draws=4096, **ORACLE_OPTIONS.get(backend, {})
    )
    update = jax.jit(ab.update)
    for counts in ([6, 2, 1], [2, 3, 15]):
        outcomes = np.repeat(np.arange(3), counts)
        np.random.default_rng(0).shuffle(outcomes)
        g_exact, q_exact, _ = exact_efe(jnp.array(counts), jnp.log(preference))
        state = ab.init(jax.random.PRNGKey(100))
        for i, o in enumerate(outcomes):
            state, _ = update(jax.random.PRNGKey(i), state, 0, jnp.zeros(1), jnp.asarray(o))
        belief = ab.beliefs(state)
        mean_err = float(jnp.max(jnp.abs(jnp.mean(belief.draws[0], 0) - q_exact)))
        assert mean_err < MEAN_BUDGET[backend], (counts, mean_err)
        for method in METHODS:
            g = expected_free_energy(belief, jnp.zeros((1, 1)), preference, method=method, key=jax.random.PRNGKey(1)).G[0]
            err = float(abs(g - g_exact) / g_exact)
            assert err < ORACLE_BUDGET[backend][method], (counts, method, err)


def test_dirichlet_exact_efe_against_monte_carlo():
    """The closed form itself, against 400k draws of Dir(alpha + n) (MC se about 1e-3)."""
    a = np.array([7.0, 3.0, 2.0])
    p = np.random.default_rng(0).dirichlet(a, size=400_000)
    log_pref = np.log([0.1, 0.2, 0.7])
    q = p.mean(0)
    g_mc = np.sum(q * (np.log(q) - log_pref)) + np.mean(-np.sum(p * np.log(p), 1))
    g, q_exact, _ = exact_efe(jnp.array([6, 2, 1]), jnp.asarray(log_pref))
    np.testing.assert_allclose(q_exact, q, atol=3e-3)
    assert abs(float(g) - g_mc) < 3e-3


# --- pooling -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pooling_case():
    """K = 3 sites, C = 1, F = 2; 30 observations of outcome 1 at site 0 only; the reference is NumPyro's own NUTS."""
    n_arms, n_obs = 3, 30
    xs = np.random.default_rng(0).normal(size=(n_obs, 1))
    mcmc = MCMC(NUTS(hierarchical_softmax), num_warmup=500, num_samples=1000, num_chains=4, chain_method="vectorized", progress_bar=False)
    mcmc.run(
        jax.random.PRNGKey(0), jnp.asarray(xs), jnp.ones(n_obs, jnp.int32), arms=jnp.zeros(n_obs, jnp.int32), n_arms=n_arms, n_outcomes=2
    )
    s = mcmc.get_samples()
    theta_1 = s["mean"] + s["tau"][:, None, None] * s["eta"][:, 1]  # site 1, (S, C + 1, F)
    reference = float(jnp.mean(jax.nn.softmax(theta_1[:, -1], -1)[:, 1]))  # context 0: the bias row
    return xs, reference


#: |q - q_ref| of site 1 measured 0.099 (laplace-batch), 0.068 (nuts, 100 draws, max_tree_depth 6; 0.005 at 5), 0.015 (vi),
#: 0.028 (smc, 256 particles; 0.009 with another init key).
POOL_BUDGET = {"laplace-batch": 0.13, "nuts": 0.1, "vi": 0.03, "smc": 0.045}


@pytest.mark.parametrize("backend", BATCH)
def test_hierarchical_model_pools_sites(pooling_case, backend):
    """Data at site 0 moves site 1's predictive (towards the reference); the unpooled softmax arm's stays at its prior."""
    xs, reference = pooling_case
    mc = get_integrals("mc")
    x0 = jnp.zeros(1)
    moved = {}
    for name in ("softmax_arm", "hierarchical_softmax") if backend == "laplace-batch" else ("hierarchical_softmax",):
        ab = arm_beliefs(backend, n_arms=3, n_features=1, n_labels=2, capacity=30, model=name, **ORACLE_OPTIONS.get(backend, {}))
        update = jax.jit(ab.update)
        state = prior = ab.init(jax.random.PRNGKey(100))
        for i in range(len(xs)):
            state, _ = update(jax.random.PRNGKey(i), state, 0, jnp.asarray(xs[i]), jnp.asarray(1))

        def q(s):
            return float(outcome_moments(mc, jax.random.PRNGKey(0), jax.tree.map(lambda a: a[1], ab.beliefs(s)), x0).q[1])

        moved[name] = (q(prior), q(state))
    if "softmax_arm" in moved:
        before, after = moved["softmax_arm"]
        assert after == pytest.approx(before, abs=1e-12)
    before, after = moved["hierarchical_softmax"]
    assert before == pytest.approx(0.5, abs=0.03) and reference > 0.9
    assert abs(after - reference) < POOL_BUDGET[backend], (after, reference)


def test_latent_belief_efe_checks_its_inputs():
    """A general model's belief: the preference must fit its outcomes; NaN contexts and wrong batches are refused."""
    probs = jnp.asarray(np.random.default_rng(0).dirichlet([2.0, 3.0, 5.0], size=(2, 400)))
    belief = LatentBelief(probs, DIRICHLET_ARM.logits)
    pref = jnp.array([0.2, 0.3, 0.5])
    g = expected_free_energy(belief, jnp.zeros((2, 1)), pref, method="mc")
    exact = np.array([float(exact_efe(jnp.array([1, 2, 4]), jnp.log(pref))[0])] * 2)  # Dir(2, 3, 5) = Dir(1 + n)
    np.testing.assert_allclose(g.G, exact, atol=0.05)
    with pytest.raises(ValueError, match="does not fit a model with 3 outcomes"):
        expected_free_energy(belief, jnp.zeros((2, 1)), jnp.array([0.5, 0.5]))
    with pytest.raises(ValueError, match="NaN"):
        expected_free_energy(belief, jnp.full((2, 1), jnp.nan), pref)
    with pytest.raises(ValueError, match="must have shape"):
        expected_free_energy(belief, jnp.zeros((3, 1)), pref)
