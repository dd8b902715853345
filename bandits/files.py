"""Writing files so that nothing is lost: every writer of the project goes through :func:`atomic_path`.

A file is written to a temporary file beside its target and renamed onto it
(``os.replace``, atomic on POSIX) only when the write has finished. A reader
never sees a half-written file; a write that fails, is interrupted by Ctrl-C
(``KeyboardInterrupt``) or is terminated (SIGTERM, turned into
:class:`Terminated` while a write is under way) leaves the previous file
intact and no temporary file behind. The file gets the mode the user's umask
gives (``0o666 & ~umask``), as ``open`` would, not the 0600 of a bare
``mkstemp``.

:func:`check_output_path` is the check-before-work half: it refuses a path
that cannot be written before an experiment spends its time.

What is replaced is always a regular file. An existing target that is a
device (``/dev/null``), a FIFO, a socket or a folder is refused, before any
work by :func:`check_output_path` and again by :func:`atomic_path`. A
symbolic link is followed knowingly: the file it points to is replaced (in
its own folder) and the link is kept; a dangling link or a link to anything
but a regular file is refused. A write that fails for want of space or
permission is one ``OSError`` naming the path and the reason, and the old
file is kept.
"""

import errno
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path


def cache_dir() -> Path:
    """The project's cache folder: ``$AIF_CMAB_CACHE``, else ``~/.cache/aif-cmab`` (the default instance,
    compiled functions under ``jax/``, crash logs under ``logs/``)."""
    return Path(os.environ.get("AIF_CMAB_CACHE") or Path.home() / ".cache" / "aif-cmab").expanduser()


#: The temporary files of writes under way in this process (removed by :func:`remove_live_temporaries`).
_LIVE_TEMPORARIES: set = set()


def remove_live_temporaries() -> None:
    """Remove the temporary files of writes under way: what a process that must exit now calls first."""
    for tmp in list(_LIVE_TEMPORARIES):
        try:
            os.remove(tmp)
        except OSError:
            pass
        _LIVE_TEMPORARIES.discard(tmp)


class Terminated(BaseException):
    """Raised in the main thread when SIGTERM arrives during a write (exit status 143)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def raise_terminated(signum, frame):
    raise Terminated(f"terminated by signal {signum}")


@contextmanager
def _sigterm_raises():
    """While the block runs in the main thread, SIGTERM raises :class:`Terminated` (so cleanup runs)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous not in (signal.SIG_DFL, None):  # someone (the CLI) already handles it
        yield
        return
    signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def writable_target(path, what: str = "output file") -> Path:
    """The regular file that a write to ``path`` replaces: ``path``, or the file its symbolic link points to.

    Raises
    ------
    ValueError
        For an existing target that is not a regular file (a device such as
        ``/dev/null``, a FIFO, a socket, a folder), or a dangling link.
    """
    path = Path(path)
    if path.is_symlink():
        target = Path(os.path.realpath(path))
        if not target.exists():
            raise ValueError(f"{what} {path} is a symbolic link to {target}, which does not exist; remove the link or name a file")
        path = target
    if path.exists():
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            kind = (
                "a folder"
                if stat.S_ISDIR(mode)
                else "a device"
                if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a FIFO"
                if stat.S_ISFIFO(mode)
                else "a socket"
                if stat.S_ISSOCK(mode)
                else "not a regular file"
            )
            raise ValueError(f"{what} {path} exists and is {kind}; aif-cmab replaces only regular files")
        parent = os.stat(path.parent)
        if parent.st_mode & stat.S_ISVTX and os.geteuid() not in (0, os.stat(path).st_uid, parent.st_uid):
            raise ValueError(f"{what} {path} belongs to another user in a sticky folder ({path.parent}): it cannot be replaced")
    return path


def _write_error(path: Path, err: BaseException) -> OSError | None:
    """One line for a write that failed for want of space or permission (None for any other failure)."""
    code = getattr(err, "errno", None)
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        free = None
    if code in (errno.ENOSPC, errno.EDQUOT) or (isinstance(err, RuntimeError) and free is not None and free < 16 * 2**20):
        return OSError(
            f"cannot write {path}: no space left on the device ({free if free is not None else '?'} bytes free); the previous file is kept"
        )
    if code in (errno.EACCES, errno.EPERM, errno.EROFS):
        return OSError(f"cannot write {path}: {os.strerror(code)}; the previous file is kept")
    return None


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; it is renamed onto ``path`` when the block ends without error.

    The parent folder is created when missing. ``path`` may be a symbolic link
    to a regular file, which is replaced (the link stays); any other existing
    non-regular target is refused (:func:`writable_target`). On any exception
    (Ctrl-C and SIGTERM included) the temporary file is removed and ``path`` is
    left as it was; a failure for want of space or permission becomes one
    ``OSError`` naming the path.
    """
    path = writable_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _sigterm_raises():
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        except OSError as err:
            raise (_write_error(path, err) or err) from None
        os.close(fd)
        _LIVE_TEMPORARIES.add(tmp)
        try:
            os.chmod(tmp, 0o666 & ~_umask())
            try:
                yield tmp
                os.replace(tmp, path)
            except (OSError, RuntimeError) as err:
                mapped = _write_error(path, err)
                if mapped is None:
                    raise
                raise mapped from None
        finally:
            _LIVE_TEMPORARIES.discard(tmp)
            if os.path.exists(tmp):
                os.remove(tmp)


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path, obj, *, indent: int = 1) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically."""
    return write_text(path, json.dumps(obj, indent=indent) + "\n")


def save_figure(fig, path, **savefig_kwargs) -> Path:
    """``fig.savefig`` to ``path`` atomically (the format from the suffix, PNG by default)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, **savefig_kwargs)
    return path


def check_input_path(path, *, what: str = "input file") -> Path:
    """Refuse, before any work, a ``path`` to read that does not exist or is a folder.

    Raises
    ------
    ValueError
        ``no such {what}: {path}``, or that it is a folder.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"no such {what}: {path}")
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder, not a file")
    return path


def check_output_path(path, *, what: str = "output file", folder: bool = False) -> Path:
    """Refuse, before any work, a ``path`` that cannot be written.

    A file path must not be an existing folder, and its nearest existing
    ancestor must be a folder the user may write in (missing folders are
    made later). With ``folder=True`` the path itself is a folder to write
    into: it must not be an existing file.

    Raises
    ------
    ValueError
        Naming the path and what is wrong with it.
    """
    path = Path(path)
    if folder:
        if path.exists() and not path.is_dir():
            raise ValueError(f"{what} {path} is a file, not a folder")
    elif path.is_dir():
        raise ValueError(f"{what} {path} is an existing folder; give a file name")
    else:
        path = writable_target(path, what)
    ancestor = path if folder else path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{what} {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path}: the folder {ancestor} is not writable")
    if ancestor == path.parent or folder:  # the folder exists: it must take a new file (a rename needs that)
        probe = None
        try:
            fd, probe = tempfile.mkstemp(prefix=".aif-cmab-probe.", dir=ancestor)
            os.close(fd)
        except OSError as err:
            raise ValueError(f"{what} {path}: the folder {ancestor} does not take a new file ({os.strerror(err.errno or 0)})") from None
        finally:
            if probe is not None:
                os.remove(probe)
    return path
