"""The default instance: the synthetic Cuprite-like scene through the pipeline, built once and cached.

The cache file is ``$AIF_CMAB_CACHE/cuprite-synthetic-<fingerprint>.nc``
(default ``~/.cache/aif-cmab``). The fingerprint hashes the scene and
pipeline code and data files of :mod:`bandits.scene` and the mission
targets, so a change to any of them builds a new instance instead of
reusing a stale one.

The sites are chosen by the mission-targets-first rule
(:func:`bandits.scene.sites.choose_sites`) for :data:`DEFAULT_TARGETS`, the
target labels of the packaged scenarios in order of first appearance (a
test checks that they agree; the scene package reads no scenario itself).
"""

import hashlib
from importlib import resources
from pathlib import Path

from bandits.files import cache_dir
from bandits.instance import BanditInstance

SEED = 0
#: The packaged scenarios' targets (``evaluation/scenario_files``), each reserved a site of its own.
DEFAULT_TARGETS = ("pyrophyllite", "kaolinite", "mica", "smectite")


def pipeline_fingerprint(targets=DEFAULT_TARGETS) -> str:
    """12 hex digits of SHA-256 over the source and data files of :mod:`bandits.scene` and the ``targets``."""
    digest = hashlib.sha256()
    digest.update(("targets:" + ",".join(targets)).encode())
    root = resources.files("bandits.scene")
    files = sorted([p for p in root.iterdir() if p.name.endswith(".py")] + list((root / "data").iterdir()), key=lambda p: p.name)
    for path in files:
        if path.is_file():
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def default_instance_path(targets=DEFAULT_TARGETS) -> Path:
    return cache_dir() / f"cuprite-synthetic-seed{SEED}-{pipeline_fingerprint(targets)}.nc"


def ensure_default_instance(progress: bool = False, targets=DEFAULT_TARGETS) -> Path:
    """Path of the cached default instance, built first (about 20 s) when missing."""
    from bandits.scene.build import build_instance, write_instance
    from bandits.scene.synthetic import synthetic_scene

    targets = tuple(targets)
    path = default_instance_path(targets)
    if not path.exists():
        if progress:
            print(
                f"building the default instance (synthetic Cuprite-like scene, seed {SEED}, "
                f"sites for {', '.join(targets)} first) into {path}"
            )
        write_instance(build_instance(synthetic_scene(SEED), progress=progress, targets=targets), path)
    return path


def default_instance(progress: bool = False) -> BanditInstance:
    """The default instance, read from the cache or built and cached."""
    from bandits.scene.build import open_instance

    return open_instance(ensure_default_instance(progress))


#: The instance names a CLI or sweep accepts besides a file path.
INSTANCE_NAMES = ("cuprite", "gaussian")


def check_instance_spec(spec) -> None:
    """Raise ``ValueError`` when ``spec`` is neither an instance name nor an existing file (cheap: nothing is built)."""
    if str(spec) not in INSTANCE_NAMES and not Path(spec).exists():
        raise ValueError(f"no such instance file: {Path(spec)} (or give one of {', '.join(INSTANCE_NAMES)})")


def instance_path(spec, progress: bool = False) -> Path:
    """``"cuprite"`` -> the cached default instance (built if missing); anything else is a file path.

    Raises
    ------
    ValueError
        For a path that does not exist; the message lists the names too.
    """
    if str(spec) == "cuprite":
        return ensure_default_instance(progress)
    check_instance_spec(spec)
    return Path(spec)


def resolve_instance(spec, progress: bool = False) -> BanditInstance:
    """The instance a CLI or sweep names: ``cuprite`` (default), ``gaussian`` (seeded, no scene) or a file."""
    from bandits.instance import synthetic_instance
    from bandits.scene.build import open_instance

    if str(spec) == "gaussian":
        return synthetic_instance(0)
    return open_instance(instance_path(spec, progress))
