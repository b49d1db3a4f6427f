"""A placeholder cannot pass silently (issue 40): a problem file whose values are marked
``# ASSUMED`` says which and where on every command that reads it; a design whose
P(F|Θ) is 0.5 or more says which quantity fails at which threshold against its σ at the
start; the import writes its thresholds at 4 σ of the uncontrolled response."""

import re

import pytest
from click.testing import CliRunner

from rbrc_cosim.cli import cli
from rbrc_cosim.model.loading import placeholders
from tests.opensees_frame import opensees_works

MARKED = """dt = 0.01        # ASSUMED: the controller's sampling interval (s)
duration = 20.0
# ASSUMED: Rayleigh damping
damping = { kind = "rayleigh" }
[amd]
mass_ratio = 0.01    # ASSUMED
# a comment that names ASSUMED in passing
[[quantities]]
threshold = 1.0
[[quantities]]
threshold = 2.0   # ASSUMED (m)
"""


def test_the_marked_values_are_named_with_their_lines():
    assert placeholders(MARKED) == ["dt (line 1)", "damping (line 4)",
                                    "amd.mass_ratio (line 6)",
                                    "quantities[2].threshold (line 11)"]


@pytest.mark.skipif(opensees_works() is not None, reason="openseespy does not import here")
def test_an_imported_problem_names_its_placeholders_and_explains_a_likely_failure(tmp_path):
    from rbrc_cosim.model.generate import opensees_frame_script, opensees_groups
    (tmp_path / "frame.py").write_text(opensees_frame_script(3, 1))
    r = CliRunner().invoke(cli, ["import", "opensees", str(tmp_path / "frame.py"),
                                 *[f"--group={g}" for g in opensees_groups(3, 1)],
                                 "--sensor", "301.ux", "--out", str(tmp_path / "f")])
    assert r.exit_code == 0, r.output
    text = (tmp_path / "f.toml").read_text()
    sigmas = re.findall(r"threshold = (\S+)   # ASSUMED: 4 × its σ .*\((\S+) m\)", text)
    assert len(sigmas) == 4                      # three drifts and the stroke
    for b, s in sigmas:
        assert abs(float(b) - 4 * float(s)) <= 1e-3 * float(b)
    r = CliRunner().invoke(cli, ["evaluate", str(tmp_path / "f.toml"), "-c", "passive"])
    assert r.exit_code == 0
    warning = r.stderr.splitlines()[0]
    assert "marked ASSUMED" in warning and "dt (line 5)" in warning
    assert "quantities[1].threshold" in warning
    # thresholds at a fifth of σ: every gain fails, and the design says why
    (tmp_path / "g.toml").write_text(re.sub(r"threshold = (\S+)   # ASSUMED: 4 ×",
                                            lambda m: f"threshold = {float(m[1]) / 20:.4g}"
                                            "   # ASSUMED: 0.2 ×", text))
    r = CliRunner().invoke(cli, ["design", str(tmp_path / "g.toml"), "-c", "C1",
                                 "--starts", "1"])
    assert r.exit_code == 0, r.output
    why = [ln for ln in r.stderr.splitlines() if "P(F|Θ) =" in ln]
    assert why and "≥ 0.5" in why[0] and "at the start (zero gains, nominal θ)" in why[0]
    assert re.search(r"drift_\d has σ = \S+ against its threshold \S+ \(0\.2\d σ", why[0])
    assert "values are still marked ASSUMED" in why[0]
