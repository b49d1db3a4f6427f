"""The posterior predictive check every identification reports (issue 24).

With posterior draws θ_d: the prediction ŷ(θ_d) of every measured channel, its mean and
spread, and the residuals at the posterior mean. Reported per channel:

- the residuals' autocorrelation at lags 1 and 10 (white errors: near 0);
- with an AR(P) error model, the autocorrelation of the AR fit's innovations at lag 1;
- the fraction of the measured samples inside the 95 % predictive band, ŷ's mean ±
  1.96 √(Var_d ŷ + σ²), σ² the residuals' mean square (the prediction error's marginal
  variance under either error model).

The check fails, with a warning naming the channel, where a white error model meets
residuals with |ρ(1)| > 0.5 (the posterior treats correlated errors as independent: too
narrow), where an AR model's innovations keep |ρ(1)| > 0.5 (the order is too low), or where
fewer than 90 % of the samples lie in the band.

With the frequency-domain error model (``fft:LOW-HIGH``) the same questions are asked of
the Fourier coefficients inside the band, since outside it the model is not asked to fit:
the fraction of the measured in-band power the model explains (1 − Σ|R|²/Σ|Z|²); the
fraction of in-band frequencies whose measured coefficient lies in the 95 % predictive band
(|Z − mean Ŷ|² ≤ 3.0 (Var_d Ŷ + S), S the residuals' mean power: −ln 0.05 = 3.0 for a
complex Gaussian's |·|²/variance); and the residual's power in each quarter of the band over
its mean (the likelihood takes one level for the band; a quarter more than 3 times off it
fails the check: narrow the band).
"""

from __future__ import annotations

import numpy as np

from .error_models import residual_autocorrelation

DRAWS = 40
MAX_RHO = 0.5
MIN_COVERAGE = 0.90
MAX_LEVEL_RATIO = 3.0      # a band quarter's residual power over the band's mean, at most
EXP_95 = -np.log(0.05)     # |X|²/Var of a complex Gaussian: P(|X|² > 3.0 Var) = 0.05


def predictive_check(likelihood, theta_draws: np.ndarray) -> dict:
    """The check (module docstring) of one record's measured-excitation likelihood, from
    posterior draws (n, N_θ)."""
    idx = np.linspace(0, len(theta_draws) - 1, min(DRAWS, len(theta_draws))).round()
    draws = theta_draws[idx.astype(int)]
    data = likelihood.data
    z = data.measurement
    valid = data.valid if data.valid is not None else np.ones_like(z, bool)
    pred = likelihood.predict(np.vstack([theta_draws.mean(0)[None], draws]))
    mean_pred, spread = pred[1:].mean(0), pred[1:].var(0)
    r = np.where(valid, z - pred[0], 0.0)
    sigma2 = np.sum(r**2, 0) / valid.sum(0)
    rho = residual_autocorrelation(r)
    inside = (np.abs(z - mean_pred) <= 1.96 * np.sqrt(spread + sigma2)) & valid
    coverage = inside.sum(0) / valid.sum(0)
    if getattr(likelihood, "bins", None) is not None:
        return _band_check(likelihood, z, valid, pred, rho)
    order = getattr(likelihood, "order", 0)
    innov = None
    if order:
        innov = []
        for i in range(z.shape[1]):
            x = r[:, i]
            X = np.stack([x[order - j:len(x) - j] for j in range(1, order + 1)], 1)
            y = x[order:]
            a = np.linalg.lstsq(X, y, rcond=None)[0]
            innov.append(float(residual_autocorrelation((y - X @ a)[:, None], (1,))[0, 0]))
    warnings = []
    for i, s in enumerate(data.sensors):
        if not order and abs(rho[i, 0]) > MAX_RHO:
            warnings.append(f"posterior predictive check: the residuals of {s} are correlated "
                            f"(ρ(1) = {rho[i, 0]:.2f}, ρ(10) = {rho[i, 1]:.2f}); the white "
                            "error model takes them as independent, so the posterior is too "
                            "narrow: try --error-model ar:2")
        if innov is not None and abs(innov[i]) > MAX_RHO:
            warnings.append(f"posterior predictive check: the AR({order}) innovations of {s} "
                            f"are still correlated (ρ(1) = {innov[i]:.2f}): raise the order")
        if coverage[i] < MIN_COVERAGE:
            warnings.append(f"posterior predictive check: {100 * coverage[i]:.0f} % of {s}'s "
                            "samples lie in the 95 % predictive band")
    return {"sensors": list(data.sensors), "error_model": f"ar:{order}" if order else "white",
            "autocorrelation_lag1": rho[:, 0].tolist(), "autocorrelation_lag10":
            rho[:, 1].tolist(), "innovation_autocorrelation_lag1": innov,
            "coverage_95": coverage.tolist(), "passed": not warnings, "warnings": warnings}


def _band_check(likelihood, z, valid, pred, rho) -> dict:
    """The check of a frequency-domain posterior (module docstring): pred (1 + draws, K,
    N_o), the posterior mean's first."""
    bins, data = likelihood.bins, likelihood.data
    Z = np.fft.rfft(np.where(valid, z, 0.0), axis=0)[bins]              # (N_f, N_o)
    Y = np.fft.rfft(np.where(valid[None], pred, 0.0), axis=1)[:, bins]  # (1 + D, N_f, N_o)
    R = Z - Y[0]
    S = np.mean(np.abs(R) ** 2, 0)
    explained = 1 - np.sum(np.abs(R) ** 2, 0) / np.sum(np.abs(Z) ** 2, 0)
    spread = np.var(Y[1:], 0)                  # Var of the complex coefficient over draws
    inside = np.abs(Z - Y[1:].mean(0)) ** 2 <= EXP_95 * (spread + S)
    coverage = inside.mean(0)
    quarters = np.array_split(np.abs(R) ** 2, 4, axis=0)
    levels = np.stack([q.mean(0) for q in quarters], 1) / S[:, None]     # (N_o, 4)
    warnings = []
    for i, s in enumerate(data.sensors):
        bad = levels[i][(levels[i] > MAX_LEVEL_RATIO) | (levels[i] < 1 / MAX_LEVEL_RATIO)]
        if bad.size:
            warnings.append(f"posterior predictive check: the residual spectrum of {s} is "
                            f"not flat over the band {likelihood.error} (quarter levels "
                            f"{', '.join(f'{v:.2g}' for v in levels[i])} of its mean); the "
                            "likelihood takes one level for the band: narrow it")
        if coverage[i] < MIN_COVERAGE:
            warnings.append(f"posterior predictive check: {100 * coverage[i]:.0f} % of {s}'s "
                            "in-band Fourier coefficients lie in the 95 % predictive band")
    return {"sensors": list(data.sensors), "error_model": str(likelihood.error),
            "autocorrelation_lag1": rho[:, 0].tolist(), "autocorrelation_lag10":
            rho[:, 1].tolist(), "innovation_autocorrelation_lag1": None,
            "band_power_explained": explained.tolist(),
            "band_level_quarters": levels.tolist(),
            "coverage_95": coverage.tolist(), "passed": not warnings, "warnings": warnings}
