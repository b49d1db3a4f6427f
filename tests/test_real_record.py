"""Real records (issue 24).

The first: the Great Western Savings building, Berkeley, in the M4.4 of 2018-01-04 (USGS
NSMP station 1103; ``tests/data/nsmp1103/README.md``).

The 12-storey shear model (one stiffness scale s, modal ζ₁–ζ₃) is identified from the
basement, 4th-floor and roof accelerations with the frequency-domain error model over
0.5–8 Hz, at the record's own 200 Hz and resampled by the lab reader to 100 Hz. Claims:

- s agrees between the two rates within one combined posterior sd (the white error model
  let resampling move a real record's stiffnesses by 1.5–3 sd);
- the identified first frequency lies within two of the transfer function's frequency
  steps (0.049 Hz each) of the record's roof/base peak;
- the predictive check says what the model misses: the shear chain's higher modes do not
  fit (their damping runs above 1), and the in-band residual spectrum is not flat.

The second: a three-storey steel frame on a mini shake table under the Northridge record
(``tests/data/shaketable3/README.md``), at 120 and 60 Hz: the tests at the end.
"""
import shutil

import numpy as np
import pytest

from pathlib import Path

from scipy import signal

from identification.identify import identify
from identification.posterior import modal_frequencies
from rbrc_cosim.model.loading import load_problem
from identification.settings import Emcee

HERE = Path(__file__).parent / "data" / "nsmp1103"

pytestmark = pytest.mark.slow


def _at_two_rates(folder: Path, csv: str, problem: str, dts: tuple[str, str],
                  error_model: str, tmp_path: Path, held: bool = False) -> dict:
    """{dt line: (problem, identification)} of ``csv`` (and its column mapping) in
    ``folder`` at the problem's own Δt (``dts[0]``, as the file has it) and at ``dts[1]``
    (the same file, resampled by the lab reader); ``held``: the mapping says the
    excitation was held over each step."""
    stem = Path(csv).stem
    shutil.copy(folder / csv, tmp_path / csv)
    mapping = (folder / f"{stem}.columns.toml").read_text()
    (tmp_path / f"{stem}.columns.toml").write_text(
        ('excitation = "held"\n' if held else "") + mapping)
    (tmp_path / "other.toml").write_text((folder / problem).read_text()
                                         .replace(dts[0], dts[1], 1))
    out = {}
    for dt, path in zip(dts, (folder / problem, tmp_path / "other.toml")):
        p = load_problem(path)
        out[dt] = (p, identify(p, tmp_path / csv, error_model=error_model,
                               sampler=Emcee(walkers=16, steps=400), seed=0))
    return out


def _transfer(path: Path, base: str, top: str, nperseg: int):
    """(frequencies, |H₁|) of top over base: cross-spectrum over base spectrum (Welch)."""
    t = np.genfromtxt(path, delimiter=",", names=True, skip_header=1)
    fs = (len(t) - 1) / (t["t_s"][-1] - t["t_s"][0])
    f, pxy = signal.csd(t[base], t[top], fs=fs, nperseg=nperseg)
    _, pxx = signal.welch(t[base], fs=fs, nperseg=nperseg)
    return f, np.abs(pxy / pxx)


def test_the_real_record_gives_one_posterior_at_both_rates_and_its_first_mode(tmp_path):
    out = {}
    for dt, (p, ident) in _at_two_rates(HERE, "berkeley-2018.csv", "building.toml",
                                        ("dt = 0.005", "dt = 0.01"), "fft:0.5-8",
                                        tmp_path).items():
        s = ident.posterior["s"].values.ravel()
        f1 = modal_frequencies(p, ident.posterior, modes=1, n=100)[:, 0]
        out[dt] = (s.mean(), s.std(), f1.mean(), ident.predictive[0])
    (m2, s2, f2, c2), (m1, s1, f1, c1) = out["dt = 0.005"], out["dt = 0.01"]
    assert abs(m2 - m1) <= np.hypot(s2, s1), out
    # the record's first peak: |roof/base cross-spectrum over base spectrum| in 0.8-2 Hz
    f, H = _transfer(HERE / "berkeley-2018.csv", "base_171", "roof_171", 4096)
    band = (f > 0.8) & (f < 2.0)
    peak = f[band][np.argmax(H[band])]
    for f in (f1, f2):
        assert abs(f - peak) <= 2 * 200 / 4096, (f, peak)
    for c in (c1, c2):
        assert not c["passed"] and any("not flat" in w for w in c["warnings"]), c


def test_the_rising_class_spreads_the_modes_as_the_record_does():
    """The second class's storey stiffness rises with height: at its nominal θ its
    frequency ratios f₂/f₁ and f₃/f₁ lie above the uniform chain's (2.98, 4.92), towards
    the record's 3.11 and 5.07; the uniform chain's f₁ is the record's 1.27 Hz."""
    from rbrc_cosim.model.parameters import parameter_values
    from rbrc_cosim.model.plant import modal_properties, structure_mck
    ratios = {}
    for name in ("building.toml", "building-rising.toml"):
        p = load_problem(HERE / name)
        M, C, K, _ = structure_mck(p, parameter_values(p, "nominal"), with_amd=False)
        hz, _ = modal_properties(M, C, K)
        ratios[name] = (hz[0], hz[1] / hz[0], hz[2] / hz[0])
    assert abs(ratios["building.toml"][0] - 1.27) < 1e-3
    assert ratios["building.toml"][1] == pytest.approx(2.98, abs=0.01)
    assert ratios["building-rising.toml"][1] > 3.0 and ratios["building-rising.toml"][2] > 5.0
    assert load_problem(HERE / "building-rising.toml").uncertain[:2] == ["s", "t"]


SHAKE = Path(__file__).parent / "data" / "shaketable3"


def _shake_posteriors(tmp_path, held: bool):
    """k₁, k₂, k₃ (mean, sd) and the frequencies and check of the frame at 120 and 60 Hz."""
    runs = _at_two_rates(SHAKE, "flexible-northridge.csv", "frame.toml",
                         ("dt = 0.008333", "dt = 0.016666"), "fft:1-20", tmp_path, held)
    out = {}
    for rate, (p, ident) in zip(("120", "60"), runs.values()):
        k = np.stack([ident.posterior[f"k_{i}"].values.ravel() for i in (1, 2, 3)], 1)
        f = modal_frequencies(p, ident.posterior, n=100)
        out[rate] = (k.mean(0), k.std(0), f.mean(0), ident.predictive[0])
    return out


def _peaks():
    f, H = _transfer(SHAKE / "flexible-northridge.csv", "table", "floor_3", 2048)
    return [f[b][np.argmax(H[b])] for b in ((f > 2) & (f < 6), (f > 9) & (f < 13),
                                            (f > 13) & (f < 20))], f[1] - f[0]


def test_the_shake_table_record_gives_one_posterior_at_both_rates(tmp_path):
    """The mini shake table's frame (tests/data/shaketable3), its excitation replayed as
    sampled: every storey stiffness agrees between 120 and 60 Hz within one combined sd;
    the first two frequencies lie within two frequency steps of the record's peaks
    (3.69, 11.13 Hz); the predictive check says what the model misses (the residual
    spectrum is not flat: the third mode at 14.8 Hz, the record's strongest third peak at
    16.6 Hz)."""
    out = _shake_posteriors(tmp_path, held=False)
    (m1, s1, f1, c1), (m2, s2, f2, c2) = out["120"], out["60"]
    assert np.all(np.abs(m1 - m2) <= np.hypot(s1, s2)), out
    peaks, step = _peaks()
    for f in (f1, f2):
        assert np.all(np.abs(f[:2] - peaks[:2]) <= 2 * step), (f, peaks)
    for c in (c1, c2):
        assert not c["passed"] and any("not flat" in w for w in c["warnings"]), c


def test_the_shake_table_record_held_moves_with_the_rate(tmp_path):
    """The same record with its excitation held over each step (the old replay): the
    half-step lag is twice as long at 60 Hz as at 120, and a storey stiffness moves by
    more than three combined sds between the rates."""
    out = _shake_posteriors(tmp_path, held=True)
    (m1, s1, _, _), (m2, s2, _, _) = out["120"], out["60"]
    assert np.max(np.abs(m1 - m2) / np.hypot(s1, s2)) > 3, out
