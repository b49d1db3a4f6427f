"""Prediction-error models of the measured-excitation likelihood (``--error-model``).

The prediction error of channel i, r_i[k] = z_i[k] - ŷ_i[k; θ], is what the model does not
explain: sensor noise, and where the model is imperfect, a smooth misfit correlated over
many samples. Treating thousands of strongly correlated residuals as independent makes a
posterior far too confident (issue 24: stiffness sds of 0.003 % on a real record).

- ``white``: r_i[k] independent N(0, σ_i²), σ_i integrated out under Jeffreys' prior:
  ln p(D|θ) = -(K_i/2) ln Σ_k r_i[k]² + const.
- ``ar:P``: r_i[k] = Σ_{j=1..P} a_ij r_i[k-j] + η_i[k], η_i[k] independent N(0, s_i²),
  conditional on each channel's first P residuals; the coefficients a_i (flat prior) and
  s_i (Jeffreys' prior) integrated out in closed form:

      ln p(D|θ) = Σ_i [ -½ ln det(X_iᵀX_i) - ((m_i - P)/2) ln RSS_i ] + const,

  with y_i the residuals from k = P on, X_i their P lagged values (m_i rows), RSS_i the
  least-squares residual of y_i on X_i. ``ar:0`` is ``white``. The coefficients and the
  innovation variance are thus identified with θ (marginally) rather than fixed.
- ``fft:LOW-HIGH`` (Hz): the frequency-domain likelihood of this field (the Bayesian FFT
  approach) over a chosen band. The residuals' discrete Fourier coefficients
  R_i(f_j) = Σ_k r_i[k] e^{−2πi jk/K} at the N_f frequencies f_j = j/(KΔt) inside the band
  are independent complex Gaussians CN(0, S_i) with one spectral level per channel (the
  asymptotic independence of a long record's Fourier coefficients, for any smooth spectrum
  taken as flat over the band); S_i integrated out under Jeffreys' prior:

      ln p(D|θ) = −N_f Σ_i ln Σ_{f_j in band} |R_i(f_j)|² + const.

  What the model cannot represent outside the band (higher modes, a sensor's own
  dynamics) then neither counts as data nor pulls θ, and the count of independent
  data is N_f per channel, not the K strongly correlated samples. Samples left out of the
  record (gaps, a transient) enter as zero residuals.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from rbrc_cosim.errors import ParameterError

MAX_AR_ORDER = 50
MIN_BAND_FREQUENCIES = 10     # Fourier coefficients in an fft band, at least
CHOICES = "'white', 'ar:P' (P = 1 to 50) or 'fft:LOW-HIGH' (Hz)"


@dataclass(frozen=True)
class ErrorModel:
    """A prediction-error model (module docstring): white, AR(``order``), or white over the
    frequency ``band`` (Hz)."""

    order: int = 0
    band: tuple[float, float] | None = None

    def __str__(self) -> str:
        if self.band is not None:
            return f"fft:{self.band[0]:g}-{self.band[1]:g}"
        return f"ar:{self.order}" if self.order else "white"

    @property
    def white(self) -> bool:
        return not self.order and self.band is None

    def bins(self, K: int, dt: float) -> np.ndarray:
        """The indices j of the K-sample record's Fourier frequencies j/(KΔt) in the band."""
        f = np.fft.rfftfreq(K, dt)
        lo, hi = self.band
        if hi > f[-1] * (1 + 1e-12):
            raise ValueError(f"the error model's band {self} reaches above the record's "
                             f"Nyquist frequency {f[-1]:g} Hz (Δt = {dt:g} s)")
        j = np.flatnonzero((f >= lo) & (f <= hi))
        if len(j) < MIN_BAND_FREQUENCIES:
            raise ValueError(f"the error model's band {self} holds {len(j)} of the record's "
                             f"Fourier frequencies (spaced {1 / (K * dt):.3g} Hz); at least "
                             f"{MIN_BAND_FREQUENCIES} are needed: widen the band or give a "
                             "longer record")
        return j


def parse_error_model(text: str) -> ErrorModel:
    """``white``, ``ar:P`` or ``fft:LOW-HIGH`` as an :class:`ErrorModel`."""
    if text == "white":
        return ErrorModel()
    m = re.fullmatch(r"fft:([^-]+)-(.+)", text or "")
    if m:
        try:
            lo, hi = float(m.group(1)), float(m.group(2))
        except ValueError:
            lo = hi = math.nan
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ParameterError("error-model", f"an fft band is LOW-HIGH in Hz with "
                                 f"0 ≤ LOW < HIGH, got '{text}'")
        return ErrorModel(band=(lo, hi))
    m = re.fullmatch(r"ar:(\d+)", text or "")
    if not m:
        raise ParameterError("error-model", f"give {CHOICES}, got '{text}'")
    p = int(m.group(1))
    if not 1 <= p <= MAX_AR_ORDER:
        raise ParameterError("error-model", f"the AR order must be 1 to {MAX_AR_ORDER}, got "
                             f"{p}")
    return ErrorModel(order=p)


def band_log_likelihood(err: np.ndarray, bins: np.ndarray, valid: np.ndarray | None = None
                        ) -> np.ndarray:
    """The frequency-domain marginal log likelihood (module docstring) of residuals ``err``
    (K, N_o, W) at the Fourier indices ``bins``: (W,)."""
    if valid is not None:
        err = np.where(valid[:, :, None], err, 0.0)
    R = np.fft.rfft(err, axis=0)[bins]                       # (N_f, N_o, W)
    sse = np.einsum("fow,fow->ow", R.real, R.real) + np.einsum("fow,fow->ow", R.imag, R.imag)
    bad = ~(sse > 0)
    return np.where(bad.any(0), -np.inf, -len(bins) * np.sum(np.log(np.where(bad, 1.0, sse)),
                                                             axis=0))


def ar_log_likelihood(err: np.ndarray, order: int, valid: np.ndarray | None = None
                      ) -> np.ndarray:
    """The marginal log likelihood (module docstring) of residuals ``err`` (K, N_o, W):
    (W,). With ``valid`` (K, N_o), a term k counts where samples k, k-1, …, k-P are all
    valid."""
    K, no, W = err.shape
    p = order
    if valid is not None:
        ok = valid.copy()
        for j in range(1, p + 1):
            ok[j:] &= valid[:-j]
        ok[:p] = False
        err = np.where(valid[:, :, None], err, 0.0)
    else:
        ok = np.zeros((K, no), bool)
        ok[p:] = True
    out = np.zeros(W)
    for i in range(no):
        rows = np.flatnonzero(ok[:, i])
        m = len(rows)
        if m <= 2 * p + 1:
            raise ParameterError("error-model", f"an AR({p}) error model needs more than "
                                 f"{2 * p + 1} usable samples per channel; channel {i + 1} "
                                 f"has {m}")
        y = err[rows, i, :]                                   # (m, W)
        X = np.stack([err[rows - j, i, :] for j in range(1, p + 1)], 1)   # (m, P, W)
        G = np.einsum("mpw,mqw->wpq", X, X)                  # XᵀX (W, P, P)
        b = np.einsum("mpw,mw->wp", X, y)                    # Xᵀy
        yy = np.einsum("mw,mw->w", y, y)
        sign, logdet = np.linalg.slogdet(G)
        a = np.linalg.solve(G, b[..., None])[..., 0]
        rss = yy - np.einsum("wp,wp->w", a, b)
        bad = (sign <= 0) | ~(rss > 0)
        ll = -0.5 * logdet - 0.5 * (m - p) * np.log(np.where(bad, 1.0, rss))
        out += np.where(bad, -np.inf, ll)
    return out


def residual_autocorrelation(r: np.ndarray, lags=(1, 10)) -> np.ndarray:
    """ρ(lag) of each channel's residual series r (K, N_o): (N_o, len(lags))."""
    r = r - r.mean(0)
    var = np.sum(r**2, 0)
    return np.array([[np.sum(r[lag:, i] * r[:-lag, i]) / var[i] if var[i] > 0 else 0.0
                      for lag in lags] for i in range(r.shape[1])])
