"""The ``rbrc`` group and what every command shares: user errors (exit code 2, one line,
no traceback), internal errors (exit code 1, one line; ``--debug`` or ``RBRC_DEBUG=1``
shows the traceback), and the mapping of a library parameter named in an error to the
command's own flag."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import warnings

import click

from rbrc_cosim.errors import ParameterError, ProblemError
from rbrc_cosim.parallel import computing

INTERRUPTED = 130
TERMINATED = 143           # 128 + SIGTERM, as a shell reports a process SIGTERM ended


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is: the command cleans up and exits (143)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def handle_sigterm() -> None:
    """SIGTERM raises :class:`Terminated` in the main thread (the CLI's entry point), and
    an interrupt that Python would swallow is delivered again (:func:`_redeliver`)."""
    import signal
    signal.signal(signal.SIGTERM, _on_sigterm)
    sys.unraisablehook = _redeliver


def _redeliver(unraisable) -> None:
    """Python cannot raise an exception out of a garbage-collector callback or a
    ``__del__``: it prints "Exception ignored in: ..." and goes on. A Ctrl-C or SIGTERM
    that arrives while one runs (Dask's client has a gc callback) was thus lost, and the
    study ran to its end (seen in CI, 2026-12-17). Here it is signalled again, so that the
    main thread raises it once this hook has returned (a moment later, from a thread: a
    signal sent from inside the hook would be raised in it, and lost again), with nothing
    printed. One that lands in a callback again comes back here, and is sent again."""
    import signal
    import threading
    e = unraisable.exc_value
    if isinstance(e, KeyboardInterrupt):
        signum = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
        # to the main thread itself: a process-wide kill may land in the timer thread,
        # which leaves a main thread blocked in a wait asleep
        t = threading.Timer(0.01, signal.pthread_kill, (threading.main_thread().ident, signum))
        t.daemon = True
        t.start()
        return
    sys.__unraisablehook__(unraisable)


class UserError(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"error: {self.format_message()}", err=True)


class InternalError(click.ClickException):
    exit_code = 1

    def show(self, file=None):
        click.echo(f"internal error: {self.format_message()} (this is a bug; run with --debug "
                   "or RBRC_DEBUG=1 to see the traceback)", err=True)


def flag_message(e: ProblemError, command: click.Command | None) -> str:
    """The error's message, prefixed by the command's flag where it names a parameter the
    command has an option for (``walkers`` → ``--walkers``)."""
    if isinstance(e, ParameterError) and command is not None:
        for p in command.params:
            if isinstance(p, click.Option) and p.name == e.parameter:
                return f"{next(o for o in p.opts if o.startswith('--'))}: {e}"
    return str(e)


def os_message(e: OSError) -> str:
    """One line for a file the user named that cannot be read or written."""
    what = e.strerror or str(e)
    return f"{what}: '{e.filename}'" if e.filename else what


def _asks_for_help(e: click.UsageError) -> bool:
    """A group called without a command: click shows its help (not an error line)."""
    return type(e).__name__ == "NoArgsIsHelpError"


def debugging(ctx: click.Context) -> bool:
    root = ctx.find_root()
    return bool((root.params or {}).get("debug")) or os.environ.get("RBRC_DEBUG", "") not in (
        "", "0")


class _ToStderr(logging.Handler):
    """The package's warnings (an FMU's fmi2Warning, ...) as ``warning: …`` lines on the
    command's stderr."""

    def emit(self, record):
        click.echo(f"warning: {record.getMessage()}", err=True)


def _show_warnings() -> None:
    log = logging.getLogger("rbrc_cosim")
    if not any(isinstance(h, _ToStderr) for h in log.handlers):
        log.addHandler(_ToStderr(logging.WARNING))
        log.propagate = False


@contextlib.contextmanager
def _arithmetic_warnings_held(ctx: click.Context):
    """numpy's and scipy's RuntimeWarnings (an overflow, an invalid value) held until the
    command ends: shown after a result, dropped before a one-line error (which says what
    was wrong; the warnings only said where the arithmetic noticed), shown with --debug.
    Other warnings pass at once."""
    held = []
    with warnings.catch_warnings():
        show = warnings.showwarning

        def hold(message, category, *args, **kwargs):
            if issubclass(category, RuntimeWarning) and not debugging(ctx):
                held.append((message, category, *args))
            else:
                show(message, category, *args, **kwargs)
        warnings.showwarning = hold
        ok = False
        try:
            yield
            ok = True
        except click.exceptions.Exit as e:
            ok = e.exit_code == 0
            raise
        except SystemExit as e:
            ok = e.code in (0, None)
            raise
        finally:
            for w in held if ok else ():
                show(*w)


def no_clobber(ctx: click.Context) -> None:
    """An output never replaces an input of the same command (``rbrc export plant mine.toml
    --out mine.toml``): every file-output option's path against every other argument or
    option that names an existing file."""
    from rbrc_cosim.cli.options import OutputFile
    outputs, inputs = [], []
    for p in ctx.command.params:
        value = ctx.params.get(p.name)
        values = value if isinstance(value, (tuple, list)) else (value,)
        for v in values:
            if not isinstance(v, str) or not v:
                continue
            (outputs if isinstance(p.type, OutputFile) else inputs).append((p, v))
    for po, out in outputs:
        if not os.path.isfile(out):
            continue
        for pi, given in inputs:
            if os.path.isfile(given) and os.path.samefile(out, given):
                raise UserError(f"{_flag(po)} '{out}' is also this command's input "
                                f"({_flag(pi)}); an output never replaces an input: write "
                                "it elsewhere")


def _flag(p: click.Parameter) -> str:
    if isinstance(p, click.Option):
        return next((o for o in p.opts if o.startswith("--")), p.opts[0])
    return p.human_readable_name


class Command(click.Command):
    def invoke(self, ctx):
        no_clobber(ctx)
        return super().invoke(ctx)


class Group(click.Group):
    command_class = Command

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as e:          # the group's own options, e.g. --bogus
            if _asks_for_help(e):
                raise
            raise UserError(f"{e.format_message()} (see '{info_name} --help')") from None

    def invoke(self, ctx):
        _show_warnings()
        if ctx.parent is None:
            with _arithmetic_warnings_held(ctx):
                return self._invoke(ctx)
        return self._invoke(ctx)

    def _invoke(self, ctx):
        try:
            with computing():
                return super().invoke(ctx)
        except ProblemError as e:
            sub = ctx.command.get_command(ctx, ctx.invoked_subcommand) \
                if ctx.invoked_subcommand else None
            raise UserError(flag_message(e, sub)) from None
        except click.UsageError as e:        # one line, like every other user error
            if _asks_for_help(e):
                raise
            cmd = ctx.command_path + (f" {ctx.invoked_subcommand}" if ctx.invoked_subcommand
                                      else "")
            raise UserError(f"{e.format_message()} (see '{cmd} --help')") from None
        except (click.ClickException, click.exceptions.Exit, click.Abort, SystemExit):
            raise
        except BrokenPipeError:          # `rbrc … | head`: the reader has gone
            sys.stdout = open(os.devnull, "w")
            ctx.exit(0)
        except OSError as e:
            if debugging(ctx):
                raise
            raise UserError(os_message(e)) from None
        except KeyboardInterrupt as e:
            if ctx.parent is not None or debugging(ctx):
                raise
            term = isinstance(e, Terminated)
            click.echo("terminated" if term else "interrupted", err=True)
            ctx.exit(TERMINATED if term else INTERRUPTED)
        except Exception as e:
            if ctx.parent is not None or debugging(ctx):
                raise
            raise InternalError(f"{type(e).__name__}: {e}") from None


@click.group(cls=Group)
@click.version_option(package_name="rbrc-cosim")
@click.option("--debug", is_flag=True, help="show the traceback of an internal error")
def cli(debug):
    """Reliability-based robust control of uncertain structures (Yuen & Beck 2003)."""


def bar(desc: str, unit: str, total=None, quiet: bool = False):
    """A progress bar on stderr; where stderr is not a terminal (a log file, CI), a line
    every :data:`LOG_EVERY` seconds instead; none when printing JSON."""
    if not quiet and not sys.stderr.isatty():
        return LogLines(desc, unit, total)
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=quiet)


LOG_EVERY = 5.0    # s between progress lines on a stderr that is not a terminal
PROGRESS_LINE = r"^[^:]+: \d+(/\d+)? \S+( \(\d+ %\))?, \d+ s$"   # a LogLines line


def is_progress_line(line: str) -> bool:
    """Whether a line of stderr is a :class:`LogLines` progress line (not a message)."""
    import re
    return re.match(PROGRESS_LINE, line.strip()) is not None


class LogLines:
    """Progress as plain lines, for a stderr that is a file or a pipe: tqdm's carriage
    returns would pile up in it. ``update(n)`` as tqdm's; a line at most every
    :data:`LOG_EVERY` seconds, and one at the end where any was written."""

    def __init__(self, desc: str, unit: str, total=None, every: float = LOG_EVERY):
        import time
        self.desc, self.unit, self.total, self.every = desc, unit.strip(), total, every
        self.n, self._clock = 0, time.monotonic
        self._start = self._last = self._clock()
        self._said = False

    def update(self, n: int = 1) -> None:
        self.n += n
        now = self._clock()
        if now - self._last >= self.every:
            self._last = now
            self._say(now)

    def _say(self, now) -> None:
        done = (f"{self.n}/{self.total} {self.unit} ({100 * self.n / self.total:.0f} %)"
                if self.total else f"{self.n} {self.unit}")
        print(f"{self.desc}: {done}, {now - self._start:.0f} s", file=sys.stderr, flush=True)
        self._said = True

    def close(self) -> None:
        if self._said:
            self._say(self._clock())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if exc[0] is None:
            self.close()
        return False
