"""Atomic writes: nothing half-written, and the file's mode is the umask's, not 0600."""
import os
import stat

import pytest

from rbrc_cosim.io.atomic import atomic_path


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_file_gets_the_umask_mode(tmp_path, umask):
    old = os.umask(umask)
    try:
        target = tmp_path / "out.txt"
        with atomic_path(target) as tmp:
            with open(tmp, "w") as f:
                f.write("x")
        reference = tmp_path / "plain.txt"
        reference.write_text("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert stat.S_IMODE(target.stat().st_mode) == stat.S_IMODE(reference.stat().st_mode)


def test_a_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            open(tmp, "w").write("half")
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
