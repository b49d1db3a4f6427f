"""One temporary folder per command, shared by the processes it starts.

Each process keeps what it extracts (FMUs, SSP archives) in a folder of its own, removed
when it exits. A worker process that is killed (SIGTERM to the terminal's process group,
a crash) runs no exit handler; so a worker's folder is made inside its parent's, whose
path the parent passes down in ``RBRC_SCRATCH``, and the command's own exit removes the
lot. Only a command killed outright (SIGKILL) leaves its folder in TMPDIR.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

ENV = "RBRC_SCRATCH"
_ROOT: list[str] = []


def root() -> str:
    """This process's folder (made on first use, removed at exit), inside the parent
    command's folder when there is one."""
    if not _ROOT:
        parent = os.environ.get(ENV)
        inside = parent if parent and os.path.isdir(parent) else None
        folder = tempfile.mkdtemp(prefix="rbrc-fmus-", dir=inside)
        _ROOT.append(folder)
        atexit.register(shutil.rmtree, folder, True)
        os.environ[ENV] = folder            # for the processes this one starts
    return _ROOT[0]
