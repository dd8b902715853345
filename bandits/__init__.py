"""Environments, instances, preferences, expected free energy, policies and the Agent."""

from bandits.agent import Agent
from bandits.efe import EFE, METHODS, expected_free_energy
from bandits.environment import MODES, EnvironmentArrays, StepDraw, draw_experiment, draw_step
from bandits.instance import MINERAL_CLASSES, BanditInstance, synthetic_instance
from bandits.policies import (
    POLICIES,
    UCB,
    ActiveInference,
    Boltzmann,
    DecisionView,
    EpsilonGreedy,
    Oracle,
    PolicyInfo,
    ThompsonSampling,
    make_policy,
    parse_policies,
)
from bandits.preferences import ScheduledPreference, StationaryPreference, target_preference, validate_preference
from models import _config  # noqa: F401  (float64 by default)

__all__ = [
    "EFE",
    "METHODS",
    "MINERAL_CLASSES",
    "MODES",
    "POLICIES",
    "UCB",
    "ActiveInference",
    "Agent",
    "BanditInstance",
    "Boltzmann",
    "DecisionView",
    "EnvironmentArrays",
    "EpsilonGreedy",
    "Oracle",
    "PolicyInfo",
    "ScheduledPreference",
    "StationaryPreference",
    "StepDraw",
    "ThompsonSampling",
    "draw_experiment",
    "draw_step",
    "expected_free_energy",
    "make_policy",
    "parse_policies",
    "synthetic_instance",
    "target_preference",
    "validate_preference",
]
