"""The README's short tour, run line by line as written, in a fresh folder (issue 40): each
line of its ``sh`` block is one command, and each must exit 0. `rbrc view` is the one line
not run: it opens a window (its own tests cover it). The OpenSees line runs where
openseespy imports, on the frame script `rbrc example new opensees-frame` ships."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.opensees_frame import opensees_works

README = Path(__file__).resolve().parents[1] / "README.md"


def tour() -> list[str]:
    text = README.read_text()
    block = text.split("## A short tour", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    return [re.sub(r"\s+#.*$", "", line).strip() for line in block.strip().splitlines()]


def test_the_tour_names_the_frame_it_imports():
    lines = tour()
    new = next(i for i, ln in enumerate(lines) if ln.startswith("rbrc example new opensees"))
    imp = next(i for i, ln in enumerate(lines) if ln.startswith("rbrc import opensees"))
    assert new < imp and "frame.py" in lines[new] and "frame.py" in lines[imp]


@pytest.mark.slow
def test_the_readme_tour_runs_as_written(tmp_path):
    rbrc = shutil.which("rbrc", path=str(Path(sys.executable).parent))
    assert rbrc, "the rbrc command is installed beside this Python"
    for line in tour():
        if line.startswith("rbrc view"):
            continue
        if line.startswith("rbrc import opensees") and opensees_works() is not None:
            pytest.skip("openseespy does not import here: the tour's last line not run")
        p = subprocess.run(["bash", "-c", line.replace("rbrc ", f"{rbrc} ", 1)],
                           cwd=tmp_path, capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, (line, p.stderr[-2000:])
    assert (tmp_path / "frame.toml").is_file()
