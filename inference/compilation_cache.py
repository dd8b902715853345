"""JAX's persistent compilation cache for every entry point: compile a function once per machine, not per process.

The CLI, the sweep workers, the notebooks and the test suite call
:func:`enable_compilation_cache` before they compile anything. XLA's
executables are then written to a folder and read back by any later process
that compiles the same function for the same shapes, dtypes and device.

The folder is ``$AIF_CMAB_JAX_CACHE`` when set, else ``jax`` inside the
project's user cache folder (``$AIF_CMAB_CACHE``, default ``~/.cache/aif-cmab``).
``AIF_CMAB_JAX_CACHE=off`` (or ``0``, ``none``, ``false``) turns it off. A
folder that cannot be used (a file in its place, no write permission) is
skipped with a warning, never an error; JAX itself skips an unreadable entry
(``jax_raise_persistent_cache_errors`` is off).
"""

import os
import sys
import warnings
from pathlib import Path

#: Values of ``AIF_CMAB_JAX_CACHE`` that turn the cache off.
OFF = ("off", "0", "none", "false", "no")

#: Compilations shorter than this (seconds) are not written. Every compilation is: code that runs outside
#: ``jit`` (an eager ``jnp`` call, a model check, a test's reference computation) compiles one small program
#: per operation and shape, about 18 ms each on 2 cores, where reading it back takes about 2.6 ms (measured
#: on 1200 such programs; about 4 kB each on disk). The test suite compiled about 11,500 of them per run.
MIN_COMPILE_SECONDS = 0.0


def cache_folder() -> Path | None:
    """The folder of the persistent cache, or ``None`` when ``AIF_CMAB_JAX_CACHE`` turns it off."""
    value = os.environ.get("AIF_CMAB_JAX_CACHE")
    if value is not None and value.strip().lower() in OFF:
        return None
    if value:
        return Path(value).expanduser()
    base = os.environ.get("AIF_CMAB_CACHE") or Path.home() / ".cache" / "aif-cmab"
    return Path(base).expanduser() / "jax"


def enable_compilation_cache(folder: str | os.PathLike | None = None, *, min_compile_seconds: float = MIN_COMPILE_SECONDS) -> Path | None:
    """Point JAX's persistent compilation cache at ``folder`` (default :func:`cache_folder`).

    Compilations that took less than ``min_compile_seconds`` are not written.

    Returns the folder in use, or ``None`` when the cache is off or the folder
    cannot be used (then a ``UserWarning`` says why and compilation simply
    happens in memory, as without a cache). When JAX is not imported yet the
    settings go to its environment variables (``JAX_COMPILATION_CACHE_DIR``,
    ...), which it reads at import, so calling this costs no JAX import.
    """
    path = Path(folder).expanduser() if folder is not None else cache_folder()
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        warnings.warn(f"JAX compilation cache at {path} is not usable ({err.strerror or err}); compiling without it", stacklevel=2)
        return None
    settings = {
        "jax_compilation_cache_dir": str(path),
        "jax_persistent_cache_min_compile_time_secs": float(min_compile_seconds),
        "jax_persistent_cache_min_entry_size_bytes": 0,
    }
    if "jax" in sys.modules:
        import jax

        for name, value in settings.items():
            jax.config.update(name, value)
    else:
        os.environ.update({name.upper(): str(value) for name, value in settings.items()})
    return path
