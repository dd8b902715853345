"""The paper's two experiments as named scenarios.

- ``stationary``: pyrophyllite preferred with p = 0.8 at every step, T = 100.
- ``dynamic``: pyrophyllite, kaolinite, mica, smectite, pyrophyllite, ...
  switching every 20 steps, T = 150.

Target names are mapped onto the instance's labels by name.
"""

from dataclasses import dataclass

import numpy as np

from bandits.instance import BanditInstance
from bandits.preferences import ScheduledPreference


@dataclass(frozen=True)
class Scenario:
    """A preference schedule over label names and a default horizon."""

    name: str
    n_steps: int
    targets: tuple
    period: int
    p_target: float = 0.8

    def schedule(self, instance: BanditInstance, n_steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(T, F)`` preferences and ``(T,)`` targets on ``instance``'s labels."""
        indices = [instance.label_index(name) for name in self.targets]
        pref = ScheduledPreference(indices, instance.n_outcomes, period=self.period, p_target=self.p_target)
        return pref.table(self.n_steps if n_steps is None else n_steps)


SCENARIOS = {
    "stationary": Scenario("stationary", 100, ("pyrophyllite",), period=100),
    "dynamic": Scenario("dynamic", 150, ("pyrophyllite", "kaolinite", "mica", "smectite"), period=20),
}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
