"""Input-output features: primary-suspension transmissibility from axlebox to bogie frame.

The axlebox accelerometers measure what the track puts into the primary suspension; the
bogie-frame accelerometers above the same wheel measure what comes out. A damper fault
changes how the suspension transmits that motion, so these features describe the path, not
the level of the excitation (which varies with track quality, speed and payload):

* **Transmissibility** per corner ``w`` (wheel 1L .. 4R) and direction ``d`` (``z``
  vertical, ``y`` lateral): the H1 estimate of the frequency response from
  ``axlebox_<w>_<d>`` (input x) to ``frame_<w>_<d>`` (output y),
  ``|H1(f)| = |P_xy(f)| / P_xx(f)`` (dimensionless, (m/s^2) / (m/s^2)). H1 is unbiased by
  noise on the output (frame) signal, which is where the unmeasured excitation of the frame
  (the other corners, the carbody) appears.
* **Coherence** ``gamma^2(f) = |P_xy|^2 / (P_xx P_yy)`` in [0, 1]: the fraction of the
  frame's power at f that is linearly explained by its own axlebox (Bendat & Piersol). For
  an output ``y = h * x + n`` with ``n`` uncorrelated with ``x``,
  ``gamma^2 = S_ss / (S_ss + S_nn)`` with ``S_ss = |H|^2 S_xx``.
* **Log ratios**: ``lr_<d>_ws<k> = log10(H_<d>_<k>L / H_<d>_<k>R)`` (left over right per
  wheelset ``k``, positive when the left corner transmits more) and
  ``lt_<d> = log10(mean H of the leading bogie's four corners / mean H of the trailing
  bogie's four corners)`` (bogie 1 = wheelsets 1-2 leads). A healthy, symmetric coach gives
  ratios near 0 whatever the track; a weak damper moves its corner's ratio.

Numerical choices (see the functions for details):

* **Welch cross-spectra** as ``scipy.signal.csd`` / ``scipy.signal.welch``
  (:func:`damperml.ml.spectral.welch_spectra`, shared with the PSD features): Hann window,
  segments of ``segment_s`` (default 2 s: 0.5 Hz resolution, 5 averages on the shortest
  study section, 2 at 160 km/h, to 123 on section 5 at 100 km/h; measured to work well
  with 1 Hz bands), 50 % overlap, linear detrend per
  segment (as :mod:`damperml.ml.features`: removes the quasi-static lateral ramp of
  transition curves), one-sided density. Unlike :func:`damperml.ml.features.welch_psd`,
  segments are not stretched to tile the record: with 2 s segments at most one hop (1 s) at
  the end of a record is unused. A record shorter than one segment is an error: a single
  segment gives ``gamma^2 = 1`` identically and an H1 with no averaging. Few segments bias
  the coherence upwards, by about ``(1 - gamma^2)^2 / n_d`` for ``n_d`` independent
  segments.
* **Known biases of these settings** (measured in tests/test_transmissibility.py; they are
  nearly the same on every corner, so they largely cancel in the ratios): at a resonance of damping ratio
  ``zeta`` the finite resolution biases |H1| low by about
  ``(1.5 fs / nperseg / (2 zeta f_n))^2 / 3`` (Bendat & Piersol): 3.6 % in the resonance
  bands for ``zeta = 0.2`` at 6 Hz with 2 s segments, 1.2 % with 4 s, 0.2 % with 8 s;
  below about ``2 / segment_s`` Hz the per-segment linear detrend, which does not commute
  with the suspension's filtering, biases |H1| and coherence low (2-3 % in [0, 1) Hz with
  2 s segments); an impulse response of ``L`` samples loses coherence of order
  ``(L / nperseg)^2`` to the segment edges (1.5e-3 for 9 taps in 400).
* **Frequency grid**: the FFT length is the smallest multiple of the segment length with a
  grid step of at most a quarter of the narrowest band, so every band holds at least 4 grid
  points and the Welch grid points ``k fs / nperseg`` are among them (2 s segments, 1 Hz
  bands at 200 Hz: nfft = 800, step 0.25 Hz).
* **Bands** are half-open ``[edge_i, edge_{i+1})`` [Hz]; default 20 bands of 1 Hz over
  0-20 Hz (the study's analysed range, section 7.1); the study's 0.22 Hz grid is
  ``band_edges_hz(0.22, 91)``. A band's value is the **arithmetic mean of |H1|** (and of
  ``gamma^2``) over its grid points, like the study's PSD bin heights (section 7.1). Chosen
  over the mean of ``log|H1|`` because the log mean is dominated by the few near-zero
  |H1| samples at anti-resonances, where coherence and hence the estimate are worst; with
  arithmetic means a gain ``g`` on one corner's frame still multiplies its band values by
  exactly ``g``, so the log ratios of band means move by exactly ``log10 g``.
* **Degenerate spectra**: where ``P_xx = 0`` (a dead axlebox channel) H1 and coherence are
  0; in the log ratios |H| is floored at :data:`TRANSMISSIBILITY_FLOOR` so they stay
  finite.

:func:`log10_psd` is the plain floored log10 level of binned PSDs that keeps the channels'
relative levels (none of ``features.normalise_psd``'s methods does: ``matrix_max`` keeps them
on a linear scale, ``log10_standardised`` removes each channel's level).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal

from damperml.channels import DIRECTIONS, WHEELS, SensorLayout, study_layout
from damperml.ml.spectral import DETRENDS, welch_spectra

__all__ = [
    "DEFAULT_BAND_EDGES_HZ",
    "DEFAULT_SEGMENT_S",
    "DETRENDS",
    "LOG10_REFERENCES",
    "TRANSMISSIBILITY_FLOOR",
    "H1Estimate",
    "band_edges_hz",
    "band_means",
    "corner_pairs",
    "h1_estimate",
    "log10_psd",
    "transmissibility_columns",
    "transmissibility_features",
]

DEFAULT_BAND_EDGES_HZ: tuple[float, ...] = tuple(float(i) for i in range(21))
"""Default band edges [Hz]: 20 bands of 1 Hz over 0-20 Hz."""

DEFAULT_SEGMENT_S: float = 2.0
"""Default Welch segment length [s] (0.5 Hz resolution)."""

TRANSMISSIBILITY_FLOOR: float = 1e-6
"""|H| below this (-120 dB, far below any measurable transmission) counts as this in the
log ratios, so a dead channel gives a large but finite ratio."""

LOG10_REFERENCES: tuple[str, ...] = ("matrix_max", "none")
"""What :func:`log10_psd` divides by before the log."""

_MIN_POINTS_PER_BAND = 4
"""The frequency grid puts at least this many points in the narrowest band."""

_EDGE_TOLERANCE = 1e-9
"""Grid points within this fraction of a grid step of a band edge count as on the edge."""


# --------------------------------------------------------------------------------------------
# Bands
# --------------------------------------------------------------------------------------------


def band_edges_hz(width_hz: float, n_bands: int, start_hz: float = 0.0) -> np.ndarray:
    """Edges of ``n_bands`` contiguous bands of equal width.

    Parameters
    ----------
    width_hz : float
        Band width [Hz], > 0.
    n_bands : int
        Number of bands, >= 1.
    start_hz : float
        Lower edge of the first band [Hz], >= 0.

    Returns
    -------
    ndarray, shape (n_bands + 1,)
        ``start_hz + width_hz * i``, ``i = 0 .. n_bands`` [Hz].

    Examples
    --------
    >>> e = band_edges_hz(0.22, 91)
    >>> e.shape, float(e[1]), round(float(e[-1]), 2)
    ((92,), 0.22, 20.02)
    """
    if not (math.isfinite(width_hz) and width_hz > 0):
        raise ValueError(f"width_hz = {width_hz!r}; expected a finite number > 0")
    if int(n_bands) != n_bands or n_bands < 1:
        raise ValueError(f"n_bands = {n_bands!r}; expected an integer >= 1")
    if not (math.isfinite(start_hz) and start_hz >= 0):
        raise ValueError(f"start_hz = {start_hz!r}; expected a finite number >= 0")
    return float(start_hz) + float(width_hz) * np.arange(int(n_bands) + 1)


def _check_band_edges(bands_hz: Sequence[float] | np.ndarray, fs_hz: float) -> np.ndarray:
    edges = np.asarray(bands_hz, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2:
        raise ValueError(f"bands_hz has shape {edges.shape}; expected (n_bands + 1,) edges, "
                         "at least 2")
    if not np.all(np.isfinite(edges)) or edges[0] < 0:
        raise ValueError(f"bands_hz = {edges.tolist()}; expected finite edges >= 0 Hz")
    if np.any(np.diff(edges) <= 0):
        raise ValueError(f"bands_hz = {edges.tolist()}; expected strictly increasing edges")
    nyquist = fs_hz / 2.0
    if edges[-1] > nyquist * (1 + 1e-12):
        raise ValueError(f"bands_hz: last edge {edges[-1]} Hz is above the Nyquist frequency "
                         f"{nyquist} Hz of fs_hz = {fs_hz}")
    return edges


def band_means(freqs_hz: np.ndarray, values: np.ndarray,
               bands_hz: Sequence[float] | np.ndarray) -> np.ndarray:
    """Mean of ``values`` over the grid points of each band ``[edge_i, edge_{i+1})``.

    Parameters
    ----------
    freqs_hz : ndarray, shape (m,)
        Ascending grid frequencies [Hz].
    values : ndarray, shape (m,) or (m, k)
        Values at the grid frequencies (any unit).
    bands_hz : sequence of float, shape (n_bands + 1,)
        Strictly increasing band edges [Hz]. A grid point on an edge (to within 1e-9 of a
        grid step) belongs to the band that starts there.

    Returns
    -------
    ndarray, shape (n_bands,) or (n_bands, k)
        Same unit as ``values``.

    Raises
    ------
    ValueError
        Mismatched shapes, bad edges, or a band that holds no grid point.

    Examples
    --------
    >>> f = np.arange(8) * 0.5
    >>> band_means(f, f, [0.0, 1.0, 3.0]).tolist()
    [0.25, 1.75]
    """
    f = np.asarray(freqs_hz, dtype=np.float64)
    v = np.asarray(values)
    if f.ndim != 1 or v.shape[:1] != f.shape:
        raise ValueError(f"values has shape {v.shape}; expected ({f.size}, ...) to match "
                         f"freqs_hz of shape {f.shape}")
    edges = _check_band_edges(bands_hz, fs_hz=math.inf)
    step = float(np.min(np.diff(f))) if f.size > 1 else 1.0
    band = np.searchsorted(edges, f + _EDGE_TOLERANCE * step, side="right") - 1
    inside = (band >= 0) & (band < edges.size - 1)
    counts = np.bincount(band[inside], minlength=edges.size - 1)
    if np.any(counts == 0):
        empty = np.flatnonzero(counts == 0)
        raise ValueError(f"bands {empty.tolist()} of bands_hz hold no grid point of freqs_hz "
                         f"(grid step {step:g} Hz)")
    sums = np.zeros((edges.size - 1,) + v.shape[1:], dtype=np.result_type(v, np.float64))
    np.add.at(sums, band[inside], v[inside])
    return sums / counts.reshape((-1,) + (1,) * (v.ndim - 1))


# --------------------------------------------------------------------------------------------
# H1 estimate of the frequency response
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class H1Estimate:
    """H1 frequency-response estimates of ``k`` input/output pairs on a Welch grid.

    Attributes
    ----------
    freqs_hz : ndarray, shape (m,)
        Grid frequencies ``i fs / nfft`` [Hz] from 0.
    h1 : ndarray, shape (m, k), complex
        ``P_xy / P_xx`` [output unit / input unit]; 0 where ``P_xx = 0``.
    coherence : ndarray, shape (m, k)
        ``|P_xy|^2 / (P_xx P_yy)`` in [0, 1]; 0 where ``P_xx P_yy = 0``.
    nperseg, noverlap, nfft, n_segments : int
        Welch segment length, overlap, FFT length [samples] and number of averaged segments.
    """

    freqs_hz: np.ndarray
    h1: np.ndarray
    coherence: np.ndarray
    nperseg: int
    noverlap: int
    nfft: int
    n_segments: int


def _grid_nfft(fs_hz: float, nperseg: int, narrowest_band_hz: float) -> int:
    # smallest multiple of nperseg whose grid step is <= a quarter of the narrowest band
    factor = math.ceil(_MIN_POINTS_PER_BAND * fs_hz / (nperseg * narrowest_band_hz) - 1e-9)
    return nperseg * max(1, factor)


def h1_estimate(
    inputs: np.ndarray,
    outputs: np.ndarray,
    fs_hz: float,
    *,
    segment_s: float = DEFAULT_SEGMENT_S,
    overlap: float = 0.5,
    detrend: str = "linear",
    window: str = "hann",
    nfft: int | None = None,
    max_freq_hz: float | None = None,
) -> H1Estimate:
    """H1 estimate and coherence from each input column to the matching output column.

    The measured counterpart of :func:`damperml.lti.frequency_response` (a model's exact
    transfer matrix). Equal (to rounding) to ``scipy.signal.csd`` and ``scipy.signal.welch``
    with the same settings: the densities of :func:`damperml.ml.spectral.welch_spectra`, all
    pairs at once with one FFT per segment and signal.

    Parameters
    ----------
    inputs, outputs : ndarray, shape (n,) or (n, k)
        Uniformly sampled input and output signals, column ``j`` of ``outputs`` paired with
        column ``j`` of ``inputs`` (e.g. [m/s^2]).
    fs_hz : float
        Sampling rate [Hz].
    segment_s : float
        Welch segment length [s]; ``round(segment_s * fs_hz)`` samples, at most the record.
    overlap : float
        Segment overlap as a fraction of the segment, in [0, 1).
    detrend : str
        ``"linear"``, ``"constant"`` or ``"none"``, per segment.
    window : str
        Window name for ``scipy.signal.get_window``.
    nfft : int, optional
        FFT length (zero-padding), >= the segment length; default the segment length.
    max_freq_hz : float, optional
        Return only grid frequencies below this [Hz].

    Returns
    -------
    H1Estimate

    Raises
    ------
    ValueError
        Bad shapes, non-finite samples, bad settings, or a segment longer than the record.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(20_000)
    >>> r = h1_estimate(x, 3.0 * x, 200.0)
    >>> bool(np.allclose(abs(r.h1), 3.0)), bool(np.allclose(r.coherence, 1.0))
    (True, True)
    """
    x = _check_signals(inputs, "inputs")
    y = _check_signals(outputs, "outputs")
    if x.shape != y.shape:
        raise ValueError(f"inputs has shape {np.shape(inputs)} and outputs {np.shape(outputs)};"
                         " expected equal shapes")
    _check_rate(fs_hz)
    nperseg, noverlap = _segment(x.shape[0], fs_hz, segment_s, overlap)
    if detrend not in DETRENDS:
        raise ValueError(f"detrend = {detrend!r}; expected one of {DETRENDS}")
    signal.get_window(window, 8)  # raises ValueError for an unknown window
    nfft = nperseg if nfft is None else int(nfft)
    if nfft < nperseg:
        raise ValueError(f"nfft = {nfft!r}; expected >= the segment length {nperseg}")
    s = welch_spectra(x, fs_hz, nperseg, noverlap, nfft, y=y, window=window, detrend=detrend,
                      max_freq_hz=max_freq_hz)
    h1 = np.divide(s.pxy, s.pxx, out=np.zeros_like(s.pxy), where=s.pxx > 0)
    power = s.pxx * s.pyy
    coh = np.divide(np.abs(s.pxy) ** 2, power, out=np.zeros_like(s.pxx), where=power > 0)
    return H1Estimate(
        freqs_hz=s.freqs_hz, h1=h1, coherence=np.minimum(coh, 1.0), nperseg=nperseg,
        noverlap=noverlap, nfft=nfft, n_segments=s.n_segments,
    )


def _check_signals(a: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(a, dtype=np.float64)
    x = x[:, None] if x.ndim == 1 else x
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f"{name} has shape {np.shape(a)}; expected (n,) or (n, k) with n >= 2")
    bad = ~np.isfinite(x)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"{name} holds {int(bad.sum())} NaN or inf samples (first at sample "
                         f"{row}, column {col})")
    return x


def _check_rate(fs_hz: float) -> None:
    if not (isinstance(fs_hz, (int, float, np.number)) and math.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz = {fs_hz!r}; expected a finite sampling rate > 0 Hz")


def _segment(n: int, fs_hz: float, segment_s: float, overlap: float) -> tuple[int, int]:
    if not (math.isfinite(segment_s) and segment_s > 0):
        raise ValueError(f"segment_s = {segment_s!r}; expected a finite length > 0 s")
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"overlap = {overlap!r}; expected in [0, 1)")
    nperseg = round(segment_s * fs_hz)
    if nperseg < 2:
        raise ValueError(f"segment_s = {segment_s!r} is {nperseg} samples at fs_hz = {fs_hz}; "
                         "expected >= 2 samples")
    if nperseg > n:
        raise ValueError(f"segment_s = {segment_s!r} ({nperseg} samples) is longer than the "
                         f"record ({n} samples = {n / fs_hz:.3f} s)")
    return nperseg, min(math.floor(overlap * nperseg), nperseg - 1)


# --------------------------------------------------------------------------------------------
# Transmissibility features of a run
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)  # once per layout, not once per window
def corner_pairs(layout: SensorLayout) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The columns of each corner's axlebox and of the bogie frame above it, by tag.

    Per direction (``z``, then ``y``), wheel by wheel (``1L``, ``1R``, ...): the sensor tagged
    ``kind: axlebox`` and the one tagged ``kind: frame`` at that ``corner`` and axis.

    Raises
    ------
    ValueError
        The layout lacks one of these 32 sensors, or has two for one place.
    """
    x_idx, y_idx = [], []
    for d in DIRECTIONS:
        for w in WHEELS:
            x_idx.append(layout.one(kind="axlebox", corner=w, axis=d))
            y_idx.append(layout.one(kind="frame", corner=w, axis=d))
    return tuple(x_idx), tuple(y_idx)


_CORNERS = [f"{d}_{w}" for d in DIRECTIONS for w in WHEELS]  # column labels: "z_1L", ...
_N_WHEELSETS = len(WHEELS) // 2


def transmissibility_columns(*, coherence: bool = True, ratios: bool = True) -> tuple[str, ...]:
    """Names of the columns of :func:`transmissibility_features`, in order.

    Parameters
    ----------
    coherence, ratios : bool
        As in :func:`transmissibility_features`.

    Returns
    -------
    tuple of str
        ``H_<d>_<w>`` (16: direction ``z`` then ``y``, wheel 1L .. 4R), then if
        ``coherence`` ``coh_<d>_<w>`` (16, same order), then if ``ratios``
        ``lr_<d>_ws<k>`` (8: ``z`` then ``y``, wheelset 1 .. 4) and ``lt_z``, ``lt_y``.

    Examples
    --------
    >>> names = transmissibility_columns()
    >>> len(names), names[0], names[16], names[32], names[-1]
    (42, 'H_z_1L', 'coh_z_1L', 'lr_z_ws1', 'lt_y')
    """
    names = [f"H_{c}" for c in _CORNERS]
    if coherence:
        names += [f"coh_{c}" for c in _CORNERS]
    if ratios:
        names += [f"lr_{d}_ws{k + 1}" for d in DIRECTIONS for k in range(_N_WHEELSETS)]
        names += [f"lt_{d}" for d in DIRECTIONS]
    return tuple(names)


def transmissibility_features(
    acc: np.ndarray,
    fs_hz: float,
    *,
    layout: SensorLayout | None = None,
    bands_hz: Sequence[float] | np.ndarray = DEFAULT_BAND_EDGES_HZ,
    segment_s: float = DEFAULT_SEGMENT_S,
    overlap: float = 0.5,
    detrend: str = "linear",
    window: str = "hann",
    coherence: bool = True,
    ratios: bool = True,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Band-averaged axlebox-to-frame transmissibility, coherence and log ratios of a record.

    Parameters
    ----------
    acc : ndarray, shape (n, n_sensors)
        Accelerations [m/s^2], one column per sensor of ``layout`` (one section or window of
        a run).
    fs_hz : float
        Sampling rate [Hz].
    layout : SensorLayout, optional
        The columns of ``acc``; the axlebox and frame sensors are paired by their tags
        (:func:`corner_pairs`). Default: the study's 36 channels
        (:func:`damperml.channels.study_layout`).
    bands_hz : sequence of float, shape (n_bands + 1,)
        Strictly increasing band edges [Hz], the last at most the Nyquist frequency; bands
        are ``[edge_i, edge_{i+1})``. Default 0, 1, ..., 20 Hz; see :func:`band_edges_hz`.
    segment_s : float
        Welch segment length [s], at most the record (default 2 s).
    overlap : float
        Segment overlap fraction in [0, 1) (default 0.5).
    detrend : str
        ``"linear"`` (default), ``"constant"`` or ``"none"``, per segment.
    window : str
        Window for ``scipy.signal.get_window`` (default ``"hann"``).
    coherence : bool
        Include the 16 coherence columns.
    ratios : bool
        Include the 8 left/right and 2 leading/trailing log10 ratio columns.

    Returns
    -------
    values : ndarray, shape (n_bands, K), float64
        Band means of ``|H1|`` [-] and of ``gamma^2`` [-], and the log10 ratios [-]; ``K`` is
        16, 32, 26 or 42 (both flags, the default).
    column_names : tuple of str
        :func:`transmissibility_columns` for the same flags.

    Raises
    ------
    ValueError
        ``acc`` not (n, len(layout)) or holding NaN/inf, a layout without the 32 corner sensors, ``fs_hz`` not > 0, bad band edges (e.g.
        above Nyquist), bad Welch settings, or ``segment_s`` longer than the record.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> acc = rng.standard_normal((6000, 36))
    >>> acc[:, 16:32] = 0.5 * acc[:, :16]            # every frame = half its axlebox
    >>> values, names = transmissibility_features(acc, 200.0)
    >>> values.shape, bool(np.allclose(values[:, :16], 0.5)), bool(np.allclose(values[:, 32:], 0))
    ((20, 42), True, True)
    """
    x = np.asarray(acc, dtype=np.float64)
    layout = study_layout() if layout is None else layout
    if x.ndim != 2 or x.shape[1] != len(layout):
        raise ValueError(f"acc has shape {np.shape(acc)}; expected (n, {len(layout)}), one "
                         "column per sensor of the layout")
    axlebox_columns, frame_columns = corner_pairs(layout)
    _check_rate(fs_hz)
    edges = _check_band_edges(bands_hz, fs_hz)
    if not np.all(np.isfinite(x)):
        row, col = np.argwhere(~np.isfinite(x))[0]
        raise ValueError(f"acc holds {int((~np.isfinite(x)).sum())} NaN or inf samples "
                         f"(first at sample {row}, channel {layout.names[col]})")
    nperseg, _ = _segment(x.shape[0], fs_hz, segment_s, overlap)
    response = h1_estimate(
        x[:, list(axlebox_columns)], x[:, list(frame_columns)], fs_hz, segment_s=segment_s,
        overlap=overlap, detrend=detrend, window=window,
        nfft=_grid_nfft(fs_hz, nperseg, float(np.min(np.diff(edges)))),
        max_freq_hz=float(edges[-1]),  # the grid point on the last edge is in no band
    )
    gain = band_means(response.freqs_hz, np.abs(response.h1), edges)  # (n_bands, 16)
    blocks = [gain]
    if coherence:
        blocks.append(band_means(response.freqs_hz, response.coherence, edges))
    if ratios:
        log_gain = np.log10(np.maximum(gain, TRANSMISSIBILITY_FLOOR))
        per_dir = log_gain.reshape(len(edges) - 1, len(DIRECTIONS), len(WHEELS))
        left_right = per_dir[..., 0::2] - per_dir[..., 1::2]  # wheels 1L, 1R, 2L, ...
        floored = np.maximum(gain, TRANSMISSIBILITY_FLOOR).reshape(per_dir.shape)
        half = len(WHEELS) // 2  # the leading bogie's corners come first
        lead_trail = (np.log10(floored[..., :half].mean(axis=-1))
                      - np.log10(floored[..., half:].mean(axis=-1)))
        blocks += [left_right.reshape(len(edges) - 1, -1), lead_trail]
    return np.concatenate(blocks, axis=1), transmissibility_columns(coherence=coherence,
                                                                    ratios=ratios)


# --------------------------------------------------------------------------------------------
# Log-level PSD
# --------------------------------------------------------------------------------------------


def log10_psd(values: np.ndarray, *, floor: float = 1e-12,
              reference: str = "matrix_max") -> np.ndarray:
    """Floored log10 level of binned PSDs that keeps the channels' relative levels.

    Parameters
    ----------
    values : ndarray, shape (..., n_bins, n_channels)
        Non-negative binned PSDs [(m/s^2)^2/Hz], one matrix or a stack of them.
    floor : float
        Values below ``floor`` (after dividing by the reference) count as ``floor``, > 0.
        Default 1e-12: 120 dB below the reference.
    reference : str
        ``"matrix_max"`` (default): ``log10(values / max of the matrix)``, in
        ``[log10(floor), 0]``; invariant to scaling all channels of a matrix together (track
        quality, payload), while a channel 10x stronger in amplitude stays 2 above another.
        ``"none"``: ``log10(values)`` of the physical PSD (``floor`` in (m/s^2)^2/Hz).
        An all-zero matrix gives ``log10(floor)`` everywhere.

    Returns
    -------
    ndarray, same shape as ``values``
        log10 levels [-].

    Raises
    ------
    ValueError
        Fewer than 2 dimensions, negative or non-finite values, bad ``floor`` or
        ``reference``.

    Examples
    --------
    >>> v = np.array([[1.0, 4.0], [0.01, 0.0]])
    >>> log10_psd(v).round(3).tolist()
    [[-0.602, 0.0], [-2.602, -12.0]]
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim < 2:
        raise ValueError(f"values has shape {v.shape}; expected (..., n_bins, n_channels)")
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError("values holds negative, NaN or inf entries; expected PSDs >= 0")
    if not (math.isfinite(floor) and floor > 0):
        raise ValueError(f"floor = {floor!r}; expected a finite number > 0")
    if reference == "matrix_max":
        peak = v.max(axis=(-2, -1), keepdims=True)
        v = np.divide(v, peak, out=np.zeros_like(v), where=peak > 0)
    elif reference != "none":
        raise ValueError(f"reference = {reference!r}; expected one of {LOG10_REFERENCES}")
    return np.log10(np.maximum(v, floor))
