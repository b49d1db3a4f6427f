"""The site's tutorials (docs/tutorials/*.md) run as a reader would run them: each in a
fresh folder, its ```python blocks in one namespace and its ```sh blocks in bash, in order.
A tutorial whose code no longer works fails here, not in a reader's hands."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
BLOCK = re.compile(r"^```(python|sh)\n(.*?)^```", re.S | re.M)


def blocks(path: Path) -> list[tuple[str, str]]:
    return BLOCK.findall(path.read_text())


def test_every_tutorial_has_code_and_is_in_the_site():
    nav = (DOCS / "mkdocs.yml").read_text()
    assert len(TUTORIALS) == 4
    for t in TUTORIALS:
        assert blocks(t), t.name
        assert f"tutorials/{t.name}" in nav, t.name


@pytest.mark.slow
@pytest.mark.parametrize("path", TUTORIALS, ids=[t.stem for t in TUTORIALS])
def test_the_tutorial_runs(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bindir = str(Path(sys.executable).parent)       # the environment's `rbrc`
    env = dict(os.environ, PATH=bindir + os.pathsep + os.environ.get("PATH", ""))
    ns = {"__name__": "__tutorial__",
          "PLANT_EXAMPLE": str(DOCS / "examples" / "four-storey-system.toml.plant")}
    for i, (lang, code) in enumerate(blocks(path)):
        if lang == "python":
            exec(compile(code, f"{path.name}[{i}]", "exec"), ns)
        else:
            r = subprocess.run(["bash", "-euo", "pipefail", "-c", code], env=env,
                               capture_output=True, text=True, timeout=600)
            assert r.returncode == 0, f"{path.name} block {i}:\n{r.stdout}\n{r.stderr}"
