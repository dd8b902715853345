"""Where the docs build keeps its notebooks' executions: one jupyter-cache per version of everything they run.

myst-nb executes each notebook through a jupyter-cache, which matches a notebook
by its code cells only. Kept beside the sources, such a cache would hand back
the outputs of an older package: an edit to ``bandits/`` that breaks a notebook
would go unnoticed until the notebook itself changed. So the cache lives in the
user cache folder (``$AIF_CMAB_CACHE``, default ``~/.cache/aif-cmab``), under
``notebooks/<key>/{quick,full}``, where the key is a digest of everything else
a notebook's outputs depend on:

- every file of the four packages (code, scenario files, scene data) and
  ``pyproject.toml``, by path and bytes;
- the version of every installed distribution and the Python, the machine's
  platform and its CPU (XLA's CPU code, and so its rounding, depends on it);
- the environment variables that steer the computation: every ``JAX_*`` and
  ``XLA_*`` one but the compilation cache's settings, ``PYTHONHASHSEED``, and
  every ``AIF_CMAB_*`` one but those naming a folder or a browser.

An unchanged checkout then executes nothing, a fresh clone of the same code on
the same machine reads the executions a working tree made, and any change of
code or environment executes every notebook again. The newest
:data:`KEEP_KEYS` keys are kept, older ones removed. ``AIF_CMAB_NB_CACHE`` names
another folder and bypasses all of this. Where the user cache folder cannot be
written, the same keyed folders go into the checkout's ``.jupyter_cache/``, said
on stderr.
"""

import functools
import hashlib
import os
import platform
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The folders whose every file is part of the key.
SOURCES = ("bandits", "inference", "models", "evaluation")
#: ``AIF_CMAB_*`` variables that only say where things are kept or how the suite runs, not what is computed.
LOCATIONS = {"AIF_CMAB_CACHE", "AIF_CMAB_JAX_CACHE", "AIF_CMAB_NB_CACHE", "AIF_CMAB_NB_EXECUTION", "AIF_CMAB_QUICK"}
#: Keys whose folders are kept (the newest by modification time).
KEEP_KEYS = 4


def _steers(name: str) -> bool:
    if name.startswith("AIF_CMAB_"):
        return name not in LOCATIONS and not name.startswith(("AIF_CMAB_TEST_", "AIF_CMAB_REQUIRE_", "AIF_CMAB_CHROMIUM"))
    if name.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE")):
        return False
    return name.startswith(("JAX_", "XLA_")) or name == "PYTHONHASHSEED"


def _cpu() -> str:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.processor()
    return "\n".join(sorted({line for line in lines if line.startswith(("model name", "flags"))}))


@functools.cache
def _machine() -> str:
    """The installed distributions' versions, the Python, the platform and the CPU (read once per process)."""
    from importlib.metadata import distributions

    versions = sorted({f"{d.metadata['Name']}=={d.version}" for d in distributions() if d.metadata["Name"]})
    return "\0".join(versions + [sys.version, platform.platform(), _cpu()])


def execution_key(root: Path = ROOT, environ=None) -> str:
    """The first 16 hex digits of the SHA-256 of the sources, the installed versions, the machine and the environment."""
    environ = os.environ if environ is None else environ
    digest = hashlib.sha256()
    for path in [root / "pyproject.toml"] + [p for s in SOURCES for p in sorted((root / s).rglob("*"))]:
        if path.is_file() and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    steering = sorted(f"{name}={value}" for name, value in environ.items() if _steers(name))
    digest.update("\0".join([_machine()] + steering).encode())
    return digest.hexdigest()[:16]


def cache_path(quick: bool, root: Path = ROOT, environ=None) -> Path:
    """The jupyter-cache folder of the notebooks at the reduced (``quick``) or full size, created.

    ``$AIF_CMAB_NB_CACHE`` when set; else ``notebooks/<key>/{quick,full}`` in the user cache folder, the key
    :func:`execution_key`, marked as the newest, and all but the newest :data:`KEEP_KEYS` keys beside it removed.
    """
    environ = os.environ if environ is None else environ
    if environ.get("AIF_CMAB_NB_CACHE"):
        path = Path(environ["AIF_CMAB_NB_CACHE"]).expanduser()
        path.mkdir(parents=True, exist_ok=True)
        return path
    base = Path(environ.get("AIF_CMAB_CACHE") or Path.home() / ".cache" / "aif-cmab").expanduser() / "notebooks"
    key = base / execution_key(root, environ)
    path = key / ("quick" if quick else "full")
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(key)
        keys = sorted((p for p in base.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError as err:  # no writable cache folder: the checkout's own, as a build without a key would use
        fallback = root / ".jupyter_cache" / key.name / path.name
        print(f"notebook cache: {base} is not usable ({err.strerror or err}); using {fallback}", file=sys.stderr)
        fallback.mkdir(parents=True, exist_ok=True)
        return fallback
    for old in keys[KEEP_KEYS:]:
        shutil.rmtree(old, ignore_errors=True)
    return path
