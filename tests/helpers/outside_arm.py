"""An arm model from outside the package, for the registry tests: the softmax arm under a Student-t prior.

Heavier tails than the paper's Gaussian prior, so the posterior is not log-concave; the softmax layout holds, so
the exact logit-space predictive applies to a Gaussian belief over its flat Theta. It is named in a registry
entry as ``"helpers.outside_arm:STUDENT_T_ARM"`` and imported only when a run first uses it.
"""

import numpyro
import numpyro.distributions as dist

from models import ArmModel
from models.layout import augment, flat_logits, flatten_theta


def student_t_arm(contexts, outcomes=None, *, n_outcomes, df=4.0, scale=2.0, mask=None):
    """``Theta ~ StudentT(df, 0, scale)`` i.i.d. over ``(C + 1, F)``; ``o_i ~ Categorical(softmax(x~_i Theta))``."""
    theta = numpyro.sample("theta", dist.StudentT(df, 0.0, scale).expand((contexts.shape[1] + 1, n_outcomes)).to_event(2))
    with numpyro.plate("obs", contexts.shape[0]), numpyro.handlers.mask(mask=True if mask is None else mask):
        numpyro.sample("outcome", dist.Categorical(logits=augment(contexts) @ theta), obs=outcomes)


STUDENT_T_ARM = ArmModel(
    name="student_t_arm",
    program=student_t_arm,
    latent=("theta",),
    arm_params=lambda latents: flatten_theta(latents["theta"]),
    logits=flat_logits,
    hyperparameters={"df": 4.0, "scale": 2.0},
    softmax_layout=True,
    description="the softmax arm under a Student-t prior (a test's model from outside the package)",
)
