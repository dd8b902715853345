"""Arm models as NumPyro programs, the contract they follow, and their registry."""

from models.contract import ArmModel, ModelContractError, check_model, code_label_counts, code_outcome, code_preference
from models.dirichlet_arm import DIRICHLET_ARM, dirichlet_arm
from models.hierarchical_softmax import HIERARCHICAL_SOFTMAX, hierarchical_softmax
from models.layout import augment, flat_logits, flatten_theta, logits, n_params, sizes_from_dim, unflatten_theta
from models.logistic_arm import LOGISTIC_ARM, logistic_arm
from models.precision import PRECISIONS, check_precision, computing_in, with_precision
from models.registry import MODELS, available_models, get_model, register_model
from models.softmax_arm import SOFTMAX_ARM, softmax_arm

for _model in (SOFTMAX_ARM, LOGISTIC_ARM, DIRICHLET_ARM, HIERARCHICAL_SOFTMAX):
    register_model(_model, check=False)  # checked on first use (models.registry)

__all__ = [
    "ArmModel",
    "DIRICHLET_ARM",
    "HIERARCHICAL_SOFTMAX",
    "LOGISTIC_ARM",
    "MODELS",
    "ModelContractError",
    "PRECISIONS",
    "SOFTMAX_ARM",
    "augment",
    "available_models",
    "check_model",
    "check_precision",
    "computing_in",
    "code_outcome",
    "code_label_counts",
    "code_preference",
    "dirichlet_arm",
    "flat_logits",
    "flatten_theta",
    "get_model",
    "hierarchical_softmax",
    "logistic_arm",
    "logits",
    "n_params",
    "register_model",
    "sizes_from_dim",
    "softmax_arm",
    "unflatten_theta",
    "with_precision",
]
