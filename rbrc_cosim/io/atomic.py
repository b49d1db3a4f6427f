"""Nothing half-written: files are written to a temporary name beside the target and
renamed into place only when complete."""

from __future__ import annotations

import contextlib
import glob
import os
import tempfile
from pathlib import Path


def writable_problem(target: str | Path) -> str | None:
    """Why ``target`` could not be written as a file, or None if it can: checked before
    long work, so a result is not lost at the end. The folder may not exist yet (it is
    created); the nearest existing ancestor must be a writable folder."""
    target = Path(target)
    if target.is_dir():
        return f"'{target}' is a directory, not a file"
    parent = target.parent if str(target.parent) else Path(".")
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot write '{target}': '{parent}' is not a directory"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot write '{target}': the folder '{parent}' is not writable"
    return None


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
    target are removed first."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp",
                               dir=target.parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
