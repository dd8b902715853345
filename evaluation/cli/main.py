"""The ``aif-cmab`` parser and entry point: one module per command registers itself with ``set_defaults(func=...)``.

Nothing here, nor in any command module at import, loads JAX: the parser is
built, and ``--help`` or an argument error answered, before any library code
loads. Each command's ``handle`` imports what it uses.
"""

import argparse
import os
import sys
import threading
import time

from evaluation.cli import analyze_efe, bench, combine, fit, instance, list_models, log, ope, plot, report, run, scene, sweep, trials

DESCRIPTION = """\
Contextual multi-armed bandits decided by active inference (Wakayama et al. 2024).

A robot picks, step after step, which of K survey sites to sample so that it
finds the mineral a scientist prefers. Each site is an arm with a softmax
outcome model over F mineral labels, driven by the context (a PCA-reduced
pixel spectrum) drawn at that site each step. Results are xarray Datasets in
netCDF, readable by xarray and ArviZ.
"""

#: The command modules, in the order ``--help`` lists them.
COMMANDS = (run, list_models, plot, trials, sweep, combine, bench, analyze_efe, report, scene, instance, log, fit, ope)


def build_parser() -> argparse.ArgumentParser:
    """The ``aif-cmab`` parser: the global options, then each module of :data:`COMMANDS` adds its command."""
    parser = argparse.ArgumentParser(prog="aif-cmab", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--precision",
        choices=("float64", "float32"),  # models.precision.PRECISIONS, which imports JAX
        default="float64",
        help="floating type of the computations of run, trials, analyze-efe and instance build: float64 (default; "
        "the paper's wide prior needs it) or float32 (faster)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


#: Where an unexpected exception's traceback is written (the one line at the CLI names the file).
def log_dir():
    from bandits.files import cache_dir

    return cache_dir() / "logs"


def _write_crash_log(command: str) -> str:
    """The current exception's traceback into a new log file; returns its path (or a reason it could not be written)."""
    import traceback

    from bandits.files import write_text

    path = log_dir() / f"aif-cmab-{command}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    try:
        write_text(path, f"aif-cmab {command}, argv {sys.argv}\n\n" + traceback.format_exc())
    except OSError as err:
        return f"(no log: {err})"
    return str(path)


#: Seconds the main thread has to act on SIGINT or SIGTERM itself before the watchdog ends the process.
SIGNAL_GRACE = 1.0
#: Set when the main thread has handled an interruption itself (the watchdog then stands down).
_HANDLED = threading.Event()


def _start_signal_watchdog(where: str) -> None:
    """End the process within :data:`SIGNAL_GRACE` s of SIGINT or SIGTERM, even while it is inside a long compiled call.

    Python runs a signal handler only when the main thread next runs bytecode,
    which a long XLA compilation or computation can delay for minutes. The C
    handler still writes the signal's number to the wakeup file descriptor
    (:func:`signal.set_wakeup_fd`) at once; a daemon thread reads it, gives
    the main thread the grace period to stop in order (its handler raises,
    the writers clean up), and otherwise removes the temporary files of the
    writes under way (finished files are never touched) and exits with the
    signal's status, 130 or 143.
    """
    import signal

    from bandits.files import remove_live_temporaries

    if threading.current_thread() is not threading.main_thread():
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    try:
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    except ValueError:
        return

    def watch():
        while True:
            data = os.read(read_fd, 1)
            if not data:
                return
            if data[0] not in (signal.SIGINT, signal.SIGTERM):
                continue
            time.sleep(SIGNAL_GRACE)
            if _HANDLED.is_set():  # the main thread stopped in order; let it finish
                return
            remove_live_temporaries()
            os.write(2, f"{_stop_line(where, data[0])}\n".encode())
            os._exit(128 + data[0])

    threading.Thread(target=watch, name="aif-cmab-signal-watchdog", daemon=True).start()


#: The string-hash seed of every command's process (see :func:`_run_with_fixed_hash_seed`).
HASH_SEED = "0"


def _run_with_fixed_hash_seed() -> None:
    """Run this command again, in this process, with ``PYTHONHASHSEED`` fixed, unless it is set already.

    NumPyro's ``Trace_ELBO`` adds up its sites in the order of a Python set
    of their names, and Python seeds its string hashes anew in every process,
    so the SVI back-end's programs would be traced in another order by every
    command and never found in the persistent compilation cache
    (docs/design.md, "Compiled once per machine"). A seed given by the caller
    is kept. ``os.execv`` replaces the process (same PID, same open files)
    before any work; it costs one interpreter start, about 0.1 s.
    """
    if os.environ.get("PYTHONHASHSEED") is not None or not hasattr(os, "execv") or not sys.executable:
        return
    os.environ["PYTHONHASHSEED"] = HASH_SEED
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, [sys.executable, "-m", "evaluation.cli", *sys.argv[1:]])


#: Seconds after a swallowed interruption before it is raised again in the main thread.
REDELIVERY_DELAY = 0.02


def _redeliver_swallowed_interrupts() -> None:
    """Deliver again to the main thread an interruption that Python had to swallow, instead of printing it.

    A signal's handler raises in whatever code the main thread runs next; when
    that is a garbage-collector callback or a ``__del__`` (JAX registers one,
    ``_xla_gc_callback``), Python cannot propagate the exception: it prints
    "Exception ignored ... KeyboardInterrupt" with a traceback and goes on.
    This :func:`sys.unraisablehook` raises such a ``KeyboardInterrupt`` or
    :class:`~bandits.files.Terminated` again as its signal, from a timer
    thread :data:`REDELIVERY_DELAY` s later (:func:`_thread.interrupt_main`;
    raised from the hook itself it would land in the hook), so the command
    still stops in order with its one line; every other unraisable exception
    goes to the hook that was there before. The watchdog's grace still bounds
    the stop.
    """
    import _thread
    import signal

    from bandits.files import Terminated

    previous = sys.unraisablehook

    def hook(unraisable):
        kind = unraisable.exc_type
        if kind is not None and issubclass(kind, KeyboardInterrupt | Terminated):
            signum = signal.SIGINT if issubclass(kind, KeyboardInterrupt) else signal.SIGTERM
            timer = threading.Timer(REDELIVERY_DELAY, _thread.interrupt_main, args=(signum,))
            timer.daemon = True
            timer.start()
            return
        previous(unraisable)

    sys.unraisablehook = hook


#: The signals (SIGINT, SIGTERM) the running command has received, in order (:func:`_recording`).
_RECEIVED: list = []


def _recording(handler):
    """``handler``, first noting its signal in :data:`_RECEIVED`.

    Native code that calls back into Python (MLIR's walk over a program while JAX hashes it for the
    compilation cache, for one) turns an exception raised inside the callback into an exception of its own,
    ``RuntimeError("Exception raised in callback: ... KeyboardInterrupt")``, chained to nothing. Without the
    note, a Ctrl-C that lands there ended the command as a bug, status 3 with a crash log, instead of 130
    (seen once in the suite, 2026-12-22); with it, :func:`main` knows that what went wrong came from the signal.
    """

    def record(signum, frame):
        _RECEIVED.append(signum)
        return handler(signum, frame)

    return record


def _stop_line(where: str, signum: int) -> str:
    """The one line a command stopped by SIGINT or SIGTERM prints (from the main thread or the watchdog)."""
    import signal

    what = "interrupted" if signum == signal.SIGINT else "terminated"
    return f"{where}: {what}; finished files are kept, no partial file is left"


def _stopped(where: str, signum: int, own_process: bool) -> int:
    """The command was stopped by signal ``signum``: its one line, then its status (130 or 143)."""
    _HANDLED.set()
    print(_stop_line(where, signum), file=sys.stderr)
    return _end_after_signal(128 + signum, own_process)


def _end_after_signal(status: int, own_process: bool) -> int:
    """``status`` for a caller from Python; in a process of its own, end it now with ``status``.

    The signal's exception has unwound every ``with`` and ``finally`` (the writers removed their temporary
    files, a sweep closed its cluster), but XLA's threads may still be running work the main thread dispatched
    before it: JAX dispatches asynchronously. The interpreter's normal exit would then run C++ static
    destructors under those threads, and XLA aborts ("recursive_mutex lock failed", status -6 instead of 143;
    seen once in the suite, 2026-12-22). ``os._exit`` after flushing skips only that finalisation, as the
    watchdog's exit does.
    """
    if not own_process:
        return status
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def main(argv=None) -> int:
    """Run one command; every failure is one line on stderr, never a traceback.

    Exit status: 0 done, 1 done with failed sweep cells, 2 bad input (``ValueError``,
    ``OSError``), 3 a bug (the traceback goes to a log file named in the line),
    130 Ctrl-C, 143 SIGTERM. What was finished is kept (every writer is atomic,
    :mod:`bandits.files`).
    """
    import signal

    from bandits.files import Terminated, raise_terminated

    os.environ.setdefault("MPLBACKEND", "Agg")  # the CLI writes figures to files; no window, thread-safe
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    where = f"aif-cmab {args.command}"
    own = argv is None
    _RECEIVED.clear()
    previous = signal.signal(signal.SIGTERM, _recording(raise_terminated))
    previous_int = signal.getsignal(signal.SIGINT)
    if callable(previous_int):  # Python's KeyboardInterrupt, or a caller's handler; an ignored SIGINT stays ignored
        signal.signal(signal.SIGINT, _recording(previous_int))
    if own:  # a process of its own (not a call from Python, whose signals are the caller's)
        _run_with_fixed_hash_seed()  # before any work; the new image starts with default signal handlers
        _start_signal_watchdog(where)
        _redeliver_swallowed_interrupts()
    try:
        from inference.compilation_cache import enable_compilation_cache

        enable_compilation_cache()
        return args.func(args)  # each command passes args.precision to the entry point it calls
    except KeyboardInterrupt:
        return _stopped(where, signal.SIGINT, own)
    except Terminated:
        return _stopped(where, signal.SIGTERM, own)
    except Exception as err:
        if _RECEIVED:  # raised because a signal's exception was turned into another one (see _recording)
            return _stopped(where, _RECEIVED[0], own)
        if isinstance(err, ValueError | OSError | OverflowError):
            print(f"{where}: error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", file=sys.stderr)
            return 2
        log = _write_crash_log(args.command)  # a bug: one line here, the traceback in a log file
        print(f"{where}: internal error {type(err).__name__}: {err}; traceback in {log}", file=sys.stderr)
        return 3
    finally:
        signal.signal(signal.SIGTERM, previous)
        if callable(previous_int):
            signal.signal(signal.SIGINT, previous_int)


if __name__ == "__main__":
    sys.exit(main())
