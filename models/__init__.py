"""Arm models as NumPyro programs, and the parameter layout they share."""

from models import _config  # noqa: F401  (float64 by default)
from models.layout import augment, flatten_theta, logits, n_params, sizes_from_dim, unflatten_theta
from models.softmax_arm import softmax_arm

__all__ = [
    "augment",
    "flatten_theta",
    "logits",
    "n_params",
    "sizes_from_dim",
    "softmax_arm",
    "unflatten_theta",
]
