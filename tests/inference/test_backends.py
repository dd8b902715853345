"""Every back-end against references: the library's Laplace, and a long NUTS run checked by ArviZ.

The problem is small (C = 2, F = 3, D = 9, 25 observations) so that a long
NUTS reference (4 chains x 2000 draws) takes seconds. Errors of the mean are
in units of the reference posterior sd; covariance errors are relative
Frobenius norms; KL is ``KL(N_ref || N_approx)`` between Gaussians.
"""

# NumPyro before ArviZ: importing arviz first leaves a lazy stand-in for numpyro in sys.modules, and the
# submodule attributes set while it loads are lost (numpyro.infer.initialization, which from_numpyro reads).
import re

import numpyro.infer  # noqa: F401

# isort: split
import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.infer import MCMC, NUTS, SVI, Trace_ELBO
from numpyro.infer.autoguide import AutoLaplaceApproximation

from bandits import Agent
from inference import get_backend, laplace_update, prior_belief
from inference.backends.svi import guide_gaussian, prior_params
from inference.belief import SampleBelief
from inference.history import append, empty_history
from inference.model_density import flat_model
from models.softmax_arm import softmax_arm

C, F, N = 2, 3, 25
SIZES = dict(n_features=C, n_outcomes=F, capacity=32)


def _softmax(z):
    e = np.exp(z - z.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    theta = rng.normal(0.0, 1.5, size=(C + 1, F))
    xs = rng.normal(size=(N, C))
    os_ = np.array([rng.choice(F, p=_softmax(np.r_[x, 1] @ theta)) for x in xs])
    return jnp.asarray(xs), jnp.asarray(os_, jnp.int32)


@pytest.fixture(scope="module")
def reference(data):
    """Long NUTS run of the NumPyro program; returns (mean, cov, ArviZ DataTree)."""
    xs, os_ = data
    mcmc = MCMC(NUTS(softmax_arm), num_warmup=1000, num_samples=2000, num_chains=4, chain_method="vectorized", progress_bar=False)
    mcmc.run(jax.random.PRNGKey(0), xs, os_, n_outcomes=F, extra_fields=("diverging",))
    tree = az.from_numpyro(mcmc)
    draws = np.asarray(mcmc.get_samples()["theta"]).reshape(-1, (C + 1) * F)
    return draws.mean(0), np.cov(draws.T), tree, draws


def _errors(mean, cov, ref_mean, ref_cov):
    sd = np.sqrt(np.diag(ref_cov))
    mean_err = np.max(np.abs(np.asarray(mean) - ref_mean) / sd)
    cov_err = np.linalg.norm(np.asarray(cov) - ref_cov) / np.linalg.norm(ref_cov)
    cov = np.asarray(cov)
    inv = np.linalg.inv(cov)
    diff = np.asarray(mean) - ref_mean
    kl = 0.5 * (np.trace(inv @ ref_cov) + diff @ inv @ diff - len(diff) + np.linalg.slogdet(cov)[1] - np.linalg.slogdet(ref_cov)[1])
    return mean_err, cov_err, kl


def _run_backend(name, data, **options):
    xs, os_ = data
    backend = get_backend(name, **SIZES, **options)
    state = backend.init(jax.random.PRNGKey(N), prior_belief(C, F))
    update = jax.jit(backend.update)
    for i in range(N):
        state, info = update(jax.random.PRNGKey(i), state, xs[i], os_[i])
    return backend, state, info


def test_reference_nuts_has_converged(reference):
    """ArviZ: r_hat < 1.01 and bulk ESS > 1000 for every coordinate; no divergence."""
    _, _, tree, _ = reference
    rhat = az.rhat(tree)["theta"].values
    ess = az.ess(tree, method="bulk")["theta"].values
    assert np.max(rhat) < 1.01, np.max(rhat)
    assert np.min(ess) > 1000, np.min(ess)
    assert int(tree["sample_stats"]["diverging"].sum()) == 0


@pytest.mark.slow
def test_batch_laplace_matches_numpyro_autolaplace(data):
    """The batch Laplace equals NumPyro's AutoLaplaceApproximation (the library's answer) on the same data."""
    xs, os_ = data
    backend, state, info = _run_backend("laplace-batch", data)
    guide = AutoLaplaceApproximation(softmax_arm)
    svi = SVI(softmax_arm, guide, __import__("numpyro").optim.Adam(0.05), Trace_ELBO())
    result = svi.run(jax.random.PRNGKey(0), 4000, xs, os_, n_outcomes=F, progress_bar=False)
    posterior = guide.get_posterior(result.params)
    # AutoLaplace's mode comes from Adam; its Hessian is taken at that point, so compare within Adam's precision.
    np.testing.assert_allclose(state.mean, posterior.mean, atol=2e-3)
    np.testing.assert_allclose(state.cov, posterior.covariance_matrix, rtol=2e-2, atol=2e-3)
    assert float(info.grad_norm) < 1e-9


def test_batch_laplace_after_one_observation_is_the_online_laplace(data):
    """With one observation both compute the same Laplace approximation of the same posterior."""
    xs, os_ = data
    backend = get_backend("laplace-batch", **SIZES)
    state, _ = backend.update(None, backend.init(None, prior_belief(C, F)), xs[0], os_[0])
    online = laplace_update(prior_belief(C, F), xs[0], int(os_[0]))
    np.testing.assert_allclose(state.mean, online.mean, atol=1e-9)
    np.testing.assert_allclose(state.cov, online.cov, atol=1e-9)


def test_softmax_hessian_is_the_program_hessian():
    """The logit-space Hessian equals jax.hessian of the NumPyro potential, at the paper's sizes (C = 8, F = 14)."""
    from inference.backends.batch_laplace import newton_map, softmax_hessian

    rng = np.random.default_rng(3)
    c, f, n = 8, 14, 40
    flat = flat_model("softmax_arm", c, f)
    hist = empty_history(64, c)  # 24 padding rows stay masked
    for x, o in zip(rng.normal(size=(n, c)), rng.choice([2, 5, 9], size=n), strict=True):
        hist = append(hist, jnp.asarray(x), jnp.asarray(o))
    theta = jnp.asarray(rng.normal(0.5, 1.0, size=flat.dim))
    expected = jax.hessian(lambda th: flat.potential(th, hist))(theta)
    got = softmax_hessian(flat, hist)(theta)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * float(jnp.max(jnp.abs(expected))))
    # and Newton reaches the same MAP and curvature with either Hessian (the back-end's result within 1e-8)
    start = jnp.full(flat.dim, 0.5)
    auto = newton_map(flat, hist, start, tol=1e-9, max_iter=50)
    fast = newton_map(flat, hist, start, tol=1e-9, max_iter=50, hessian=softmax_hessian(flat, hist))
    np.testing.assert_allclose(fast[0], auto[0], atol=1e-8)
    np.testing.assert_allclose(fast[1] @ fast[1].T, auto[1] @ auto[1].T, atol=1e-8)


#: (back-end, options) -> budgets (mean error in ref sd, relative covariance error, KL, predictive total variation
#: at 50 held-out contexts) against the long NUTS run. Measured with these keys and two other key sets (update keys
#: shifted by 1000 and 2000), worst of the three:
#:   laplace 0.386, 0.045, 1.43, 0.099 and laplace-batch 0.236, 0.039, 0.45, 0.049 (deterministic);
#:   smc (128 particles, contrasts) 0.140, 0.238, 0.273, 0.015; smc raw 0.211, 0.372, 0.563, 0.022;
#:   nuts (400 draws, contrasts) 0.116, 0.166, 0.160, 0.0112; with the Hessian metric 0.131, 0.157, 0.188, 0.0085;
#:   nuts raw 0.208, 0.216, 0.129, 0.0109 (worst of six chains: these three key sets with the whole key, as
#:   now, and with a split one; the mean error ranges 0.06-0.21 over them, so its budget is 1.2 times the worst,
#:   the 0.25 nuts had before the contrasts);
#:   vi (contrasts) 0.060, 0.043, 0.179, 0.018; vi raw 0.101, 0.140, 0.508, 0.026 (scales fitted, the default
#:   before 2026-12-21; now the "fitted scales" variant: 0.048, 0.050, 0.188, 0.018); with the scales held at the
#:   Laplace's (the default since, in the contrasts only): 0.058, 0.053, 0.176, 0.015.
#: Budgets are about 1.3 times those (1.5 for the stochastic nuts and vi). The predictive of a Gaussian belief is
#: read from 4000 of its draws.
RAW = {"contrast": False}
BUDGETS = {
    ("laplace", ""): ({}, (0.5, 0.08, 1.8, 0.13)),
    ("laplace-batch", ""): ({}, (0.3, 0.07, 0.6, 0.065)),
    ("nuts", ""): ({"num_samples": 400}, (0.18, 0.25, 0.24, 0.017)),
    ("nuts", "dense"): ({"num_samples": 400, "dense_metric": True}, (0.2, 0.24, 0.28, 0.013)),
    ("nuts", "raw"): ({"num_samples": 400, **RAW}, (0.25, 0.32, 0.2, 0.016)),
    ("vi", ""): ({}, (0.09, 0.065, 0.27, 0.027)),
    ("vi", "fitted scales"): ({"scale_learning_rate": 0.02}, (0.09, 0.065, 0.27, 0.027)),
    ("vi", "raw"): ({**RAW}, (0.15, 0.21, 0.76, 0.039)),
    ("smc", ""): ({}, (0.18, 0.31, 0.36, 0.02)),
    ("smc", "raw"): ({**RAW}, (0.27, 0.48, 0.73, 0.03)),
}


def _heldout_predictive(draws):
    from evaluation.accuracy import predictive

    heldout = np.random.default_rng(11).normal(size=(50, C))
    return predictive(np.asarray(draws), heldout, F)


@pytest.mark.parametrize("name, variant", sorted(BUDGETS))
def test_backend_posterior_against_long_nuts(name, variant, data, reference, record_property):
    """Each back-end after the 25 updates of the experiment loop, against the reference posterior (raw NUTS)."""
    from evaluation.accuracy import belief_draws

    ref_mean, ref_cov, _, ref_draws = reference
    options, budgets = BUDGETS[name, variant]
    backend, state, _ = _run_backend(name, data, **options)
    belief = backend.belief(state)
    if isinstance(belief, SampleBelief):
        draws = np.asarray(belief.draws)
        mean, cov = draws.mean(0), np.cov(draws.T)
    else:
        mean, cov = belief.mean, belief.cov
        draws = belief_draws(belief, jax.random.PRNGKey(5))[0]
    tv = 0.5 * np.abs(_heldout_predictive(draws) - _heldout_predictive(ref_draws)).sum(-1).mean()
    errors = (*_errors(mean, cov, ref_mean, ref_cov), tv)
    for key, value in zip(("mean_error_sd", "cov_error", "kl", "predictive_tv"), errors, strict=True):
        record_property(key, float(value))
    for value, budget, what in zip(errors, budgets, ("mean error", "cov error", "KL", "predictive TV"), strict=True):
        assert value <= budget, f"{name} {variant}: {what} {value:.4f} > {budget}"


def test_batch_laplace_is_closer_to_nuts_than_the_chained_online_laplace(data, reference):
    """Re-solving from the prior beats chaining one-observation Laplace steps (KL to the reference)."""
    ref_mean, ref_cov, _, _ = reference
    kls = {}
    for name in ("laplace", "laplace-batch"):
        backend, state, _ = _run_backend(name, data)
        belief = backend.belief(state)
        kls[name] = _errors(belief.mean, belief.cov, ref_mean, ref_cov)[2]
    assert kls["laplace-batch"] < 0.5 * kls["laplace"], kls


@pytest.mark.slow
@pytest.mark.parametrize("guide", ["normal", "lowrank"])
def test_other_guides_fit_and_the_mean_field_one_is_narrower(guide, data, reference):
    """AutoNormal and AutoLowRankMultivariateNormal run from the prior; the mean-field variances come out smaller."""
    ref_mean, ref_cov, _, _ = reference
    backend, state, _ = _run_backend("vi", data, guide=guide)
    belief = backend.belief(state)
    mean_err, _, _ = _errors(belief.mean, belief.cov, ref_mean, ref_cov)
    assert mean_err < 0.3, mean_err
    if guide == "normal":
        assert np.median(np.diag(belief.cov) / np.diag(ref_cov)) < 1.0
    else:  # the low-rank factor grew from its 1 % start: the guide learned correlations
        from inference.backends import backend_spec
        from inference.backends.svi import contrast_target
        from inference.coordinates import coordinates

        coords = coordinates(backend_spec("vi", **SIZES), None, "vi")  # the guide is over the contrasts
        start = prior_params(
            jax.random.PRNGKey(N), "lowrank", contrast_target(coords), coords.gaussian_from_flat(prior_belief(C, F)), rank=4
        )
        assert np.linalg.norm(state.params["auto_cov_factor"]) > 5 * np.linalg.norm(start["auto_cov_factor"])


def test_nuts_divergences_are_recorded_not_raised(data):
    """A step size far too large with no adaptation time gives divergences, counted in the diagnostics."""
    xs, os_ = data
    backend = get_backend("nuts", **SIZES, num_warmup=1, num_samples=20, initial_step_size=50.0, max_tree_depth=2)
    state, info = jax.jit(backend.update)(jax.random.PRNGKey(0), backend.init(jax.random.PRNGKey(1), prior_belief(C, F)), xs[0], os_[0])
    assert float(info.divergences) > 0
    assert np.all(np.isfinite(np.asarray(backend.belief(state).draws)))


def test_svi_prior_params_reproduce_the_prior():
    prior = prior_belief(C, F)
    flat = flat_model("softmax_arm", C, F)
    for guide in ("multivariate", "normal", "lowrank"):
        belief = guide_gaussian(guide, flat, prior_params(jax.random.PRNGKey(0), guide, flat, prior, rank=2))
        np.testing.assert_allclose(belief.mean, prior.mean)
        np.testing.assert_allclose(np.diag(belief.cov), np.diag(prior.cov), rtol=1e-12)
        # the low-rank factor starts small but not zero (its gradient vanishes at zero)
        np.testing.assert_allclose(belief.cov, prior.cov, atol=1e-3 * float(prior.cov[0, 0]))


def test_history_buffer_masks_and_stops_at_capacity():
    hist = empty_history(2, C)
    for i in range(3):
        hist = append(hist, jnp.full(C, float(i)), i)
    assert int(hist.count) == 2 and bool(hist.mask.all())
    np.testing.assert_array_equal(hist.outcomes, [0, 1])


def test_bad_backend_input_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown back-end 'hmc'"):
        get_backend("hmc")
    with pytest.raises(ValueError, match="needs n_features, n_outcomes and capacity"):
        get_backend("nuts")
    with pytest.raises(ValueError, match="bad option\\(s\\) step_size for back-end 'vi'; it takes guide, num_steps"):
        get_backend("vi", **SIZES, step_size=0.1)
    with pytest.raises(ValueError, match="unknown guide"):
        get_backend("vi", **SIZES, guide="flow")
    with pytest.raises(ValueError, match="vi: unknown start 'prior'; choose one of laplace, previous"):
        get_backend("vi", **SIZES, start="prior")
    with pytest.raises(ValueError, match="smc: unknown metric 'diagonal'; choose one of hessian, particles"):
        get_backend("smc", **SIZES, metric="diagonal")
    with pytest.raises(ValueError, match="back-end 'nuts': contrast must be true, false or None"):
        get_backend("nuts", **SIZES, contrast="false")
    with pytest.raises(ValueError, match="nuts: dense_metric must be true or false, got 'yes'"):
        get_backend("nuts", **SIZES, dense_metric="yes")
    with pytest.raises(ValueError, match="bad option\\(s\\) num_samples for back-end 'laplace'; it takes none"):
        get_backend("laplace", num_samples=3)
    with pytest.raises(ValueError, match="model 'dirichlet_arm' has no online update"):
        get_backend("laplace", model="dirichlet_arm")


@pytest.mark.parametrize(
    "backend, options, message",
    [  # each was accepted: True became one particle, 2.5 a length, tol <= 0 a Newton loop that never stops early
        ("smc", {"num_particles": True}, "smc: num_particles, num_moves and num_leapfrog must be positive integers, got True"),
        ("smc", {"num_leapfrog": 2.0}, "must be positive integers, got 128, 1, 2.0"),
        ("vi", {"num_steps": 2.5}, "vi: num_steps, num_particles and rank must be positive integers, got 2.5"),
        ("vi", {"learning_rate": float("inf")}, "vi: learning_rate must be positive and finite, got inf"),
        ("vi", {"learning_rate": -0.1}, "vi: learning_rate must be positive and finite"),
        ("nuts", {"num_samples": -1}, "nuts: num_warmup, num_samples and max_tree_depth must be positive integers, got 50, -1, 5"),
        ("nuts", {"max_tree_depth": 5.0}, "must be positive integers, got 50, 100, 5.0"),
        ("laplace-batch", {"tol": -1.0}, "laplace-batch: tol must be positive and finite, got -1.0"),
        ("laplace-batch", {"max_iter": 0}, "laplace-batch: max_iter must be a positive integer, got 0"),
    ],
)
def test_counts_and_rates_of_the_batch_back_ends_are_checked_by_name(backend, options, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        get_backend(backend, **SIZES, **options)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["laplace-batch", "nuts", "vi", "smc"])
def test_agent_with_a_batch_backend_decides_saves_and_loads(backend, tmp_path, data):
    xs, os_ = data
    options = {"nuts": {"num_warmup": 10, "num_samples": 20}, "vi": {"num_steps": 20}, "smc": {"num_particles": 32}}.get(backend, {})
    agent = Agent(2, C, ["a", "b", "c"], policy="aif", preference="b", backend=backend, capacity=3, backend_options=options)
    contexts = np.stack([np.asarray(xs[0]), np.asarray(xs[1])])
    for i in range(3):
        arm = agent.decide(jax.random.PRNGKey(i), contexts)
        assert 0 <= arm < 2 and np.all(np.isfinite(np.asarray(agent.last_info.efe)))
        agent.observe(0, contexts[0], int(os_[i]), key=jax.random.PRNGKey(10 + i))
    with pytest.raises(ValueError, match="capacity"):
        agent.observe(0, contexts[0], 1)
    agent.save(tmp_path / "agent.nc")
    back = Agent.load(tmp_path / "agent.nc")
    for a, b in zip(jax.tree.leaves(agent.state), jax.tree.leaves(back.state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert back.backend_name == backend and back.capacity == 3


def test_vi_with_its_scales_held_keeps_the_laplace_covariance_and_fits_the_mean(data, reference):
    """``scale_learning_rate=0``: the covariance stays the Laplace's of the same posterior (equal to laplace-batch's, an
    independent code path, to 1e-6), while the mean moves from the mode towards the posterior mean (long NUTS)."""
    ref_mean, ref_cov, _, _ = reference
    _, lap_state, _ = _run_backend("laplace-batch", data)
    vi, vi_state, _ = _run_backend("vi", data, scale_learning_rate=0.0, num_steps=200)
    lap = get_backend("laplace-batch", **SIZES).belief(lap_state)
    fit = vi.belief(vi_state)
    np.testing.assert_allclose(fit.cov, lap.cov, rtol=1e-6, atol=1e-9)
    sd = np.sqrt(np.diag(ref_cov))
    lap_error = np.abs(np.asarray(lap.mean) - ref_mean) / sd
    fit_error = np.abs(np.asarray(fit.mean) - ref_mean) / sd
    assert fit_error.mean() < lap_error.mean(), (fit_error.mean(), lap_error.mean())
    with pytest.raises(ValueError, match="vi: scale_learning_rate must be >= 0"):
        get_backend("vi", **SIZES, scale_learning_rate=-0.1)
