"""Statistics of the diagnosis: fit %, residual whiteness, correlations and the selection criterion.

* ``fit_percent``: contract §5, 100·(1 − ‖y − ŷ‖/‖y − mean(y)‖), pure simulation.
* ``acf``/``ccf``: sample auto-/cross-correlation (normalised, biased estimator as in Ljung's
  System Identification, ch. 16), with the 99 % bound 2.576/√N for a white residual.
* ``ljung_box``: Q = N(N+2) Σ_{k=1..h} ρ_k²/(N−k), chi-square with h degrees of freedom.
* ``effective_samples``: N·(1 − ρ1)/(1 + ρ1), the sample size of an AR(1) residual with lag-one
  correlation ρ1 (clipped to [N/100, N]); the criterion counts it instead of N so a coloured
  residual does not make every small improvement look significant.
* ``criterion``: BIC on held-out data with a Gaussian likelihood per output,
  Σ_o n_eff,o·ln(RSS_o/N_o) + k·ln(Σ n_eff,o). Lower is better.
* ``ccf_bound``: the bound of |r_ue(k)| that allows for the colour of both series and for testing
  many lags at once. Under independence, Var r_ue(k) ≈ (1/N) Σ_j ρ_u(j) ρ_e(j) (Bartlett 1935; Box,
  Jenkins & Reinsel, *Time Series Analysis*, §11.1.3), summed here with a Bartlett taper; the
  quantile is Bonferroni's over all lags, inputs and outputs tested. The white-noise bound 2.576/√N
  is far too tight for a coloured residual against a low-passed input: coloured sensor noise alone
  then "correlates" with every input (Ljung–Box cannot tell the two apart either: p = 0 for both).
"""

from __future__ import annotations

import math

import numpy as np

# scipy.special, not scipy.stats: the same functions (scipy.stats' norm.isf is −ndtri, chi2.sf is
# chdtrc), and scipy.stats' import cost about 0.4 s of every `tire-start diagnose` and fleet worker.
from scipy import special

BOUND_99 = 2.576  # two-sided 99 % quantile of the standard normal


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """Contract §5 fit %; NaN when y is constant or contains no finite data."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    ok = np.isfinite(y) & np.isfinite(yhat)
    if ok.sum() < 2:
        return float("nan")
    y, yhat = y[ok], yhat[ok]
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0.0:
        return float("nan")
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den)


def correlation_bound(n: int) -> float:
    """99 % bound of a sample correlation of white data of length n."""
    return BOUND_99 / math.sqrt(max(n, 1))


def ccf_bound(u: np.ndarray, e: np.ndarray, tests: int, alpha: float = 0.01, window: int | None = None
              ) -> float:
    """|r_ue| bound at family-wise level ``alpha`` over ``tests`` lags, for coloured u and e.

    sqrt((1/N) Σ_{|j|<L} (1 − |j|/L) ρ_u(j) ρ_e(j)) times the normal quantile 1 − alpha/(2·tests);
    L = ``window`` (default: N/10, at most 1000 lags). Never below the white bound at that quantile.
    """
    n = len(e)
    if n < 4:
        return float("nan")
    lag = int(min(window or max(n // 10, 1), n - 1, 1000))
    ru, re_ = acf(u, lag), acf(e, lag)
    taper = 1.0 - np.arange(lag + 1) / (lag + 1)
    var = (1.0 + 2.0 * float(np.sum((taper * ru * re_)[1:]))) / n
    z = float(-special.ndtri(alpha / (2.0 * max(int(tests), 1))))
    return z * math.sqrt(max(var, 1.0 / n))


def acf(e: np.ndarray, maxlag: int) -> np.ndarray:
    """Normalised autocorrelation ρ_0..ρ_maxlag (ρ_0 = 1)."""
    e = np.asarray(e, dtype=float) - np.mean(e)
    n = len(e)
    maxlag = int(min(maxlag, n - 1))
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(e, nfft)
    r = np.fft.irfft(f * np.conj(f), nfft)[: maxlag + 1]
    return r / r[0] if r[0] > 0 else np.zeros(maxlag + 1)


def ccf(u: np.ndarray, e: np.ndarray, maxlag: int) -> np.ndarray:
    """Normalised cross-correlation r_ue(k) = Σ u[n] e[n+k] / (N σ_u σ_e) for k = −maxlag..maxlag.

    A positive lag k means the residual follows the input by k samples.
    """
    u = np.asarray(u, dtype=float) - np.mean(u)
    e = np.asarray(e, dtype=float) - np.mean(e)
    n = len(e)
    maxlag = int(min(maxlag, n - 1))
    den = math.sqrt(float(u @ u) * float(e @ e))
    if den == 0.0:
        return np.zeros(2 * maxlag + 1)
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    r = np.fft.irfft(np.conj(np.fft.rfft(u, nfft)) * np.fft.rfft(e, nfft), nfft)
    lags = np.arange(-maxlag, maxlag + 1)
    return r[lags % nfft] / den


def input_related_power(e: np.ndarray, inputs: list[np.ndarray], maxlag: int) -> float:
    """Mean power of the part of ``e`` a linear FIR of the inputs over lags −maxlag..maxlag explains
    (least squares), less what chance explains (k/N of the rest for k regressors and a white e, the
    adjusted R²), floored at 0: how much of a residual is input-related structure, in e's units
    squared.

    Unlike the correlation's maximum (:func:`ccf`, one lag of one input at a time), this adds up the
    structure over every lag and input, so it says how much of the structure a model removed.
    Solved by the Wiener–Hopf (normal) equations with the sample correlations from FFTs: the
    regressors' Gram matrix is block Toeplitz up to edge terms of relative size maxlag/N (the exact
    least squares on N × k regressors took 3.6 s per call on a 10-minute 1 kHz record; this takes
    milliseconds). On a short record the window shrinks so that k ≤ N/2; NaN where ``e`` is not
    finite or too short for one lag (the caller cannot judge the structure then), 0 with no input.
    """
    e = np.asarray(e, dtype=float)
    if not np.all(np.isfinite(e)):
        return float("nan")
    e = e - np.mean(e)
    n = len(e)
    us = []
    for u in inputs:
        u = np.asarray(u, dtype=float) - np.mean(u)
        sd = float(np.std(u))
        if sd > 0.0:
            us.append(u / sd)
    if not us:
        return 0.0
    maxlag = int(min(maxlag, (n // (2 * len(us)) - 1) // 2))
    if maxlag < 0:
        return float("nan")
    width = 2 * maxlag + 1
    k = len(us) * width
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    spectra = [np.fft.rfft(u, nfft) for u in us]
    lags = np.arange(-maxlag, maxlag + 1)
    # b[(i, k)] = Σ_t u_i(t − k) e(t) = r_{u_i e}(k); G[(i, k), (j, l)] ≈ r_{u_i u_j}(k − l)
    fe = np.fft.rfft(e, nfft)
    b = np.concatenate([np.fft.irfft(np.conj(f) * fe, nfft)[lags % nfft] for f in spectra])
    diff = lags[:, None] - lags[None, :]
    gram = np.empty((k, k))
    for a, fa in enumerate(spectra):
        for c in range(a, len(us)):
            r = np.fft.irfft(np.conj(fa) * spectra[c], nfft)
            block = r[diff % nfft]
            gram[a * width:(a + 1) * width, c * width:(c + 1) * width] = block
            gram[c * width:(c + 1) * width, a * width:(a + 1) * width] = block.T
    coef, *_ = np.linalg.lstsq(gram, b, rcond=1e-10)
    total = float(e @ e)
    explained = min(max(float(b @ coef), 0.0), total)
    return max(explained - k / n * total, 0.0) / (1.0 - k / n) / n


def ljung_box(e: np.ndarray, lags: int = 20) -> tuple[float, float]:
    """(Q, p) of the Ljung–Box test; small p means the residual is not white."""
    e = np.asarray(e, dtype=float)
    n = len(e)
    h = int(min(lags, n - 2))
    if h < 1:
        return float("nan"), float("nan")
    rho = acf(e, h)[1:]
    q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, h + 1))))
    return q, float(special.chdtrc(h, q))


def effective_samples(e: np.ndarray) -> float:
    """N(1 − ρ1)/(1 + ρ1), clipped to [N/100, N]."""
    e = np.asarray(e, dtype=float)
    n = len(e)
    if n < 3:
        return float(n)
    rho1 = float(acf(e, 1)[1])
    neff = n * (1.0 - rho1) / (1.0 + rho1)
    return float(min(max(neff, n / 100.0), n))


def criterion(residuals: dict[str, np.ndarray], k: int, n_eff: dict[str, float]) -> float:
    """Σ_o n_eff,o·ln(RSS_o/N_o) + k·ln(Σ n_eff,o) (BIC with effective sample sizes)."""
    total = 0.0
    for name, e in residuals.items():
        e = np.asarray(e, dtype=float)
        mse = float(np.mean(e**2))
        total += n_eff[name] * math.log(max(mse, 1e-300))
    return total + k * math.log(max(sum(n_eff.values()), 2.0))
