"""Prior preferences ``p_pref(o)``: the scientist's desired outcome distribution.

The paper's stationary preference gives the target label ``f_p`` probability
0.8 and shares 0.2 among the other ``F - 1`` labels; its dynamic preference
switches the target every 20 steps. A preference is a plain (F,) vector; a
schedule is a ``(T, F)`` table plus the target label of each step.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def validate_preference(preference, n_outcomes: int | None = None, *, atol: float = 1e-6) -> np.ndarray:
    """Return ``preference`` as a float array after checking it is a distribution.

    Raises
    ------
    ValueError
        If it is not one-dimensional, has the wrong length, has non-finite or
        non-positive entries, or does not sum to one (within ``atol``).
    """
    p = np.asarray(preference, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"a preference must be a vector over outcomes, got shape {p.shape}")
    if n_outcomes is not None and p.shape[0] != n_outcomes:
        raise ValueError(f"a preference must have length F = {n_outcomes}, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise ValueError("a preference must be finite; it has NaN or infinite entries")
    if np.any(p <= 0):
        raise ValueError(f"a preference must be positive everywhere (log p_pref enters the EFE); min is {p.min()}")
    if abs(p.sum() - 1.0) > atol:
        raise ValueError(f"a preference must sum to 1, it sums to {p.sum():.6g}")
    return p


def target_preference(target: int, n_outcomes: int, p_target: float = 0.8) -> np.ndarray:
    """``p_target`` on ``target``, ``(1 - p_target) / (F - 1)`` on each other label.

    Raises
    ------
    ValueError
        If ``target`` is not an integer in ``0..F-1``, or ``p_target`` not in
        (1/F, 1) (at or below 1/F the target would not be the most preferred label).
    """
    if isinstance(target, (bool, np.bool_, float, np.floating)) or not 0 <= int(target) < n_outcomes:
        raise ValueError(f"target label must be an integer in 0..{n_outcomes - 1}, got {target!r}")
    if not 1.0 / n_outcomes < p_target < 1.0:
        raise ValueError(
            f"p_target must be in (1/F, 1) = ({1.0 / n_outcomes:.4g}, 1), got {p_target}: "
            "at or below 1/F the target is not the most preferred label"
        )
    p = np.full(n_outcomes, (1.0 - p_target) / (n_outcomes - 1))
    p[int(target)] = p_target
    return p


@dataclass(frozen=True)
class StationaryPreference:
    """The same target label at every step (the paper's first experiment)."""

    target: int
    n_outcomes: int
    p_target: float = 0.8

    def table(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``(T, F)`` preferences and ``(T,)`` target labels."""
        _check_steps(n_steps)
        p = target_preference(self.target, self.n_outcomes, self.p_target)
        return np.tile(p, (n_steps, 1)), np.full(n_steps, int(self.target))


@dataclass(frozen=True)
class ScheduledPreference:
    """Targets that switch every ``period`` steps, cycling through ``targets``.

    The paper's second experiment: pyrophyllite, kaolinite, mica, smectite,
    pyrophyllite, ... every 20 steps.
    """

    targets: Sequence[int]
    n_outcomes: int
    period: int = 20
    p_target: float = 0.8

    def __post_init__(self):
        if len(self.targets) == 0:
            raise ValueError("a schedule needs at least one target label")
        if self.period < 1:
            raise ValueError(f"period must be a positive number of steps, got {self.period}")

    def table(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``(T, F)`` preferences and ``(T,)`` target labels."""
        _check_steps(n_steps)
        idx = (np.arange(n_steps) // self.period) % len(self.targets)
        targets = np.asarray(self.targets, dtype=int)[idx]
        rows = np.stack([target_preference(t, self.n_outcomes, self.p_target) for t in self.targets])
        return rows[idx], targets


def _check_steps(n_steps: int) -> None:
    if int(n_steps) < 1:
        raise ValueError(f"the number of steps must be positive, got {n_steps}")
