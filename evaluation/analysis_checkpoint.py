"""Checkpoints of a long EFE analysis, so that an interrupted ``analyze-efe --full`` resumes where it stopped.

A checkpoint folder holds two kinds of file:

- ``grid-<key>.nc``: the analysis Dataset of stages 1-5 (states, reference,
  beliefs, EFE grid, metrics) without the regret, written by
  :func:`evaluation.efe_analysis.write_analysis`;
- ``regret_<backend>_<approximation>-<key>.json``: the final regret of each
  run, the seconds and the exploration measures of one (back-end,
  approximation) experiment; ``regret_<backend>_<approximation>_gamma<g>_seed<s>-<key>.json``
  the same for a run of the gamma grid.

Each file carries a key: the SHA-256 of everything its result depends on
(the analysis options that stage reads, the instance's arrays, the
precision, the package versions and the project's own source code, so that
a changed line of code is never mistaken for a finished result); its name
carries the key's first :data:`NAME_DIGITS` hex digits. So analyses of other
options can share one folder and reuse each other's results exactly where a
stage depends on nothing they differ in: ``make analysis`` gives its four
analyses one folder, where the gamma grid's analysis reads the paper
analysis' regret at gamma 30 and the other horizon's analysis reads the
gamma grid's states (a stage's key leaves out the options it does not read).
A file is reused only when the key stored inside it equals the key asked
for; a corrupt or foreign file under that name is recomputed with a
warning, never trusted and never a crash. Files of other keys stay (another
analysis may want them); delete the folder to reclaim the space.
"""

import functools
import hashlib
import json
import warnings
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

#: The project's packages, whose source is part of every key (:func:`source_digest`).
PACKAGES = ("bandits", "inference", "models", "evaluation")

#: Options of :class:`~evaluation.efe_analysis.AnalysisConfig` that only the regret stage reads.
REGRET_FIELDS = ("regret_runs", "regret_steps", "runner_options", "gamma_grid", "tuning_runs")

#: Why a file under a key's name is not reused when the key inside differs.
FOREIGN = "the key inside it is not the key of its name (an edited, truncated or foreign file)"

#: Hex digits of a key in a checkpoint's file name (64 bits: two keys of one folder never share a name).
NAME_DIGITS = 16

#: Options of the analysis that one pair's regret experiment depends on (with that back-end's runner options).
RUN_FIELDS = ("scenario", "seed", "regret_runs", "regret_steps", "gamma", "n_samples", "model", "model_options")


@functools.cache
def source_digest() -> str:
    """SHA-256 of the project's source (every ``.py`` file of its packages): a changed line is another analysis.

    Read once per process (the code a process runs is the code it loaded), not once per key.
    """
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _digest(payload: dict, instance) -> str:
    from evaluation.results import package_versions

    stamp = {**payload, "versions": package_versions(), "source": source_digest()}
    h = hashlib.sha256(json.dumps(stamp, sort_keys=True, default=str).encode())
    for name in ("theta", "contexts", "labels", "n_pixels"):
        h.update(np.ascontiguousarray(np.asarray(getattr(instance, name))).tobytes())
    return h.hexdigest()


def grid_key(config, instance, precision: str) -> str:
    """Key of stages 1-5: every analysis option except those of the regret stage."""
    options = {k: v for k, v in asdict(config).items() if k not in REGRET_FIELDS}
    return _digest({"stage": "grid", "precision": precision, **options}, instance)


def regret_key(config, instance, precision: str, backend: str, approximation: str) -> str:
    """Key of one pair's regret experiment: the options :func:`evaluation.efe_analysis.regret_stage` passes on."""
    payload = {
        "stage": "regret",
        "precision": precision,
        "backend": backend,
        "approximation": approximation,
        "runner_options": config.runner_options.get(backend, {}),
        **{k: getattr(config, k) for k in RUN_FIELDS},
    }
    return _digest(payload, instance)


class Checkpoint:
    """A checkpoint folder (created on the first write).

    Parameters
    ----------
    folder : str or Path
        Where the files go.
    read_grid, write_grid : callable
        ``read_grid(path) -> Dataset`` (raising ``ValueError`` for a file it
        cannot read) and ``write_grid(ds, path)``: the analysis file format
        (:func:`evaluation.efe_analysis.open_analysis`, ``write_analysis``),
        passed in so that this module does not import the analysis.
    """

    def __init__(self, folder, read_grid: Callable, write_grid: Callable):
        self.folder = Path(folder)
        self.read_grid, self.write_grid = read_grid, write_grid
        self.reused = []

    def _grid_path(self, key: str) -> Path:
        return self.folder / f"grid-{key[:NAME_DIGITS]}.nc"

    def load_grid(self, key: str):
        """The stages 1-5 Dataset stored under ``key``, or None (absent; unreadable or another key inside: a warning)."""
        path = self._grid_path(key)
        if not path.exists():
            return None
        try:
            ds = self.read_grid(path)
            stored = ds.attrs.get("checkpoint_key")
        except ValueError as err:
            warnings.warn(f"ignoring checkpoint {path}: {err}", stacklevel=2)
            return None
        if stored != key:
            warnings.warn(f"ignoring checkpoint {path}: {FOREIGN}", stacklevel=2)
            return None
        self.reused.append(path.name)
        return ds

    def save_grid(self, ds, key: str) -> None:
        """Store the stages 1-5 Dataset under ``key`` (``write_grid`` writes atomically)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        self.write_grid(ds.assign_attrs(checkpoint_key=key), self._grid_path(key))

    def _pair_path(self, backend: str, approximation: str, key: str, tag: str = "") -> Path:
        return self.folder / f"regret_{backend}_{approximation}{tag}-{key[:NAME_DIGITS]}.json"

    def load_regret(self, backend: str, approximation: str, key: str, n_runs: int, fields=("seconds",), tag: str = ""):
        """The record of a pair stored under ``key`` (``final_regret`` (n_runs,) and ``fields``), or None.

        None when absent, and with a warning when unreadable, written under
        another key, or without one of ``fields`` (an older checkpoint).
        ``tag`` names a run other than the analysis' own (a gamma grid's).
        """
        path = self._pair_path(backend, approximation, key, tag)
        if not path.exists():
            return None
        try:
            payload = json.loads(path.read_text())
            stored = payload["key"]
            record = {"final_regret": np.asarray(payload["final_regret"], float)}
            for name in fields:
                value = payload[name]
                record[name] = float(value) if np.ndim(value) == 0 else np.asarray(value, float)
        except (OSError, ValueError, KeyError, TypeError) as err:
            warnings.warn(
                f"ignoring checkpoint {path}: not a regret checkpoint of this version ({type(err).__name__}: {err})", stacklevel=2
            )
            return None
        if stored != key or record["final_regret"].shape != (n_runs,):
            warnings.warn(f"ignoring checkpoint {path}: {FOREIGN}", stacklevel=2)
            return None
        self.reused.append(path.name)
        return record

    def save_regret(self, backend: str, approximation: str, key: str, record: dict, tag: str = "") -> None:
        """Store one pair's record (``final_regret`` per run, its seconds, its other measures) under ``key``."""
        from bandits.files import write_json

        self.folder.mkdir(parents=True, exist_ok=True)
        payload = {"key": key, "backend": backend, "approximation": approximation}
        values = {k: (float(v) if np.ndim(v) == 0 else np.asarray(v, float).tolist()) for k, v in record.items()}
        write_json(self._pair_path(backend, approximation, key, tag), {**payload, **values})
