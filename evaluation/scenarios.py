"""Scenarios as data: one small TOML file each, loaded by name.

The packaged files (``evaluation/scenario_files/``) are the paper's two
experiments:

- ``stationary``: pyrophyllite preferred with p = 0.8 at every step, T = 100;
- ``dynamic``: pyrophyllite, kaolinite, mica, smectite, pyrophyllite, ...
  switching every 20 steps, T = 150;

both with 100 runs, the six policies at the paper's hyperparameters, the
Laplace back-end and the prior N(0.5, 5 I). A user adds a scenario by writing
a file like them and passing its path (``--scenario my.toml``) or putting it
in a folder listed in ``$AIF_CMAB_SCENARIOS`` (``:``-separated), where it is
found by name. Target names are mapped onto the instance's labels by name.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from bandits.policies import POLICIES

#: The policies a scenario runs by default: every built-in entry of the registry (a JAX-free table, so finding
#: and naming scenarios stays cheap); one registered later runs when a scenario or ``--policies`` names it.
DEFAULT_POLICIES = tuple(POLICIES)

_TOP_KEYS = {
    "name",
    "description",
    "n_steps",
    "n_runs",
    "mode",
    "backend",
    "seed",
    "prior",
    "preference",
    "policies",
    "model",
    "model_options",
    "backend_options",
}
_TABLE_KEYS = {"preference": {"targets", "period", "p_target", "vectors"}, "prior": {"mean", "var"}}


@dataclass(frozen=True, eq=False)
class Scenario:
    """A preference schedule over label names, the experiment's sizes and its policies.

    Attributes
    ----------
    name, description : str
    n_steps, n_runs : int
    targets : tuple of str
        Preferred labels, in schedule order; the schedule cycles.
    period : int
        Steps per target.
    p_target : float
        Preference mass on the target; the rest is shared evenly.
    mode, backend : str
    seed : int
    prior_mean, prior_var : float
    policies : dict
        Label -> hyperparameters. The label is a policy's CLI name, or any
        label (``"egreedy (running)"``) when the table names its policy with a
        ``policy`` key: ``[policies."egreedy (running)"]`` with
        ``policy = "egreedy"`` and ``statistics = "running"``.
    model : str
        A registered arm model (``model = "dirichlet_arm"``).
    model_options, backend_options : dict
        Tables ``[model_options]`` and ``[backend_options]``: hyperparameters of
        the model's program and options of the back-end.
    preference_vectors : tuple of tuples of float
        ``[preference] vectors = [[...], ...]``: full preference vectors over the
        instance's F labels (each a distribution), in schedule order, instead of
        ``targets`` and ``p_target``. The target of each (for rewards, psi and
        regret) is its most preferred label.
    """

    name: str
    n_steps: int
    targets: tuple
    period: int
    p_target: float = 0.8
    description: str = ""
    n_runs: int = 100
    mode: str = "label"
    backend: str = "laplace"
    seed: int = 0
    prior_mean: float = 0.5
    prior_var: float = 5.0
    policies: dict = field(default_factory=lambda: {name: {} for name in DEFAULT_POLICIES})
    model: str = "softmax_arm"
    model_options: dict = field(default_factory=dict)
    backend_options: dict = field(default_factory=dict)
    preference_vectors: tuple = ()

    def schedule(self, instance, n_steps: int | None = None):
        """``(T, F)`` preferences and ``(T,)`` targets (NumPy arrays) on a :class:`~bandits.instance.BanditInstance`'s labels.

        Raises
        ------
        ValueError
            For a target the instance does not have, or a preference vector
            that is not a distribution over its F labels.
        """
        import numpy as np

        from bandits.preferences import ScheduledPreference, validate_preference

        n_steps = self.n_steps if n_steps is None else n_steps
        if self.preference_vectors:
            try:
                vectors = np.stack([validate_preference(v, instance.n_outcomes) for v in self.preference_vectors])
            except ValueError as err:
                raise ValueError(f"scenario {self.name}: preference.vectors: {err}") from None
            which = (np.arange(n_steps) // self.period) % len(vectors)
            return vectors[which], np.argmax(vectors, axis=-1)[which].astype(np.int64)
        indices = [instance.label_index(name) for name in self.targets]
        pref = ScheduledPreference(indices, instance.n_outcomes, period=self.period, p_target=self.p_target)
        return pref.table(n_steps)

    def make_policies(self, names=None) -> dict:
        """``label -> policy`` with this scenario's hyperparameters (all its policies when ``names`` is None).

        A name that is not one of the scenario's labels is a registered policy
        with its default hyperparameters.
        """
        names = list(self.policies) if names is None else names
        return {name: policy_from_table(name, self.policies.get(name, {})) for name in names}


def policy_from_table(label: str, table: dict):
    """The policy of a scenario's ``[policies.<label>]`` table.

    ``table["policy"]`` names it (default: the label); the rest are its hyperparameters.
    """
    from bandits.policies import make_policy

    params = dict(table)
    return make_policy(str(params.pop("policy", label)), **params)


def read_toml(path, kind: str) -> dict:
    """Parse a TOML file; a missing, unreadable or non-text file or a syntax error is a ``ValueError`` naming the file and its ``kind``."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"no such {kind}: {path}")
    if path.is_dir():
        raise ValueError(f"{kind} {path} is a folder, not a TOML file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{kind} {path} is not a text file (TOML is UTF-8 text)") from None
    except OSError as err:
        raise ValueError(f"cannot read {kind} {path}: {err.strerror or err}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: {err}") from None


def _scenario_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get("AIF_CMAB_SCENARIOS", "").split(os.pathsep) if p]
    return extra + [Path(str(resources.files("evaluation") / "scenario_files"))]


def load_scenario(path) -> Scenario:
    """Read and check a scenario TOML file.

    Raises
    ------
    ValueError
        For a missing file, a TOML error, an unknown key, a bad value or an
        unknown policy or hyperparameter; the message names the file.
    """
    path = Path(path)
    raw = read_toml(path, "scenario file")
    _check_layout(raw, path)
    pref = raw.get("preference", {})
    prior = raw.get("prior", {})
    targets, vectors = _preference_lists(pref, path)
    policies = _policy_table(raw)
    n_steps = _integer(raw, "n_steps", path)
    scenario = Scenario(
        name=str(raw.get("name", path.stem)),
        description=str(raw.get("description", "")),
        n_steps=n_steps,
        n_runs=_integer(raw, "n_runs", path, 100),
        targets=tuple(targets),
        period=_integer(pref, "period", path, n_steps, where="preference.period"),
        p_target=_number(pref, "p_target", path, 0.8, where="preference.p_target"),
        mode=str(raw.get("mode", "label")),
        backend=str(raw.get("backend", "laplace")),
        seed=_integer(raw, "seed", path, 0, minimum=0),
        prior_mean=_number(prior, "mean", path, 0.5, where="prior.mean"),
        prior_var=_number(prior, "var", path, 5.0, where="prior.var"),
        policies={str(k): dict(v) for k, v in policies.items()},
        model=str(raw.get("model", "softmax_arm")),
        model_options=dict(raw.get("model_options", {})),
        backend_options=dict(raw.get("backend_options", {})),
        preference_vectors=tuple(tuple(float(x) for x in v) for v in vectors or ()),
    )
    _check_values(scenario, path)
    return scenario


def _check_layout(raw: dict, path) -> None:
    """Refuse unknown keys, a table given as a value and a missing ``n_steps``, naming the file."""
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(_TOP_KEYS))}")
    for table, keys in _TABLE_KEYS.items():
        if not isinstance(raw.get(table, {}), dict):
            raise ValueError(f"{path}: {table} must be a table ([{table}])")
        bad = set(raw.get(table, {})) - keys
        if bad:
            raise ValueError(
                f"{path}: unknown key(s) {', '.join(f'{table}.{k}' for k in sorted(bad))}; "
                f"known: {', '.join(f'{table}.{k}' for k in sorted(keys))}"
            )
    for table in ("policies", "model_options", "backend_options"):
        if not isinstance(raw.get(table, {}), dict):
            raise ValueError(f"{path}: {table} must be a table ([{table}])")
    for name, params in raw.get("policies", {}).items():
        if not isinstance(params, dict):
            raise ValueError(f"{path}: policies.{name} must be a table ([policies.{name}])")
    if "n_steps" not in raw:
        raise ValueError(f"{path}: missing key n_steps")


def _preference_lists(pref: dict, path) -> tuple:
    """``(targets, vectors)`` of the ``[preference]`` table: label names, or full vectors (then no targets)."""
    targets, vectors = pref.get("targets"), pref.get("vectors")
    if vectors is not None:
        if targets is not None or "p_target" in pref:
            raise ValueError(f"{path}: give preference.vectors or preference.targets (with p_target), not both")
        if (
            not isinstance(vectors, list)
            or not vectors
            or not all(isinstance(v, list) and v and all(_is_number(x) for x in v) for v in vectors)
        ):
            raise ValueError(f"{path}: preference.vectors must be a non-empty list of lists of numbers")
        targets = ()
    elif not targets or not isinstance(targets, list) or not all(isinstance(t, str) for t in targets):
        raise ValueError(f"{path}: preference.targets must be a non-empty list of label names")
    return targets, vectors


def _check_values(scenario, path) -> None:
    """Refuse values out of range, a preference vector that is not a distribution, an unknown back-end or model,
    and policies or hyperparameters that do not exist, naming the file."""
    if scenario.n_steps < 1 or scenario.n_runs < 1 or scenario.period < 1:
        raise ValueError(f"{path}: n_steps, n_runs and preference.period must be positive")
    if not 0.0 < scenario.p_target < 1.0:
        raise ValueError(f"{path}: preference.p_target must lie in (0, 1), got {scenario.p_target}")
    if scenario.prior_var <= 0:
        raise ValueError(f"{path}: prior.var must be positive, got {scenario.prior_var}")
    if not scenario.policies:
        raise ValueError(f"{path}: no policy given")
    from bandits.outcome_modes import MODES

    if scenario.mode not in MODES:
        raise ValueError(f"{path}: unknown outcome mode {scenario.mode!r}; choose one of {', '.join(MODES)}")
    from bandits.preferences import validate_preference

    for i, vector in enumerate(scenario.preference_vectors):
        try:
            validate_preference(vector)
        except ValueError as err:
            raise ValueError(f"{path}: preference.vectors[{i}]: {err}") from None
    from inference.backends import check_backend
    from models import check_model_options, get_model

    try:
        check_backend(scenario.backend)
        check_model_options(scenario.model_options)
        get_model(scenario.model).bind(2, 2, **scenario.model_options)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    for name, params in scenario.policies.items():
        try:
            policy_from_table(name, params)
        except TypeError as err:
            raise ValueError(f"{path}: policy {name}: {err}") from None
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _integer(table: dict, key: str, path, default=None, *, where: str | None = None, minimum: int = 1) -> int:
    """``table[key]`` when it is an integer of at least ``minimum`` (TOML ``10``, not ``10.7`` or ``"10"``)."""
    from inference.validation import check_count

    try:
        return check_count(table.get(key, default), where or key, minimum=minimum)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def _number(table: dict, key: str, path, default: float, *, where: str) -> float:
    """``table[key]`` as a float when it is a number."""
    value = table.get(key, default)
    if not _is_number(value):
        raise ValueError(f"{path}: {where} must be a number, got {value!r}")
    return float(value)


def available_scenarios() -> dict:
    """``name -> file`` of every scenario found (``$AIF_CMAB_SCENARIOS`` first, then the packaged ones)."""
    found = {}
    for folder in reversed(_scenario_dirs()):
        for path in sorted(folder.glob("*.toml")) if folder.is_dir() else []:
            if path.stem != "initial_trials":
                found[path.stem] = path
    return found


def scenario_path(name) -> Path:
    """The TOML file of the scenario ``name`` (a packaged or ``$AIF_CMAB_SCENARIOS`` name, or a path), found without reading it.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    name = str(name)
    if name.endswith(".toml") or os.sep in name:
        return Path(name)
    known = available_scenarios()
    if name not in known:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(known)} or give a .toml file")
    packaged = _scenario_dirs()[-1] / f"{name}.toml"
    if packaged.exists() and known[name] != packaged and known[name] not in _ANNOUNCED:
        import warnings

        _ANNOUNCED.add(known[name])
        warnings.warn(f"scenario {name!r} is read from {known[name]} ($AIF_CMAB_SCENARIOS), not the packaged one", stacklevel=2)
    return known[name]


_ANNOUNCED: set = set()  # overrides already announced in this process


def get_scenario(name) -> Scenario:
    """The scenario called ``name``, or read from ``name`` when it is a path to a TOML file.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    return load_scenario(scenario_path(name))


def scenario_policy_labels(name) -> tuple[str, ...]:
    """The policy labels scenario ``name`` runs, read from its TOML alone (no JAX: the CLI checks ``--policies`` with them).

    The same as ``tuple(get_scenario(name).policies)`` for a valid file; the file's other checks are :func:`load_scenario`'s.
    """
    table = _policy_table(read_toml(scenario_path(name), "scenario file"))
    return tuple(table) if isinstance(table, dict) else DEFAULT_POLICIES  # not a table: load_scenario says so


def _policy_table(raw: dict):
    """A scenario file's ``[policies]`` table: label -> hyperparameters, every default policy when it has none."""
    return raw.get("policies", {name: {} for name in DEFAULT_POLICIES})


def packaged_targets() -> tuple[str, ...]:
    """The target labels of the packaged scenarios, in order of first appearance (read from the TOML files alone).

    The default instance reserves a site for each (``bandits.scene.default.DEFAULT_TARGETS``, checked
    against this by a test).
    """
    folder = _scenario_dirs()[-1]
    found = {}
    for stem in packaged_scenario_names():
        raw = read_toml(folder / f"{stem}.toml", "scenario file")
        found.update(dict.fromkeys(raw.get("preference", {}).get("targets", [])))
    return tuple(found)


def packaged_scenario_names() -> tuple[str, ...]:
    """Names of the packaged scenarios, found without reading them."""
    return tuple(p.stem for p in sorted(_scenario_dirs()[-1].glob("*.toml")) if p.stem != "initial_trials")


def __getattr__(name):
    """``SCENARIOS``, the packaged scenarios by name, read (and checked) on first use, not at import."""
    if name == "SCENARIOS":
        loaded = {stem: load_scenario(_scenario_dirs()[-1] / f"{stem}.toml") for stem in packaged_scenario_names()}
        globals()["SCENARIOS"] = loaded
        return loaded
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
