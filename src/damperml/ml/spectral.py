"""Welch spectral densities: the one segmenting, detrending, windowing and averaging routine.

:func:`welch_spectra` gives the auto-spectral densities of the columns of ``x`` and, with
``y``, those of ``y`` and the cross-spectral densities ``P_xy`` of the column pairs, from
one FFT per segment and signal. The PSD features (:func:`damperml.ml.features.welch_psd`:
segments stretched to tile the record, a bin-aligned FFT length) and the H1 transmissibility
estimate (:func:`damperml.ml.transmissibility.h1_estimate`: fixed segments, band-aligned FFT
length) choose the segment and FFT lengths; the spectra are computed here.

The estimate is ``scipy.signal.welch`` / ``scipy.signal.csd`` with ``scaling="density"``,
``average="mean"`` (Welch 1967)::

    P_xy(f_i) = c_i / (fs sum_n w_n^2 K) sum_{k=1}^{K} conj(X_k(f_i)) Y_k(f_i),
    X_k = rfft(w (x_k - trend(x_k)), nfft),   f_i = i fs / nfft,

over the ``K`` segments ``x_k`` (``nperseg`` samples, ``nperseg - noverlap`` apart from the
record's start), ``c_i = 2`` (one-sided) except ``c_0 = 1`` and, for even ``nfft``, 1 at
Nyquist. The linear trend is the closed-form least-squares line (scipy's "linear" detrend
solves a least-squares problem per segment and took most of the time here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sp_fft
from scipy import signal

__all__ = ["DETRENDS", "WelchSpectra", "welch_spectra"]

DETRENDS: tuple[str, ...] = ("linear", "constant", "none")
"""Per-segment detrending: least-squares line, mean, nothing."""

_CHUNK_BYTES = 4 << 20
"""Segments are transformed in chunks of about this many bytes of complex spectra: chunks
that stay in cache made the PSD features 3x faster than one big transform."""


@dataclass(frozen=True)
class WelchSpectra:
    """Welch spectral densities on the grid ``i fs / nfft``, ``i = 0 .. n_freq - 1``.

    Attributes
    ----------
    freqs_hz : ndarray, shape (n_freq,)
        Grid frequencies [Hz].
    pxx : ndarray, shape (n_freq, k)
        Auto-spectral densities of the columns of ``x`` [unit^2/Hz].
    pyy : ndarray, shape (n_freq, k) or None
        Those of ``y`` (None without ``y``).
    pxy : ndarray, shape (n_freq, k), complex, or None
        Cross-spectral densities ``P_xy`` (as ``scipy.signal.csd(x, y)``) of the column pairs
        [unit_x unit_y/Hz] (None without ``y``).
    nperseg, noverlap, nfft, n_segments : int
        Segment length, overlap, FFT length [samples] and number of averaged segments.
    """

    freqs_hz: np.ndarray
    pxx: np.ndarray
    pyy: np.ndarray | None
    pxy: np.ndarray | None
    nperseg: int
    noverlap: int
    nfft: int
    n_segments: int


def welch_spectra(
    x: np.ndarray,
    fs_hz: float,
    nperseg: int,
    noverlap: int,
    nfft: int,
    *,
    y: np.ndarray | None = None,
    window: str = "hann",
    detrend: str = "linear",
    max_freq_hz: float | None = None,
) -> WelchSpectra:
    """Welch auto-spectral densities of ``x`` and, with ``y``, of ``y`` and the cross-spectra.

    Parameters
    ----------
    x : ndarray, shape (n, k)
        Uniformly sampled signals, one per column (e.g. [m/s^2]).
    fs_hz : float
        Sampling rate [Hz].
    nperseg, noverlap : int
        Segment length and overlap [samples], ``1 <= nperseg <= n``, ``0 <= noverlap <
        nperseg``; the segments start every ``nperseg - noverlap`` samples from the first,
        and up to one hop at the end of the record is unused.
    nfft : int
        FFT length (zero-padding) [samples], >= ``nperseg``.
    y : ndarray, shape (n, k), optional
        Output signals, column ``j`` paired with column ``j`` of ``x``.
    window : str
        Window for ``scipy.signal.get_window``.
    detrend : str
        One of :data:`DETRENDS`, per segment.
    max_freq_hz : float, optional
        Keep only grid frequencies below this [Hz] (to within 1e-9 of a grid step; saves time,
        the spectrum is the same).

    Returns
    -------
    WelchSpectra
        ``sum(pxx) * fs / nfft`` (full grid) is the window-weighted mean square of the
        detrended segments.

    Raises
    ------
    ValueError
        Mismatched shapes, or segment, overlap, FFT length or detrend out of range.

    Examples
    --------
    >>> x = np.random.default_rng(0).standard_normal((4000, 1))
    >>> s = welch_spectra(x, 200.0, 400, 200, 400, y=-2.0 * x)
    >>> s.n_segments, bool(np.allclose(s.pxy / s.pxx, -2.0)), bool(np.allclose(s.pyy, 4 * s.pxx))
    (19, True, True)
    """
    n = x.shape[0]
    if y is not None and y.shape != x.shape:
        raise ValueError(f"y has shape {y.shape}; expected the shape of x, {x.shape}")
    if not 1 <= nperseg <= n:
        raise ValueError(f"nperseg = {nperseg!r}; expected 1 .. {n} (the record)")
    if not 0 <= noverlap < nperseg:
        raise ValueError(f"noverlap = {noverlap!r}; expected 0 .. {nperseg - 1}")
    if nfft < nperseg:
        raise ValueError(f"nfft = {nfft!r}; expected >= the segment length {nperseg}")
    if detrend not in DETRENDS:
        raise ValueError(f"detrend = {detrend!r}; expected one of {DETRENDS}")
    k = x.shape[1]
    # x and y transformed together: one FFT per segment and signal feeds all three densities
    xy = x if y is None else np.hstack([x, y])
    step = nperseg - noverlap
    n_segments = 1 + (n - nperseg) // step
    w = signal.get_window(window, nperseg)
    t = np.arange(nperseg) - (nperseg - 1) / 2.0
    n_full = nfft // 2 + 1
    n_freq = n_full
    if max_freq_hz is not None:
        n_freq = min(n_full, math.ceil(max_freq_hz * nfft / fs_hz - 1e-9))
    auto = np.zeros((xy.shape[1], n_freq))
    cross = None if y is None else np.zeros((k, n_freq), dtype=complex)
    # all segments of all columns as one strided view (n_segments, columns, nperseg)
    segs = np.lib.stride_tricks.sliding_window_view(xy, nperseg, axis=0)[::step][:n_segments]
    chunk = max(1, _CHUNK_BYTES // (16 * n_full * xy.shape[1]))
    for c0 in range(0, n_segments, chunk):
        seg = segs[c0:c0 + chunk]
        if detrend != "none":
            seg = seg - seg.mean(axis=-1, keepdims=True)
            if detrend == "linear":  # least-squares line: slope = <seg, t> / <t, t>
                seg = seg - (seg @ t / (t @ t))[..., None] * t
        spec = sp_fft.rfft(seg * w, n=nfft, axis=-1)[..., :n_freq]
        auto += (spec.real**2 + spec.imag**2).sum(axis=0)
        if cross is not None:
            cross += (np.conj(spec[:, :k]) * spec[:, k:]).sum(axis=0)
    # density (scaling="density", average="mean"); one-sided: all but DC and (even nfft)
    # Nyquist doubled
    scale = 1.0 / (n_segments * fs_hz * np.sum(w * w))
    one_sided = slice(1, min(n_freq, n_full - 1 if nfft % 2 == 0 else n_full))
    densities = [auto] if cross is None else [auto, cross]
    for d in densities:
        d *= scale
        d[:, one_sided] *= 2.0
    return WelchSpectra(
        freqs_hz=np.arange(n_freq) * (fs_hz / nfft), pxx=auto[:k].T,
        pyy=None if y is None else auto[k:].T, pxy=None if cross is None else cross.T,
        nperseg=int(nperseg), noverlap=int(noverlap), nfft=int(nfft), n_segments=n_segments)
