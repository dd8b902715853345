"""Environments, instances, preferences, expected free energy, policies and the Agent."""

from models._lazy import lazy_exports

#: Public name -> the module that defines it (imported on first use: :mod:`models._lazy`).
_EXPORTS = {
    "Agent": "bandits.agent",
    "EFE": "bandits.efe",
    "METHODS": "bandits.efe",
    "expected_free_energy": "bandits.efe",
    "EnvironmentArrays": "bandits.environment",
    "MODES": "bandits.outcome_modes",
    "StepDraw": "bandits.environment",
    "draw_experiment": "bandits.environment",
    "draw_step": "bandits.environment",
    "BanditInstance": "bandits.instance",
    "MINERAL_CLASSES": "bandits.instance",
    "synthetic_instance": "bandits.instance",
    "ActiveInference": "bandits.policies",
    "BayesUCB": "bandits.policies",
    "InformationDirectedSampling": "bandits.policies",
    "Boltzmann": "bandits.policies",
    "DecisionView": "bandits.policies",
    "EpsilonGreedy": "bandits.policies",
    "Oracle": "bandits.policies",
    "POLICIES": "bandits.policies",
    "PolicyInfo": "bandits.policies",
    "ThompsonSampling": "bandits.policies",
    "UCB": "bandits.policies",
    "make_policy": "bandits.policies",
    "parse_policies": "bandits.policies",
    "ScheduledPreference": "bandits.preferences",
    "StationaryPreference": "bandits.preferences",
    "target_preference": "bandits.preferences",
    "validate_preference": "bandits.preferences",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
