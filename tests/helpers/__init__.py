"""Helpers shared by the tests (imported as ``helpers``; fixtures stay in ``tests/conftest.py``).

A reference D-dimensional Laplace (a SciPy mode and a ``jax.hessian`` covariance) and the objectives it is
applied to, and the paths of the test data.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
from numpyro.infer.util import log_likelihood, potential_energy

from inference import GaussianBelief
from models import unflatten_theta
from models.softmax_arm import softmax_arm

#: The repository root and the test data folder.
ROOT = Path(__file__).resolve().parent.parent.parent
DATA = ROOT / "tests" / "data"
#: The two real AVIRIS-NG crops in DATA.
CROPS = ("ang20150420t182808_corr_v1e_img_4200-4210_70-80", "ang20140912t192359_corr_v1c_img_2580-2590_540-550")


def notebook_cache():
    """``docs/notebook_cache.py`` as a module (the docs folder is not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("notebook_cache", ROOT / "docs" / "notebook_cache.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def dense_laplace(neg_log_post, theta0):
    """Generic reference: mode by SciPy trust-exact (then Newton polish) on a JAX objective, covariance from jax.hessian."""
    grad, hess = jax.jit(jax.grad(neg_log_post)), jax.jit(jax.hessian(neg_log_post))
    res = scipy.optimize.minimize(
        lambda t: float(neg_log_post(jnp.asarray(t))),
        np.asarray(theta0),
        jac=lambda t: np.asarray(grad(jnp.asarray(t))),
        hess=lambda t: np.asarray(hess(jnp.asarray(t))),
        method="trust-exact",
        options={"gtol": 1e-13, "maxiter": 500},
    )
    theta = res.x
    for _ in range(3):  # polish: trust-exact may stop near gtol 1e-7; Newton from there is quadratic
        theta = theta - np.linalg.solve(np.asarray(hess(jnp.asarray(theta))), np.asarray(grad(jnp.asarray(theta))))
    h = np.asarray(hess(jnp.asarray(theta)))
    return theta, np.linalg.inv(h), h, np.asarray(grad(jnp.asarray(theta)))


def gaussian_state_objective(belief: GaussianBelief, context, outcome, n_outcomes):
    """-log [N(theta; mu, Sigma) p(o | theta, x)], the likelihood from the NumPyro program."""
    precision = jnp.linalg.inv(belief.cov)
    ctx, obs = jnp.asarray(context)[None], jnp.asarray([outcome])

    def neg(theta):
        ll = log_likelihood(softmax_arm, {"theta": unflatten_theta(theta, n_outcomes)[None]}, ctx, obs, n_outcomes=n_outcomes)[
            "outcome"
        ].sum()
        d = theta - belief.mean
        return 0.5 * d @ precision @ d - ll

    return neg


def program_objective(contexts, outcomes, n_outcomes, prior_mean=0.5, prior_var=5.0):
    """-log joint of the NumPyro program itself (prior and likelihood), over flattened theta."""

    def neg(theta):
        return potential_energy(
            softmax_arm,
            (jnp.asarray(contexts), jnp.asarray(outcomes)),
            {"n_outcomes": n_outcomes, "prior_mean": prior_mean, "prior_var": prior_var},
            {"theta": unflatten_theta(theta, n_outcomes)},
        )

    return neg
