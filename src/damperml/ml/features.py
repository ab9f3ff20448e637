"""Features of a run: one (bins x columns) matrix per track section or window.

Three kinds (``features.kind``), each a ``features`` config group entry:

* ``psd`` (``features=study``, the study's): the binned Welch PSD of the 36 channels,
  normalised (below). Bit-identical to the features of the study's protocol.
* ``log_psd`` (``features=log_psd``): the same binned PSD in physical units, then the
  floored log10 of its level relative to the matrix maximum
  (:func:`damperml.ml.transmissibility.log10_psd`): unlike ``per_channel_max`` it keeps the
  channels' relative levels (left/right, leading/trailing, frame/axlebox), where a damper
  fault shows, and its values (about -8 to 0) suit every model, torch included.
* ``transmissibility`` (``features=transmissibility``): per corner, the axlebox-to-frame
  H1 transmissibility (vertical and lateral), its coherence and left/right and
  leading/trailing log ratios in bands (:mod:`damperml.ml.transmissibility`); the columns
  are named after those quantities (``H_z_1L``, ``coh_y_4R``, ``lr_z_ws1``, ``lt_y``...).

``bins`` is the frequency axis of every kind (PSD bins, or transmissibility bands, of
``width_hz`` from 0 Hz) and ``welch`` the Welch settings of every kind; ``normalisation``
belongs to ``psd``, ``log_psd`` and ``transmissibility`` have their own settings node.

The study's PSD features (``psd``):

Section 7.1 of the damper study (Melnik et al.): the classifiers see the PSDs of the 36
acceleration channels, "decimated and their range reduced to 20 Hz", divided into bins of
0.22 Hz whose height is "the mean value of the samples located in the bin", giving a
91 x 36 matrix per simulation file and track section, normalised "so there would be no
discrepancy among PSD maximum values" between track conditions or payloads.

Choices made here (the paper gives no Welch settings; see docs/features.md):

* **No signal decimation.** The PSD is computed from the full-rate signal (200 Hz) and cut
  to 0-20.02 Hz. Decimating the signal to 40 Hz first would put the anti-alias filter's
  roll-off (scipy's default cut-off is 0.8 x Nyquist = 16 Hz) inside the analysed band.
  "Decimated" is read as what the binning does to the PSD: many PSD samples -> 91 bins.
* **Bins** ``i = 0 .. 90`` cover ``[0.22 i, 0.22 (i + 1))`` Hz (the last ends at 20.02 Hz);
  the bin height is the mean of the PSD samples in the bin.
* **Welch** (as ``scipy.signal.welch``): Hann window, segments of at least 10 s (true
  resolution <= 0.1 Hz at any sampling rate) stretched to tile the record, 50 % overlap,
  linear detrending per segment (removes the quasi-static lateral acceleration ramp of
  transition curves, which is curving, not vibration), one-sided density [(m/s^2)^2/Hz].
  The FFT length ``nfft`` (zero-padding) is chosen so that the frequency grid divides the
  bin width exactly (200 Hz: nfft = 10000, df = 0.02 Hz, 11 PSD
  samples per bin), so no bin is ever empty and binning conserves power exactly.
* **Short records** (shorter than one segment, e.g. section 2, 280 m = 6.3 s at 160 km/h):
  one Hann-windowed periodogram of the whole record, zero-padded to the same grid; the true
  resolution is then ``fs / n`` (0.159 Hz for section 2 at 160 km/h), still finer than a bin.
  Records shorter than ``min_record_s`` are rejected.
* **Normalisation** ``per_channel_max`` (the study's): every channel's binned PSD is divided
  by its maximum, so every PSD maximum is 1 whatever the track quality or payload.
  Alternatives: ``matrix_max``, ``log10_standardised``, ``none``.

Longer than 1000 lines: one concept, a run's features. The configuration of every feature kind,
the binned PSD, the analysis windows and :func:`build_dataset` are read together by anyone who
adds a kind (README, "How to extend"); the spectra are :mod:`damperml.ml.spectral`'s and the
transmissibility :mod:`damperml.ml.transmissibility`'s.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal

from damperml.channels import CHANNELS, SensorLayout, channel_difference
from damperml.ml.datasets import FeatureDataset, check_version_name, save_dataset
from damperml.ml.spectral import welch_spectra
from damperml.ml.transmissibility import (
    LOG10_REFERENCES,
    band_edges_hz,
    log10_psd,
    transmissibility_columns,
    transmissibility_features,
)
from damperml.runs import RunRecord, read_run
from damperml.scenarios import DamperFractions
from damperml.schema import FEATURES, validate

__all__ = [
    "BIN_WIDTH_HZ",
    "DETRENDS",
    "FEATURE_KINDS",
    "NORMALISATIONS",
    "N_BINS",
    "AnalysisWindow",
    "BinnedPSD",
    "FeatureConfig",
    "LogPSDSettings",
    "TransmissibilitySettings",
    "WelchSettings",
    "WindowSettings",
    "analysis_windows",
    "bin_centres_hz",
    "bin_psd",
    "binned_psd",
    "build_dataset",
    "normalise_psd",
    "psd_nfft",
    "run_features",
    "segment_length",
    "welch_psd",
    "window_features",
]

log = logging.getLogger(__name__)

BIN_WIDTH_HZ: float = 0.22
"""Width of a PSD bin [Hz] (section 7.1)."""

N_BINS: int = 91
"""Number of bins: 91 x 0.22 Hz = 20.02 Hz (section 7.1)."""

NORMALISATIONS: tuple[str, ...] = ("per_channel_max", "matrix_max", "log10_standardised", "none")
"""Available normalisations; ``per_channel_max`` is the study's."""

DETRENDS: tuple[str, ...] = ("linear", "constant", "none")

FEATURE_KINDS: tuple[str, ...] = ("psd", "log_psd", "transmissibility")
"""Available feature kinds (``features.kind``); ``psd`` is the study's."""

_MAX_ALIGNED_NFFT = 1 << 18
"""Largest FFT length used to align the frequency grid exactly with the bins."""

_LOG_FLOOR = 1e-12
"""log10 normalisation: PSD values below this fraction of the channel maximum are clipped."""


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WelchSettings:
    """Settings of ``scipy.signal.welch``.

    Parameters
    ----------
    window : str
        Window name for ``scipy.signal.get_window`` (default ``"hann"``).
    segment_s : float
        Kinds ``psd`` and ``log_psd``: shortest segment [s]; segments are stretched to tile
        the record (see :func:`segment_length`); a record shorter than one segment is one
        segment. 10 s gives a true resolution of at most 0.1 Hz (>= 2.2 independent values
        per bin). Kind ``transmissibility``: the segment length [s], not stretched (at most
        one hop at the end of a record is unused; see
        :mod:`damperml.ml.transmissibility`).
    overlap : float
        Segment overlap as a fraction of the segment, in [0, 1).
    detrend : str
        ``"linear"``, ``"constant"`` or ``"none"`` (per segment).
    """

    window: str = "hann"
    segment_s: float = 10.0
    overlap: float = 0.5
    detrend: str = "linear"

    def __post_init__(self) -> None:
        if not self.segment_s > 0:
            raise ValueError(f"welch.segment_s = {self.segment_s!r}; expected > 0")
        if not 0.0 <= self.overlap < 1.0:
            raise ValueError(f"welch.overlap = {self.overlap!r}; expected in [0, 1)")
        if self.detrend not in DETRENDS:
            raise ValueError(f"welch.detrend = {self.detrend!r}; expected one of {DETRENDS}")
        signal.get_window(self.window, 8)  # raises ValueError for an unknown window


@dataclass(frozen=True)
class WindowSettings:
    """How each track section is cut into analysis windows.

    Parameters
    ----------
    length_m : float or None
        Window length [m]; ``None`` (the study) = one window per section, the whole section.
        A section shorter than ``length_m`` gives one window, the whole section.
    overlap : float
        Overlap of consecutive windows as a fraction of ``length_m``, in [0, 1). The windows
        are centred in the section (the unused remainder is split between both ends).
    """

    length_m: float | None = None
    overlap: float = 0.5

    def __post_init__(self) -> None:
        if self.length_m is not None and not self.length_m > 0:
            raise ValueError(f"windows.length_m = {self.length_m!r}; expected > 0 or null")
        if not 0.0 <= self.overlap < 1.0:
            raise ValueError(f"windows.overlap = {self.overlap!r}; expected in [0, 1)")


@dataclass(frozen=True)
class LogPSDSettings:
    """Settings of kind ``log_psd`` (the ``features.log_psd`` node).

    Parameters
    ----------
    floor : float
        Relative levels below this count as this (> 0), so a dead channel or an empty band
        gives ``log10(floor)``, not -inf. Default 1e-8: 80 dB below the matrix maximum,
        below the range that carries the fault (the 0-20 Hz accelerations span about 60 dB).
    reference : str
        ``"matrix_max"`` (default): ``log10(PSD / max of the matrix)``, invariant to
        scaling all channels together (track quality, payload); ``"none"``: ``log10`` of the
        physical PSD [(m/s^2)^2/Hz]. See :func:`damperml.ml.transmissibility.log10_psd`.
    """

    floor: float = 1e-8
    reference: str = "matrix_max"

    def __post_init__(self) -> None:
        if not (isinstance(self.floor, (int, float)) and math.isfinite(self.floor)
                and self.floor > 0):
            raise ValueError(f"log_psd.floor = {self.floor!r}; expected a finite number > 0")
        if self.reference not in LOG10_REFERENCES:
            raise ValueError(
                f"log_psd.reference = {self.reference!r}; expected one of {LOG10_REFERENCES}"
            )


@dataclass(frozen=True)
class TransmissibilitySettings:
    """Settings of kind ``transmissibility`` (the ``features.transmissibility`` node).

    The bands are ``bins`` (``count`` bands of ``width_hz`` from 0 Hz) and the Welch
    segments ``welch``; see :func:`damperml.ml.transmissibility.transmissibility_features`.

    Parameters
    ----------
    coherence : bool
        Include the 16 coherence columns ``coh_<d>_<w>``.
    ratios : bool
        Include the 8 left/right ``lr_<d>_ws<k>`` and 2 leading/trailing ``lt_<d>`` log10
        ratio columns.
    """

    coherence: bool = True
    ratios: bool = True

    def __post_init__(self) -> None:
        for name in ("coherence", "ratios"):
            value = getattr(self, name)
            if not isinstance(value, bool):  # a config value: ValueError like every other
                raise ValueError(  # noqa: TRY004
                    f"transmissibility.{name} = {value!r}; expected true or false")


_KIND_SETTINGS = {"log_psd": LogPSDSettings, "transmissibility": TransmissibilitySettings}
"""The settings node of each kind that has one (``features.<kind>``)."""


@dataclass(frozen=True)
class FeatureConfig:
    """Everything that determines the features of a run (the ``features`` config group).

    Parameters
    ----------
    bin_width_hz : float
        Width of the bins (``psd``, ``log_psd``) or bands (``transmissibility``) [Hz]
        (study: 0.22).
    n_bins : int
        Number of bins or bands from 0 Hz (study: 91).
    welch : WelchSettings
    normalisation : str or None
        Kind ``psd``: one of :data:`NORMALISATIONS` (default ``per_channel_max``, the
        study's). The other kinds take ``"none"`` (their default): they define their own
        scale, and a normalised PSD would lose what ``log_psd`` keeps.
    windows : WindowSettings
    sections : tuple of int or None
        Section numbers to use; ``None`` = every section listed in the run's meta.
    min_record_s : float
        Windows with less data than this [s] are skipped (logged); a record shorter than
        this passed to :func:`binned_psd` is an error. Kind ``transmissibility`` needs at
        least two Welch segments: ``min_record_s >= welch.segment_s * (2 - welch.overlap)``
        (one segment gives a coherence of 1 whatever the signals).
    kind : str
        One of :data:`FEATURE_KINDS` (default ``psd``).
    log_psd : LogPSDSettings or None
        Kind ``log_psd`` only (default ``LogPSDSettings()``); must be None for other kinds.
    transmissibility : TransmissibilitySettings or None
        Kind ``transmissibility`` only (default ``TransmissibilitySettings()``); must be None
        for other kinds.

    Raises
    ------
    ValueError
        Unknown kind, a settings node of another kind, a normalisation for a kind other
        than ``psd``, or any invalid value (the message names the key and the value).
    """

    bin_width_hz: float = BIN_WIDTH_HZ
    n_bins: int = N_BINS
    welch: WelchSettings = field(default_factory=WelchSettings)
    normalisation: str | None = None
    windows: WindowSettings = field(default_factory=WindowSettings)
    sections: tuple[int, ...] | None = None
    min_record_s: float = 2.0
    kind: str = "psd"
    log_psd: LogPSDSettings | None = None
    transmissibility: TransmissibilitySettings | None = None

    def __post_init__(self) -> None:
        if self.kind not in FEATURE_KINDS:
            raise ValueError(f"kind = {self.kind!r}; expected one of {FEATURE_KINDS}")
        if not self.bin_width_hz > 0:
            raise ValueError(f"bins.width_hz = {self.bin_width_hz!r}; expected > 0")
        if int(self.n_bins) != self.n_bins or self.n_bins < 1:
            raise ValueError(f"bins.count = {self.n_bins!r}; expected an integer >= 1")
        if self.normalisation is None:  # the default depends on the kind
            object.__setattr__(self, "normalisation",
                               "per_channel_max" if self.kind == "psd" else "none")
        if self.normalisation not in NORMALISATIONS:
            raise ValueError(
                f"normalisation = {self.normalisation!r}; expected one of {NORMALISATIONS}"
            )
        if self.kind != "psd" and self.normalisation != "none":
            raise ValueError(
                f"normalisation = {self.normalisation!r} with kind = {self.kind!r}: "
                "normalisation applies to kind 'psd' only; set normalisation: none"
            )
        for kind, settings_type in _KIND_SETTINGS.items():
            settings = getattr(self, kind)
            if kind == self.kind and settings is None:
                object.__setattr__(self, kind, settings_type())
            elif kind != self.kind and settings is not None:
                raise ValueError(
                    f"{kind} settings are given but kind = {self.kind!r}: set kind: {kind} "
                    f"or remove the {kind} node"
                )
        if not self.min_record_s > 0:
            raise ValueError(f"min_record_s = {self.min_record_s!r}; expected > 0")
        two_segments_s = self.welch.segment_s * (2.0 - self.welch.overlap)
        if self.kind == "transmissibility" and self.min_record_s < two_segments_s - 1e-9:
            raise ValueError(
                f"min_record_s = {self.min_record_s!r} with kind = 'transmissibility': expected "
                f">= welch.segment_s * (2 - welch.overlap) = {two_segments_s:g} s (two Welch "
                "segments; one gives a coherence of 1 whatever the signals)"
            )

    _KEYS = tuple(FEATURES)  # the group's keys (damperml.schema.FEATURES)

    @classmethod
    def from_mapping(cls, cfg: Mapping | FeatureConfig) -> FeatureConfig:
        """Build from a ``features`` config mapping (or return a FeatureConfig unchanged).

        Parameters
        ----------
        cfg : mapping
            ``{kind, bins: {width_hz, count}, welch: {window, segment_s, overlap, detrend},
            normalisation, log_psd: {floor, reference}, transmissibility: {coherence,
            ratios}, windows: {length_m, overlap}, sections, min_record_s}``; missing keys
            take the defaults (``normalisation``: ``per_channel_max`` for kind ``psd``,
            ``none`` for the others); ``version``, ``campaign`` and ``description`` are
            allowed and ignored here.

        Raises
        ------
        damperml.schema.ConfigError
            A ValueError: an unknown key or a value :data:`damperml.schema.FEATURES` refuses,
            named with its path (``features.welch.overlap = 1.0: must be in [0, 1)``).
        ValueError
            Values that conflict with each other (see the class).
        """
        if isinstance(cfg, FeatureConfig):
            return cfg
        cfg = dict(validate(cfg, FEATURES, "features").items())
        bins = dict((cfg.get("bins") or {}).items())
        welch = dict((cfg.get("welch") or {}).items())
        windows = dict((cfg.get("windows") or {}).items())
        try:
            welch_s = WelchSettings(**{k: (float(v) if k in ("segment_s", "overlap") else str(v))
                                       for k, v in welch.items()})
            windows_s = WindowSettings(**{k: (None if v is None else float(v))
                                          for k, v in windows.items()})
            kind_settings = {}
            for kind, settings_type in _KIND_SETTINGS.items():
                node = cfg.get(kind)
                if node is not None:
                    kind_settings[kind] = settings_type(**dict(node.items()))
        except TypeError as err:
            raise ValueError(f"features config: {err}") from None
        sections = cfg.get("sections")
        normalisation = cfg.get("normalisation")
        return cls(
            bin_width_hz=float(bins.get("width_hz", BIN_WIDTH_HZ)),
            n_bins=int(bins.get("count", N_BINS)),
            welch=welch_s,
            normalisation=None if normalisation is None else str(normalisation),
            windows=windows_s,
            sections=None if sections is None else tuple(int(s) for s in sections),
            min_record_s=float(cfg.get("min_record_s", 2.0)),
            kind=str(cfg.get("kind", "psd")),
            **kind_settings,
        )

    def to_dict(self) -> dict[str, Any]:
        """The config as plain JSON types, in the layout :meth:`from_mapping` reads.

        What defines the features and nothing else: kind ``psd`` gives exactly the layout
        of the study's datasets (no ``kind`` key, so their manifests and content hashes
        stay as they were); the other kinds add ``kind`` and their settings node and leave
        out ``normalisation`` (always ``none`` for them).
        """
        out: dict[str, Any] = {
            "bins": {"width_hz": self.bin_width_hz, "count": self.n_bins},
            "welch": asdict(self.welch),
            "normalisation": self.normalisation,
            "windows": asdict(self.windows),
            "sections": None if self.sections is None else list(self.sections),
            "min_record_s": self.min_record_s,
        }
        if self.kind != "psd":
            del out["normalisation"]
            out["kind"] = self.kind
            out[self.kind] = asdict(getattr(self, self.kind))
        return out

    @property
    def freqs_hz(self) -> np.ndarray:
        """Centres [Hz] of the bins or bands, shape (n_bins,): the features' row axis."""
        return bin_centres_hz(self.bin_width_hz, self.n_bins)

    def columns(self, channels: Sequence[str] = CHANNELS) -> tuple[str, ...]:
        """Names of the feature columns (the matrices' last axis) for a run's ``channels``.

        ``psd`` and ``log_psd``: the channels themselves; ``transmissibility``:
        :func:`damperml.ml.transmissibility.transmissibility_columns` (``H_z_1L`` ..,
        ``coh_..``, ``lr_..``, ``lt_..``), which needs the channels of
        :data:`damperml.channels.CHANNELS`.
        """
        if self.kind != "transmissibility":
            return tuple(str(c) for c in channels)
        return transmissibility_columns(coherence=self.transmissibility.coherence,
                                        ratios=self.transmissibility.ratios)


# --------------------------------------------------------------------------------------------
# PSD and bins
# --------------------------------------------------------------------------------------------


def bin_centres_hz(bin_width_hz: float = BIN_WIDTH_HZ, n_bins: int = N_BINS) -> np.ndarray:
    """Centres [Hz] of the bins ``[w i, w (i + 1))``, ``i = 0 .. n_bins - 1``, shape (n_bins,).

    Examples
    --------
    >>> c = bin_centres_hz()
    >>> c.shape, round(float(c[0]), 2), round(float(c[-1]), 2)
    ((91,), 0.11, 19.91)
    """
    return (np.arange(int(n_bins)) + 0.5) * float(bin_width_hz)


def psd_nfft(fs_hz: float, nperseg: int, bin_width_hz: float = BIN_WIDTH_HZ) -> int:
    """FFT length for Welch: >= ``nperseg`` and, where possible, a grid that divides the bins.

    With ``fs / bin_width = p / q`` in lowest terms (200 / 0.22 = 10000 / 11), ``nfft`` a
    multiple of ``p`` puts exactly ``q * nfft / p`` grid points in every bin (11 at
    nfft = 10000, 200 Hz). If ``p`` would exceed 2**18 the grid is only made fine (>= 8
    points per bin) and bins hold 8 or 9 points.

    Parameters
    ----------
    fs_hz : float
        Sampling rate [Hz].
    nperseg : int
        Welch segment length [samples].
    bin_width_hz : float
        Bin width [Hz].

    Returns
    -------
    int
    """
    fs = Fraction(fs_hz).limit_denominator(10_000)
    bw = Fraction(bin_width_hz).limit_denominator(10_000)
    exact = abs(float(fs) - fs_hz) <= 1e-12 * fs_hz and abs(float(bw) - bin_width_hz) <= 1e-12
    base = (fs / bw).numerator
    if exact and base <= _MAX_ALIGNED_NFFT:
        return base * max(1, math.ceil(nperseg / base))
    return max(int(nperseg), math.ceil(8 * fs_hz / bin_width_hz))


@dataclass(frozen=True)
class BinnedPSD:
    """Binned PSDs of several channels with labelled axes.

    Attributes
    ----------
    values : ndarray, shape (n_bins, n_channels)
        Bin means of the PSD [(m/s^2)^2/Hz] or, after normalisation, dimensionless.
    freqs_hz : ndarray, shape (n_bins,)
        Bin centres [Hz].
    channels : tuple of str
        Channel names (columns).
    normalisation : str
        ``"none"`` for physical units, else the applied normalisation.
    resolution_hz : float
        True frequency resolution ``fs / nperseg`` of the Welch estimate [Hz].
    nperseg, nfft, n_segments, n_samples : int
        Welch segment length, FFT length, number of averaged segments, record length.
    """

    values: np.ndarray
    freqs_hz: np.ndarray
    channels: tuple[str, ...]
    normalisation: str
    resolution_hz: float
    nperseg: int
    nfft: int
    n_segments: int
    n_samples: int

    def to_frame(self) -> pd.DataFrame:
        """The values as a DataFrame (index: bin centre [Hz], columns: channels)."""
        return pd.DataFrame(self.values, index=pd.Index(self.freqs_hz, name="freq_hz"),
                            columns=pd.Index(self.channels, name="channel"))


def segment_length(n: int, fs_hz: float, welch: WelchSettings = WelchSettings()) -> tuple[int, int]:
    """Welch segment length and overlap [samples] for a record of ``n`` samples.

    ``segment_s`` is the *shortest* segment: with ``k`` the number of such segments that fit,
    the segments are stretched so that ``k`` of them tile the record (scipy would leave up to
    one hop of samples unused at the end: 28 % of section 3 at 100 km/h). A record shorter
    than one segment is one segment.

    Parameters
    ----------
    n : int
        Record length [samples].
    fs_hz : float
        Sampling rate [Hz].
    welch : WelchSettings

    Returns
    -------
    nperseg, noverlap : int
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"n = {n!r}; expected >= 1")
    shortest = max(1, min(round(welch.segment_s * fs_hz), n))
    hop = shortest - min(math.floor(welch.overlap * shortest), shortest - 1)
    k = 1 + (n - shortest) // hop
    def noverlap(length: int) -> int:
        return min(math.floor(welch.overlap * length), length - 1)

    nperseg = min(n, math.floor(n / (1 + (k - 1) * (1 - welch.overlap))))
    # integer rounding of the overlap can make k segments overrun the record by a little
    while nperseg > shortest and (k - 1) * (nperseg - noverlap(nperseg)) + nperseg > n:
        nperseg -= 1
    nperseg = max(nperseg, shortest)
    return nperseg, noverlap(nperseg)


def welch_psd(
    acc: np.ndarray, fs_hz: float, welch: WelchSettings = WelchSettings(),
    bin_width_hz: float = BIN_WIDTH_HZ, max_freq_hz: float | None = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, int | float]]:
    """One-sided Welch PSD of each column of ``acc`` on the bin-aligned grid of :func:`psd_nfft`.

    Equal (to rounding) to ``scipy.signal.welch(acc, fs, window, nperseg, noverlap, nfft,
    detrend, scaling="density", axis=0)`` (:func:`damperml.ml.spectral.welch_spectra`, all
    channels at once: scipy's per-call overhead and its least-squares detrend made it ~10x
    slower here), with the segments of :func:`segment_length`.

    Parameters
    ----------
    acc : ndarray, shape (n,) or (n, n_channels)
        Uniformly sampled signals [m/s^2].
    fs_hz : float
        Sampling rate [Hz].
    welch : WelchSettings
    bin_width_hz : float
        Bin width [Hz] the grid is aligned to.
    max_freq_hz : float, optional
        Return only grid frequencies below this [Hz] (saves time; the spectrum is the same).

    Returns
    -------
    freqs : ndarray, shape (n_freq,)
        Grid frequencies ``k fs / nfft`` [Hz], ``n_freq = nfft // 2 + 1`` unless cut by
        ``max_freq_hz``.
    psd : ndarray, shape (n_freq, n_channels)
        PSD [(unit)^2/Hz]; ``sum(psd) * fs / nfft`` is the (window-weighted) mean square of
        the detrended record.
    info : dict
        ``nperseg``, ``noverlap``, ``nfft``, ``n_segments``, ``resolution_hz``.
    """
    x = np.asarray(acc, dtype=np.float64)
    x = x[:, None] if x.ndim == 1 else x
    nperseg, noverlap = segment_length(x.shape[0], fs_hz, welch)
    s = welch_spectra(x, fs_hz, nperseg, noverlap, psd_nfft(fs_hz, nperseg, bin_width_hz),
                      window=welch.window, detrend=welch.detrend, max_freq_hz=max_freq_hz)
    info = {"nperseg": nperseg, "noverlap": noverlap, "nfft": s.nfft,
            "n_segments": s.n_segments, "resolution_hz": fs_hz / nperseg}
    return s.freqs_hz, s.pxx, info


def _bin_index(freqs: np.ndarray, bin_width_hz: float, n_bins: int) -> np.ndarray:
    # the tiny offset puts grid points that sit on a bin edge (k * w up to rounding) in the
    # bin that starts there, as the half-open definition [w i, w (i + 1)) requires
    idx = np.floor(freqs / bin_width_hz + 1e-9).astype(np.int64)
    return idx[idx < n_bins]


def bin_psd(freqs: np.ndarray, psd: np.ndarray, bin_width_hz: float = BIN_WIDTH_HZ,
            n_bins: int = N_BINS) -> np.ndarray:
    """Mean of the PSD samples in each bin ``[w i, w (i + 1))`` (section 7.1).

    Parameters
    ----------
    freqs : ndarray, shape (m,)
        Ascending grid frequencies [Hz] starting at 0.
    psd : ndarray, shape (m, n_channels)
    bin_width_hz : float
    n_bins : int

    Returns
    -------
    ndarray, shape (n_bins, n_channels)

    Raises
    ------
    ValueError
        The grid does not reach the last bin or leaves a bin empty (grid coarser than a bin).
    """
    if freqs[-1] < n_bins * bin_width_hz - bin_width_hz / 2:
        raise ValueError(
            f"the PSD grid ends at {freqs[-1]:.3f} Hz, below the last bin "
            f"[{(n_bins - 1) * bin_width_hz:.2f}, {n_bins * bin_width_hz:.2f}) Hz: "
            "the sampling rate is too low"
        )
    idx = _bin_index(freqs, bin_width_hz, n_bins)
    counts = np.bincount(idx, minlength=n_bins)
    if np.any(counts == 0):
        raise ValueError(f"bins {np.flatnonzero(counts == 0).tolist()} hold no PSD sample")
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    return np.add.reduceat(psd[: idx.size], starts, axis=0) / counts[:, None]


def normalise_psd(values: np.ndarray, method: str) -> np.ndarray:
    """Normalise binned PSDs (bins x channels).

    Parameters
    ----------
    values : ndarray, shape (n_bins, n_channels)
        Non-negative binned PSDs.
    method : str
        ``per_channel_max`` (the study, section 7.1): each column divided by its maximum, so
        every PSD maximum is 1 and scaling a channel's signal changes nothing.
        ``matrix_max``: the whole matrix divided by its largest value (keeps the ratios
        between channels; invariant to scaling all channels together).
        ``log10_standardised``: log10 of each column relative to its maximum (clipped at
        1e-12), then zero mean and unit standard deviation over the bins of that column.
        ``none``: unchanged.
        A column (or matrix) that is all zero stays zero.

    Returns
    -------
    ndarray, shape (n_bins, n_channels)
    """
    v = np.asarray(values, dtype=np.float64)
    if method == "none":
        return v.copy()
    if method == "per_channel_max":
        peak = v.max(axis=0, keepdims=True)
        return np.divide(v, peak, out=np.zeros_like(v), where=peak > 0)
    if method == "matrix_max":
        peak = v.max()
        return v / peak if peak > 0 else np.zeros_like(v)
    if method == "log10_standardised":
        peak = v.max(axis=0, keepdims=True)
        rel = np.divide(v, peak, out=np.ones_like(v), where=peak > 0)
        logv = np.log10(np.maximum(rel, _LOG_FLOOR))
        mu = logv.mean(axis=0, keepdims=True)
        sd = logv.std(axis=0, keepdims=True)
        return np.divide(logv - mu, sd, out=np.zeros_like(v), where=sd > 0)
    raise ValueError(f"method = {method!r}; expected one of {NORMALISATIONS}")


def binned_psd(
    acc: np.ndarray,
    fs_hz: float,
    cfg: FeatureConfig | Mapping = FeatureConfig(),
    channels: Sequence[str] | None = None,
    normalise: bool = True,
) -> BinnedPSD:
    """Features of one record: Welch PSD per channel, 0.22 Hz bins up to 20.02 Hz, normalised.

    Parameters
    ----------
    acc : ndarray, shape (n,) or (n, n_channels)
        Uniformly sampled accelerations [m/s^2] (one section or window of a run).
    fs_hz : float
        Sampling rate [Hz]; must be >= 2 * n_bins * bin_width (40.04 Hz for the study).
    cfg : FeatureConfig or mapping
        Features config (bins, Welch settings, normalisation, ``min_record_s``).
    channels : sequence of str, optional
        Column names; default :data:`CHANNELS` for 36 columns, else ``ch0, ch1, ...``.
    normalise : bool
        Apply ``cfg.normalisation`` (default); ``False`` keeps physical units.

    Returns
    -------
    BinnedPSD
        ``values`` of shape (n_bins, n_channels) = (91, 36) for a run.

    Raises
    ------
    ValueError
        Record shorter than ``cfg.min_record_s``, non-finite values, sampling rate too low,
        or wrong channel count.

    Examples
    --------
    >>> fs = 200.0; t = np.arange(int(60 * fs)) / fs
    >>> b = binned_psd(np.sin(2 * np.pi * 7.0 * t), fs, normalise=False)
    >>> int(np.argmax(b.values[:, 0])), round(float(b.values[:, 0].sum() * 0.22), 3)
    (31, 0.5)
    """
    cfg = FeatureConfig.from_mapping(cfg)
    x = np.asarray(acc, dtype=np.float64)
    x = x[:, None] if x.ndim == 1 else x
    if x.ndim != 2:
        raise ValueError(f"acc has shape {np.shape(acc)}; expected (n,) or (n, n_channels)")
    if not fs_hz > 0:
        raise ValueError(f"fs_hz = {fs_hz!r}; expected > 0")
    if fs_hz / 2 < cfg.n_bins * cfg.bin_width_hz - 1e-9:
        raise ValueError(
            f"fs_hz = {fs_hz}: Nyquist {fs_hz / 2} Hz is below the last bin edge "
            f"{cfg.n_bins * cfg.bin_width_hz:.2f} Hz"
        )
    n = x.shape[0]
    if n < cfg.min_record_s * fs_hz - 1e-6:
        raise ValueError(
            f"acc has {n} samples = {n / fs_hz:.3f} s; expected >= min_record_s = "
            f"{cfg.min_record_s} s"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError("acc holds NaN or inf")
    if channels is None:
        n_ch = x.shape[1]
        channels = CHANNELS if n_ch == len(CHANNELS) else tuple(f"ch{i}" for i in range(n_ch))
    channels = tuple(str(c) for c in channels)
    if len(channels) != x.shape[1]:
        raise ValueError(f"channels has {len(channels)} names for {x.shape[1]} columns of acc")
    freqs, psd, info = welch_psd(x, fs_hz, cfg.welch, cfg.bin_width_hz,
                                 max_freq_hz=(cfg.n_bins + 0.5) * cfg.bin_width_hz)
    values = bin_psd(freqs, psd, cfg.bin_width_hz, cfg.n_bins)
    method = cfg.normalisation if normalise else "none"
    return BinnedPSD(
        values=normalise_psd(values, method),
        freqs_hz=bin_centres_hz(cfg.bin_width_hz, cfg.n_bins),
        channels=channels,
        normalisation=method,
        resolution_hz=float(info["resolution_hz"]),
        nperseg=int(info["nperseg"]),
        nfft=int(info["nfft"]),
        n_segments=int(info["n_segments"]),
        n_samples=n,
    )


def window_features(
    acc: np.ndarray,
    fs_hz: float,
    cfg: FeatureConfig | Mapping = FeatureConfig(),
    channels: Sequence[str] | SensorLayout | None = None,
) -> tuple[np.ndarray, float]:
    """The features of one record (a section or window of a run) of the configured kind.

    Parameters
    ----------
    acc : ndarray, shape (n, n_channels)
        Uniformly sampled accelerations [m/s^2].
    fs_hz : float
        Sampling rate [Hz].
    cfg : FeatureConfig or mapping
    channels : SensorLayout or sequence of str, optional
        The sensors of ``acc``'s columns (a run's :attr:`~damperml.runs.RunRecord.layout`),
        or their names (as :func:`binned_psd`). Kind ``transmissibility`` pairs the axlebox
        and frame sensors by their tags, so it needs a layout; bare names (or none) mean the
        study's 36 channels (:func:`damperml.channels.study_layout`).

    Returns
    -------
    values : ndarray, shape (n_bins, K), float64
        ``psd``: the normalised binned PSD (:func:`binned_psd`), K = n_channels;
        ``log_psd``: :func:`damperml.ml.transmissibility.log10_psd` of the binned PSD in
        physical units [-], K = n_channels; ``transmissibility``: band means of |H1| and
        coherence and the log10 ratios [-], K = ``len(cfg.columns())`` (42 by default).
    resolution_hz : float
        True frequency resolution ``fs / nperseg`` of the Welch estimate [Hz].

    Raises
    ------
    ValueError
        As :func:`binned_psd` or
        :func:`damperml.ml.transmissibility.transmissibility_features`; kind
        ``transmissibility`` with bare channel names other than ``CHANNELS``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> acc = rng.standard_normal((4000, 36))
    >>> acc[:, 16:32] = 0.5 * acc[:, :16]            # every frame = half its axlebox
    >>> cfg = FeatureConfig(kind="transmissibility", bin_width_hz=1.0, n_bins=20,
    ...                     welch=WelchSettings(segment_s=2.0), min_record_s=3.0)
    >>> values, resolution_hz = window_features(acc, 200.0, cfg)
    >>> values.shape, bool(np.allclose(values[:, :16], 0.5)), resolution_hz
    ((20, 42), True, 0.5)
    """
    cfg = FeatureConfig.from_mapping(cfg)
    layout = channels if isinstance(channels, SensorLayout) else None
    names = layout.names if layout is not None else channels
    if cfg.kind == "psd":
        b = binned_psd(acc, fs_hz, cfg, channels=names)
        return b.values, b.resolution_hz
    if cfg.kind == "log_psd":
        b = binned_psd(acc, fs_hz, cfg, channels=names, normalise=False)
        return (log10_psd(b.values, floor=cfg.log_psd.floor, reference=cfg.log_psd.reference),
                b.resolution_hz)
    if layout is None and names is not None and tuple(names) != CHANNELS:
        raise ValueError("kind = 'transmissibility' pairs axlebox and frame sensors by their "
                         "tags: pass the run's SensorLayout as channels (bare names must be "
                         "damperml.channels.CHANNELS in that order)")
    settings = cfg.transmissibility
    values, _ = transmissibility_features(
        acc, fs_hz, layout=layout, bands_hz=band_edges_hz(cfg.bin_width_hz, cfg.n_bins),
        segment_s=cfg.welch.segment_s, overlap=cfg.welch.overlap, detrend=cfg.welch.detrend,
        window=cfg.welch.window, coherence=settings.coherence, ratios=settings.ratios,
    )
    return values, fs_hz / round(cfg.welch.segment_s * fs_hz)


# --------------------------------------------------------------------------------------------
# Sections and windows of a run
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AnalysisWindow:
    """A stretch of track analysed as one sample.

    Attributes
    ----------
    section : int
        Track section number.
    window : int
        Window index within the section (0 for the study's whole-section windows).
    start_m, end_m : float
        Nominal bounds [m], half-open ``[start_m, end_m)``.
    """

    section: int
    window: int
    start_m: float
    end_m: float


def analysis_windows(
    sections: Sequence[tuple[int, float, float]], windows: WindowSettings = WindowSettings(),
    numbers: Sequence[int] | None = None,
) -> list[AnalysisWindow]:
    """Cut track sections into analysis windows.

    Parameters
    ----------
    sections : sequence of (number, start_m, end_m)
        Half-open section bounds [m].
    windows : WindowSettings
        ``length_m = None``: one window per section. Else windows of ``length_m`` every
        ``length_m * (1 - overlap)``, as many as fit, centred in the section; a section
        shorter than ``length_m`` is one window.
    numbers : sequence of int, optional
        Only these sections (all given ones must exist).

    Returns
    -------
    list of AnalysisWindow
        Ordered by section number, then window.

    Raises
    ------
    ValueError
        A requested section number is not among ``sections``.
    """
    secs = sorted((int(n), float(a), float(b)) for n, a, b in sections)
    if numbers is not None:
        known = {s[0] for s in secs}
        missing = sorted({int(k) for k in numbers} - known)
        if missing:
            raise ValueError(
                f"sections = {missing} are not among the run's sections {sorted(known)}"
            )
        secs = [s for s in secs if s[0] in {int(k) for k in numbers}]
    out = []
    for number, start, end in secs:
        length = end - start
        L = windows.length_m
        # end - start can exceed a section exactly L long by an ulp: still one window
        if L is None or length <= L * (1.0 + 1e-12):
            out.append(AnalysisWindow(number, 0, start, end))
            continue
        hop = L * (1.0 - windows.overlap)
        n_win = math.floor((length - L) / hop + 1e-9) + 1
        offset = (length - L - (n_win - 1) * hop) / 2.0
        for j in range(n_win):
            a = start + offset + j * hop
            out.append(AnalysisWindow(number, j, a, a + L))
    return out


_META_RESERVED = {"run_id", "campaign", "scenario", "category", "damper_fractions", "speed_kmh",
                  "seed", "sections", "fs_hz", "run_format",
                  # how the inputs are identified, not what the run is
                  "hash_schema",
                  # what the file holds, not what the run is: the same run, the same rows
                  "contact_outputs"}


def _scalar_meta(meta: Mapping) -> dict[str, Any]:
    """Scalar meta entries as table columns; one level of mappings flattened as ``key_sub``.

    ``None`` values are left out, so e.g. ``sensor_noise: null`` adds no column and
    ``sensor_noise: {std_ms2: 0.05}`` adds ``sensor_noise_std_ms2``.
    """
    scalar = (bool, int, float, str)
    out = {}
    for k, v in sorted(meta.items()):
        if k in _META_RESERVED or v is None:
            continue
        if isinstance(v, scalar):
            out[k] = v
        elif isinstance(v, Mapping):
            out.update({f"{k}_{kk}": vv for kk, vv in sorted(v.items()) if isinstance(vv, scalar)})
    return out


def run_features(record: RunRecord, cfg: FeatureConfig | Mapping) -> tuple[np.ndarray, list[dict]]:
    """Features and table rows for every analysis window of one run.

    Parameters
    ----------
    record : RunRecord
        A run read by :func:`damperml.runs.read_run`.
    cfg : FeatureConfig or mapping

    Returns
    -------
    X : ndarray, shape (n_windows, n_bins, K), float64
        The features of each window (:func:`window_features`; K = 36 for ``psd`` and
        ``log_psd``, the columns :meth:`FeatureConfig.columns` names).
    rows : list of dict
        One per window: ``run_id, run_hash, campaign, scenario, category, speed_kmh, seed,
        section, window, start_m, end_m, n_samples, resolution_hz, fault_1L .. fault_4R``
        and every other scalar entry of the run's meta (e.g. ``payload_factor``, ``track``;
        one level of nested mappings flattened: ``sensor_noise_std_ms2``).

    Notes
    -----
    A window is clipped to the distance the run covers; a window with less than
    ``min_record_s`` of data (a run that stops early) is skipped and logged.
    """
    cfg = FeatureConfig.from_mapping(cfg)
    meta = record.meta
    fs = record.fs_hz
    d = record.distance_m
    # the run file is where a fault vector enters this stage: its one form, checked there
    fractions = DamperFractions(meta.get("damper_fractions"), owner=f"run {record.run_id!r}")
    base = {
        "run_id": record.run_id,
        "run_hash": record.content_hash,
        "campaign": str(meta["campaign"]),
        "scenario": str(meta["scenario"]),
        "category": int(meta["category"]),
        "speed_kmh": float(meta["speed_kmh"]),
        "seed": int(meta["seed"]),
    }
    faults = {f"fault_{k}": f for k, f in fractions.as_dict().items()}
    extras = _scalar_meta(meta)
    layout = record.layout
    Xs, rows = [], []
    for w in analysis_windows(record.sections, cfg.windows, cfg.sections):
        i0, i1 = np.searchsorted(d, [w.start_m, w.end_m], side="left")
        if i1 - i0 < cfg.min_record_s * fs - 1e-6:
            log.warning("run %s: section %d window %d [%.1f, %.1f) m has %d samples "
                        "(< %.1f s): skipped", record.run_id, w.section, w.window, w.start_m,
                        w.end_m, i1 - i0, cfg.min_record_s)
            continue
        values, resolution_hz = window_features(record.acc[i0:i1], fs, cfg, channels=layout)
        Xs.append(values)
        rows.append({**base, "section": w.section, "window": w.window,
                     "start_m": float(d[i0]), "end_m": float(d[i1 - 1]),
                     "n_samples": int(i1 - i0), "resolution_hz": resolution_hz,
                     **faults, **extras})
    n_columns = len(cfg.columns(record.channels))
    X = np.stack(Xs) if Xs else np.zeros((0, cfg.n_bins, n_columns))
    return X, rows


def build_dataset(
    run_paths: Iterable[str | os.PathLike],
    features_cfg: Mapping,
    version: str,
    out_dir: str | os.PathLike,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> Path:
    """Compute features for a set of runs and write dataset version ``out_dir/version``.

    Parameters
    ----------
    run_paths : iterable of path-like
        Run files (:func:`damperml.runs.write_run`); processed in sorted path order, so the
        row order does not depend on the order given.
    features_cfg : mapping
        A ``features`` config of any kind (see :class:`damperml.ml.features.FeatureConfig`).
    version : str
        Dataset version name, e.g. ``"study-v1"`` (letters, digits, ``.``, ``_``, ``-``).
    out_dir : path-like
        The features directory (``data/features``); the dataset goes to ``out_dir/version``.
    progress : callable, optional
        Wraps the iterable of run paths, e.g. ``tqdm.tqdm``.

    Returns
    -------
    Path
        The dataset directory.

    Raises
    ------
    ValueError
        Bad version name, no run paths, duplicate run ids, bad features config or run file.
    FileExistsError
        ``out_dir/version`` exists with different content (a new dataset needs a new
        version name). If it exists with identical content, nothing is written.
    """
    version = check_version_name(version)
    cfg = FeatureConfig.from_mapping(features_cfg)
    paths = sorted(Path(p) for p in run_paths)
    if not paths:
        raise ValueError("run_paths is empty: no run files to build a dataset from")
    blocks: list[np.ndarray] = []
    rows: list[dict] = []
    sources: dict[str, str] = {}
    channels: tuple[str, ...] | None = None  # the first run's: every run must have them
    for p in progress(paths) if progress else paths:
        record = read_run(p)
        if record.run_id in sources:
            raise ValueError(f"run_paths: run_id {record.run_id!r} appears twice (at {p})")
        if channels is None:
            channels = record.channels
        elif record.channels != channels:
            raise ValueError(f"run {record.run_id!r} ({p}) has another sensor layout than the "
                             f"dataset's first run {next(iter(sources))!r} "
                             f"({channel_difference(record.channels, channels)}); one dataset "
                             "holds runs of one layout (build one per vehicle layout)")
        sources[record.run_id] = record.content_hash
        X_run, rows_run = run_features(record, cfg)
        blocks.append(X_run)
        rows.extend(rows_run)
    if not rows:
        raise ValueError("no sample: every window of every run was skipped (see the log)")
    X = np.ascontiguousarray(np.concatenate(blocks, axis=0), dtype=np.float32)
    table = pd.DataFrame(rows)
    table.insert(0, "sample", np.arange(len(table), dtype=np.int64))

    # the channel axis holds the feature columns: the 36 channels, or the transmissibility
    # quantities; the manifest stores them and the features config
    ds = FeatureDataset(
        X=X, table=table, freqs_hz=cfg.freqs_hz, channels=cfg.columns(channels),
        version=version, content_hash="", features_config=cfg.to_dict(),
        source_runs=dict(sorted(sources.items())),
    )
    return save_dataset(ds, out_dir, version)
