"""Nothing half-written: files are written to a temporary name beside the target and
renamed into place only when complete."""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import shutil
import stat
import tempfile
from pathlib import Path


def _special(target: Path) -> bool:
    """An existing file that is not a regular file or a folder: a device, a FIFO, a
    socket (after following symbolic links)."""
    try:
        mode = target.stat().st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def writable_problem(target: str | Path) -> str | None:
    """Why ``target`` could not be written as a file, or None if it can: checked before
    long work, so a result is not lost at the end. The folder may not exist yet (it is
    created); the nearest existing ancestor must be a folder in which a file can really
    be made (tried: ``os.access`` says yes to root on /proc). An existing character
    device (``/dev/null``, ``/dev/stdout``) is written in place (:func:`atomic_path`) and
    must be writable; a FIFO must have a reader now (writing into one without would
    block forever); a block device or a socket is refused."""
    target = Path(target)
    if target.is_dir():
        return f"'{target}' is a directory, not a file"
    if _special(target):
        mode = target.stat().st_mode
        if not (stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)):
            return f"cannot write '{target}': it is neither a file nor a device or FIFO"
        if not os.access(target, os.W_OK):
            return f"cannot write '{target}': permission denied"
        if stat.S_ISFIFO(mode):
            return _no_reader(target)
        return None
    real = Path(os.path.realpath(target))        # a symbolic link: where it points
    parent = real.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot write '{target}': '{parent}' is not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".rbrc-probe-", dir=parent)
    except OSError as e:
        return f"cannot write '{target}': the folder '{parent}' does not take new files " \
               f"({e.strerror or e})"
    os.close(fd)
    os.unlink(probe)
    return None


_HELD: dict[str, int] = {}      # FIFOs' write ends, opened when checked, used when written
READER_WAIT = 2.0               # s a FIFO's reader may take to come (`rbrc … & cat pipe`)


def _no_reader(fifo: Path) -> str | None:
    """Why ``fifo`` cannot be written: no process has it open for reading, nor opens it
    within :data:`READER_WAIT` (a non-blocking open for writing fails with ENXIO instead
    of waiting forever). The write end opened is kept for the write: closing it would
    give the reader its end of file."""
    import time
    key = os.path.realpath(fifo)
    if key in _HELD:
        return None
    deadline = time.monotonic() + READER_WAIT
    while True:
        try:
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
            break
        except OSError as e:
            if e.errno != errno.ENXIO:
                return f"cannot write '{fifo}': {e.strerror or e}"
            if time.monotonic() > deadline:
                return f"cannot write '{fifo}': it is a FIFO that no process is reading " \
                       f"(none came in {READER_WAIT:g} s: start the reader first, or give " \
                       "a file)"
            time.sleep(0.02)
    os.set_blocking(fd, True)
    _HELD[key] = fd
    return None


def _sink(target: Path):
    """The open file a finished output is copied into, in place."""
    if stat.S_ISFIFO(target.stat().st_mode):
        why = _no_reader(target)
        if why is not None:
            raise OSError(errno.ENXIO, why.split(": ", 1)[1], str(target))
        return os.fdopen(_HELD.pop(str(target)), "wb")
    return open(target, "wb")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:        # someone else's process
        return True
    return True


def remove_stale(target: Path) -> list[Path]:
    """Remove the temporary files of earlier writes to ``target`` whose process is gone
    (killed mid-write: nothing else removes them). Ours are named
    ``.NAME.PID.XXXXXXXX.tmp``."""
    removed = []
    for p in target.parent.glob(f".{glob.escape(target.name)}.*.tmp"):
        parts = p.name[len(target.name) + 2:].split(".")
        if len(parts) == 3 and parts[0].isdigit() and not _alive(int(parts[0])):
            with contextlib.suppress(OSError):
                p.unlink()
                removed.append(p)
    return removed


@contextlib.contextmanager
def atomic_path(target: str | Path):
    """Yield a temporary path in the target's folder; on success rename it to ``target``,
    on failure remove it. The file gets the mode a new file gets under the user's umask
    (``mkstemp`` creates it 0600); stale temporary files of killed writes to the same
    target are removed first.

    A symbolic link is followed: the file it points to is replaced, the link stays. A
    target that exists and is not a regular file (``/dev/null``, ``/dev/stdout``, a FIFO)
    is never renamed over: the finished file is copied into it in place."""
    target = Path(os.path.realpath(target))
    if _special(target):
        with _in_place(target) as tmp:
            yield tmp
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp",
                               dir=target.parent)
    os.close(fd)
    try:
        with _naming(target, tmp):
            yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextlib.contextmanager
def _naming(target: Path, tmp: str):
    """A write to ``tmp`` that fails (a full disk, a file size limit) names the output the
    user gave, not our temporary name."""
    try:
        yield
    except OSError as e:
        if e.filename is None or str(e.filename) == tmp:
            raise OSError(e.errno, e.strerror, str(target)) from None
        raise


@contextlib.contextmanager
def _in_place(target: Path):
    from rbrc_cosim.scratch import root
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=root())
    os.close(fd)
    try:
        with _naming(target, tmp):
            yield tmp
        try:
            with open(tmp, "rb") as src, _sink(target) as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
        except OSError as e:          # /dev/full: ENOSPC, named by the target
            raise OSError(e.errno, e.strerror, str(target)) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
