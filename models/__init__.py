"""Arm models as NumPyro programs, the contract they follow, and their registry.

``import models`` loads no JAX or NumPyro: every public name is imported from its
module on first use (:mod:`models._lazy`), and the registry (:data:`MODELS`) is
data, so naming and listing models costs nothing. Each NumPyro program lives in
the module of its name (``from models.softmax_arm import softmax_arm``, or
``SOFTMAX_ARM.program``): ``models.softmax_arm`` is that module.
"""

from models._lazy import lazy_exports

#: Public name -> the module that defines it (imported on first use: :mod:`models._lazy`).
_EXPORTS = {
    "ArmModel": "models.contract",
    "ModelContractError": "models.contract",
    "check_model": "models.contract",
    "code_label_counts": "models.contract",
    "code_outcome": "models.contract",
    "code_preference": "models.contract",
    "DIRICHLET_ARM": "models.dirichlet_arm",
    "HIERARCHICAL_SOFTMAX": "models.hierarchical_softmax",
    "augment": "models.layout",
    "flat_logits": "models.layout",
    "flatten_theta": "models.layout",
    "logits": "models.layout",
    "n_params": "models.layout",
    "sizes_from_dim": "models.layout",
    "unflatten_theta": "models.layout",
    "LOGISTIC_ARM": "models.logistic_arm",
    "PRECISIONS": "models.precision",
    "check_precision": "models.precision",
    "computing_in": "models.precision",
    "with_precision": "models.precision",
    "MODELS": "models.registry",
    "ModelEntry": "models.registry",
    "available_models": "models.registry",
    "check_model_name": "models.registry",
    "check_model_options": "models.registry",
    "get_model": "models.registry",
    "register_model": "models.registry",
    "register_model_entry": "models.registry",
    "unregister_model": "models.registry",
    "SOFTMAX_ARM": "models.softmax_arm",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
