"""The environment's outcome modes, by name: what choosing an arm yields (:mod:`bandits.environment`).

JAX-free, so the CLI and the sweeps check a mode before any work.
"""

#: Mode -> what choosing arm ``k`` yields at the pixel drawn for it.
MODES = {
    "label": "the drawn pixel's label (the paper's)",
    "model": "a draw from softmax(Theta*_k^T x~) (a well-specified bandit)",
}


def check_mode(mode: str) -> None:
    """Raise ``ValueError`` for an unknown outcome mode (the message lists the modes)."""
    if mode not in MODES:
        raise ValueError(f"unknown outcome mode {mode!r}; choose one of {', '.join(MODES)}")
