"""Track irregularities: the German track spectrum (formulas 12-13) and their synthesis.

:class:`GermanSpectrum` holds the spectrum's parameters; :class:`TrackIrregularities` is a
seeded harmonic synthesis of the vertical and lateral profile of each rail with first and
second derivatives with respect to distance; :func:`irregularity_statistics` and
:func:`compare_with_paper` put a realisation's statistics next to Tab. 3/4. Configs are
``conf/irregularity/german_high.yaml`` (the study's values) and ``german_low.yaml``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from damperml.io import load_config_group, to_plain
from damperml.schema import IRREGULARITY, IRREGULARITY_SYNTHESIS, SPECTRUM, validate
from damperml.sim.track import TrackLayout, load_track

__all__ = [
    "BAND_EDGES_M",
    "IRREGULARITY_KEYS",
    "LATERAL_RAILS",
    "PAPER_TAB3",
    "PAPER_TAB4",
    "PROFILE_CHANNELS",
    "SPACINGS",
    "STAT_COLUMNS",
    "STAT_ROWS",
    "GermanSpectrum",
    "TrackIrregularities",
    "compare_with_paper",
    "expected_window_std",
    "irregularity_statistics",
    "load_irregularities",
    "wavelength_band_statistics",
]


@dataclass(frozen=True)
class GermanSpectrum:
    """German track irregularity spectrum (formulas 12-13 of the damper study).

    One-sided PSDs per unit wavenumber ``Omega`` [rad/m]; the variance of a profile over a
    band is ``integral S(Omega) dOmega`` over positive wavenumbers only::

        S_v(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2) (Omega^2 + Omega_c^2))   # level
        S_a(Omega) = A_a Omega_c^2 / ((Omega^2 + Omega_r^2) (Omega^2 + Omega_c^2))   # alignment

    The paper prints ``(Omega^2 + Omega_z^2)(Omega^2 + Omega_y^2)`` in (12) and ``Omega_f`` in
    (13) but defines only ``Omega_c`` and ``Omega_r``: these are typos for ``Omega_r`` and
    ``Omega_c`` (the published German spectrum; ../shared/reference/track.md).

    Parameters
    ----------
    a_vertical : float
        ``A_v`` [m rad] (high disturbance: 1.080e-6, the paper's value).
    a_alignment : float
        ``A_a`` [m rad] (high: 6.125e-7).
    a_gauge : float
        ``A_g`` [m rad] (high: 1.032e-7); used by :meth:`psd_gauge` only.
    omega_c, omega_r, omega_s : float
        Corner wavenumbers [rad/m]: 0.8246, 0.0206, 0.4380.
    half_gauge_m : float
        ``b`` [m] of the cross-level spectrum (0.75).
    name : str
        Label, e.g. ``"german_high"``.

    Raises
    ------
    ValueError
        A negative amplitude or a non-positive corner wavenumber.
    """

    a_vertical: float = 1.080e-6
    a_alignment: float = 6.125e-7
    a_gauge: float = 1.032e-7
    omega_c: float = 0.8246
    omega_r: float = 0.0206
    omega_s: float = 0.4380
    half_gauge_m: float = 0.75
    name: str = "german_high"

    def __post_init__(self) -> None:
        for field_name in ("a_vertical", "a_alignment", "a_gauge"):
            value = getattr(self, field_name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{field_name} = {value!r} must be a finite amplitude >= 0")
        for field_name in ("omega_c", "omega_r", "omega_s", "half_gauge_m"):
            value = getattr(self, field_name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{field_name} = {value!r} must be positive and finite")
        if self.omega_c <= self.omega_r:
            raise ValueError(
                f"omega_c = {self.omega_c!r} must exceed omega_r = {self.omega_r!r}"
            )

    @classmethod
    def high(cls) -> GermanSpectrum:
        """High-disturbance parameter set (the paper's A_v, A_a)."""
        return cls(name="german_high")

    @classmethod
    def low(cls) -> GermanSpectrum:
        """Low-disturbance parameter set (../shared/reference/track.md)."""
        return cls(a_vertical=4.032e-7, a_alignment=2.119e-7, a_gauge=5.32e-8, name="german_low")

    def amplitude(self, direction: str) -> float:
        """``A`` [m rad] of ``direction`` ``"vertical"`` (``"z"``) or ``"lateral"`` (``"y"``)."""
        if direction in ("vertical", "z"):
            return self.a_vertical
        if direction in ("lateral", "alignment", "y"):
            return self.a_alignment
        raise ValueError(f"direction = {direction!r}; expected 'vertical' or 'lateral'")

    def _shape(self, omega: Any) -> np.ndarray:
        o2 = np.asarray(omega, dtype=float) ** 2
        return self.omega_c**2 / ((o2 + self.omega_r**2) * (o2 + self.omega_c**2))

    def psd(self, omega: Any, direction: str = "vertical") -> np.ndarray:
        """One-sided PSD [m^2/(rad/m)] of level (formula 12) or alignment (formula 13).

        Parameters
        ----------
        omega : array_like
            Wavenumber [rad/m], any shape.
        direction : {"vertical", "lateral"}
        """
        return self.amplitude(direction) * self._shape(omega)

    def psd_vertical(self, omega: Any) -> np.ndarray:
        """Formula 12: vertical level PSD [m^2/(rad/m)]."""
        return self.psd(omega, "vertical")

    def psd_lateral(self, omega: Any) -> np.ndarray:
        """Formula 13: alignment PSD [m^2/(rad/m)]."""
        return self.psd(omega, "lateral")

    def psd_crosslevel(self, omega: Any) -> np.ndarray:
        """Cross-level (roll angle) PSD [rad^2/(rad/m)] of the reference note, ``b`` = 0.75 m."""
        o2 = np.asarray(omega, dtype=float) ** 2
        return (
            self.a_vertical / self.half_gauge_m**2 * self.omega_c**2 * o2
            / ((o2 + self.omega_r**2) * (o2 + self.omega_c**2) * (o2 + self.omega_s**2))
        )

    def psd_gauge(self, omega: Any) -> np.ndarray:
        """Gauge PSD [m^2/(rad/m)]: the cross-level form with ``A_g`` and no ``1/b^2``."""
        o2 = np.asarray(omega, dtype=float) ** 2
        return (
            self.a_gauge * self.omega_c**2 * o2
            / ((o2 + self.omega_r**2) * (o2 + self.omega_c**2) * (o2 + self.omega_s**2))
        )

    def band_variance(self, omega_lo: Any, omega_hi: Any, direction: str = "vertical",
                      derivative: int = 0) -> Any:
        """Closed-form variance over a band of the profile or of its derivative along ``s``.

        ``integral_{omega_lo}^{omega_hi} Omega^(2 d) S(Omega) dOmega`` (one-sided) for
        ``d = derivative``: the variance [m^2] of the profile (0), of its slope [-] (1) or of
        its curvature [1/m^2] (2); at speed ``V`` the rail acceleration variance is
        ``V^4`` times the last. Partial fractions of ``Omega^(2 d) Omega_c^2 /
        ((O^2+Or^2)(O^2+Oc^2))`` give arctangents (and for ``d = 2`` a linear term: the
        curvature spectrum is white above ``Omega_c``). Vectorised over the bounds.

        Parameters
        ----------
        omega_lo, omega_hi : float or array_like
            Band limits [rad/m].
        direction : {"vertical", "lateral"}
        derivative : {0, 1, 2}

        Returns
        -------
        float or ndarray
        """
        if derivative not in (0, 1, 2):
            raise ValueError(f"derivative = {derivative!r}; expected 0, 1 or 2")
        oc, orr = self.omega_c, self.omega_r
        scale = oc**2 / (oc**2 - orr**2)

        def antiderivative(o):
            o = np.asarray(o, dtype=float)
            at_r, at_c = np.arctan(o / orr), np.arctan(o / oc)
            if derivative == 0:
                return scale * (at_r / orr - at_c / oc)
            if derivative == 1:
                return scale * (oc * at_c - orr * at_r)
            return scale * ((oc**2 - orr**2) * o + orr**3 * at_r - oc**3 * at_c)

        return self.amplitude(direction) * (antiderivative(omega_hi) - antiderivative(omega_lo))

    @classmethod
    def from_config(cls, cfg: Mapping) -> GermanSpectrum:
        """Build from the ``spectrum`` node of ``conf/irregularity/*.yaml``."""
        cfg = dict(to_plain(validate(cfg, SPECTRUM, "irregularity.spectrum")))
        known = {
            "a_vertical_m_rad": "a_vertical",
            "a_alignment_m_rad": "a_alignment",
            "a_gauge_m_rad": "a_gauge",
            "omega_c_rad_m": "omega_c",
            "omega_r_rad_m": "omega_r",
            "omega_s_rad_m": "omega_s",
            "half_gauge_m": "half_gauge_m",
            "name": "name",
        }
        kwargs = {known[k]: (v if k == "name" else float(v)) for k, v in cfg.items() if k in known}
        return cls(**kwargs)


PROFILE_CHANNELS: tuple[str, ...] = ("z_left", "z_right", "y_left", "y_right")
"""Irregularity profiles: vertical (z, up) and lateral (y, to the left) of each rail."""


SPACINGS = ("log_jitter", "log", "uniform")


LATERAL_RAILS = ("independent", "common")


IRREGULARITY_KEYS: tuple[str, ...] = tuple(IRREGULARITY_SYNTHESIS)
"""Synthesis keys of an ``irregularity`` config besides ``spectrum``, ``seed`` and ``name``
(:data:`damperml.schema.IRREGULARITY_SYNTHESIS`)."""


class TrackIrregularities:
    """Seeded harmonic realisation of the German spectrum for each rail and direction.

    Each of the four profiles (:data:`PROFILE_CHANNELS`) is an independent sum of
    ``n_harmonics`` cosines, as in the study ("each rail and direction", 200 harmonics,
    wavelengths 5-1000 m)::

        r(s) = sum_k a_k cos(Omega_k s + phi_k),   phi_k ~ U[0, 2 pi),
        a_k = sqrt(2 * integral_{bin k} S(Omega) dOmega)

    The band ``[2 pi / wavelength_max_m, 2 pi / wavelength_min_m]`` is cut into
    ``n_harmonics = round(harmonics_per_decade * log10(wavelength_max_m / wavelength_min_m))``
    bins, so a wider band keeps the spacing: 87 per decade gives the study's 200 over
    5-1000 m, 261 over 1-1000 m and 287 over 0.5-1000 m. ``a_k`` uses the exact integral of the
    one-sided spectrum over bin ``k`` (width ``dOmega_k``), so ``sum a_k^2 / 2`` equals the band
    integral of S exactly.

    Harmonic spacing (``spacing``):

    * ``"log_jitter"`` (default): log-spaced bin edges, ``Omega_k`` drawn uniformly inside its
      bin, independently per profile and seed. The frequencies are incommensurate, so the
      profile never repeats (a uniform grid would repeat every ``2 pi / dOmega`` ~ 1005 m and
      hand the test section the training sections' irregularity).
    * ``"log"``: log-spaced bins, ``Omega_k`` at the geometric bin centre (no repeat either,
      but the same frequencies for every seed).
    * ``"uniform"``: equal bins ``dOmega``, ``Omega_k`` at bin centres: the classical method;
      ``r(s + P)`` with ``P = 2 pi / dOmega`` is ``r(s)`` with every phase rotated by the same
      angle (the envelope repeats exactly). For comparison only.

    Parameters
    ----------
    spectrum : GermanSpectrum
    harmonics_per_decade : float
        Harmonics per profile and decade of wavelength (> 0; 87: the study's 200 over
        5-1000 m).
    wavelength_min_m, wavelength_max_m : float
        Wavelength band [m] (the study: 5 and 1000; the extended protocol: 1 and 1000,
        docs/track.md).
    spacing : {"log_jitter", "log", "uniform"}
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives bit-identical profiles.
    lateral_rails : {"independent", "common"}
        ``"independent"`` (default, as the study's text says): each rail its own alignment.
        ``"common"``: ``y_right = y_left`` (one alignment, constant gauge), which is what the
        mirrored Left Y / Right Y columns of Tab. 3 and Tab. 4 suggest (docs/track.md).
        The random draws are the same in both modes, so ``z_*`` and ``y_left`` agree.

    Attributes
    ----------
    n_harmonics : int
        Harmonics per profile.
    bin_edges : ndarray (n_harmonics + 1,)
        Wavenumber bin edges [rad/m].
    omega, amplitude, phase : dict of str to ndarray (n_harmonics,)
        Per profile: wavenumbers [rad/m], amplitudes [m] and phases [rad].

    Raises
    ------
    ValueError
        ``harmonics_per_decade <= 0`` (or so small that the band gets no harmonic), a
        non-positive or inverted wavelength band, unknown spacing or ``lateral_rails``.
    """

    def __init__(
        self,
        spectrum: GermanSpectrum | None = None,
        harmonics_per_decade: float = 87.0,
        wavelength_min_m: float = 5.0,
        wavelength_max_m: float = 1000.0,
        spacing: str = "log_jitter",
        seed: int = 0,
        lateral_rails: str = "independent",
    ) -> None:
        self.spectrum = spectrum if spectrum is not None else GermanSpectrum.high()
        if isinstance(harmonics_per_decade, bool) or not (
            np.isfinite(harmonics_per_decade) and harmonics_per_decade > 0
        ):
            raise ValueError(f"harmonics_per_decade = {harmonics_per_decade!r} must be > 0")
        if not (np.isfinite(wavelength_min_m) and wavelength_min_m > 0):
            raise ValueError(f"wavelength_min_m = {wavelength_min_m!r} must be > 0")
        if not (np.isfinite(wavelength_max_m) and wavelength_max_m > wavelength_min_m):
            raise ValueError(
                f"wavelength_max_m = {wavelength_max_m!r} must exceed wavelength_min_m = "
                f"{wavelength_min_m!r} (inverted or empty wavelength band)"
            )
        if spacing not in SPACINGS:
            raise ValueError(f"spacing = {spacing!r}; expected one of {SPACINGS}")
        if lateral_rails not in LATERAL_RAILS:
            raise ValueError(
                f"lateral_rails = {lateral_rails!r}; expected one of {LATERAL_RAILS}"
            )
        decades = math.log10(wavelength_max_m / wavelength_min_m)
        n_harmonics = round(harmonics_per_decade * decades)
        if n_harmonics < 1:
            raise ValueError(
                f"harmonics_per_decade = {harmonics_per_decade!r} gives no harmonic over the "
                f"{decades:.3g} decades of [{wavelength_min_m!r}, {wavelength_max_m!r}] m"
            )
        self.lateral_rails = lateral_rails
        self.harmonics_per_decade = float(harmonics_per_decade)
        self.n_harmonics = n_harmonics
        self.wavelength_min_m = float(wavelength_min_m)
        self.wavelength_max_m = float(wavelength_max_m)
        self.spacing = spacing
        self.seed = int(seed)
        self.omega_lo = 2 * np.pi / self.wavelength_max_m
        self.omega_hi = 2 * np.pi / self.wavelength_min_m

        n = self.n_harmonics
        if spacing == "uniform":
            self.bin_edges = np.linspace(self.omega_lo, self.omega_hi, n + 1)
        else:
            self.bin_edges = np.geomspace(self.omega_lo, self.omega_hi, n + 1)
        lo, hi = self.bin_edges[:-1], self.bin_edges[1:]
        rng = np.random.default_rng(self.seed)
        self.omega: dict[str, np.ndarray] = {}
        self.amplitude: dict[str, np.ndarray] = {}
        self.phase: dict[str, np.ndarray] = {}
        for channel in PROFILE_CHANNELS:  # fixed draw order: bit-identical per seed
            direction = "vertical" if channel.startswith("z") else "lateral"
            if spacing == "log_jitter":
                omega = lo + rng.random(n) * (hi - lo)
            elif spacing == "log":
                omega = np.sqrt(lo * hi)
            else:
                omega = 0.5 * (lo + hi)
            variance = self.spectrum.band_variance(lo, hi, direction)
            self.omega[channel] = omega
            self.amplitude[channel] = np.sqrt(2.0 * variance)
            self.phase[channel] = rng.uniform(0.0, 2 * np.pi, n)
        if lateral_rails == "common":
            for table in (self.omega, self.amplitude, self.phase):
                table["y_right"] = table["y_left"]

    @classmethod
    def from_config(cls, cfg: Mapping, seed: int | None = None) -> TrackIrregularities:
        """Build from an ``irregularity`` config group (``conf/irregularity/*.yaml``).

        Parameters
        ----------
        cfg : mapping
            ``{spectrum: {...}, harmonics_per_decade, wavelength_min_m, wavelength_max_m,
            spacing, seed, lateral_rails}``; keys left out take the constructor's values.
        seed : int, optional
            Overrides ``cfg.seed`` (the simulator passes one seed per realisation).

        Raises
        ------
        damperml.schema.ConfigError
            A ValueError: no ``spectrum``, an unknown key (``n_harmonics`` is now
            ``harmonics_per_decade``) or a value :data:`damperml.schema.IRREGULARITY` refuses,
            named with its path (``irregularity.spacing``).
        """
        cfg = dict(to_plain(validate(cfg, IRREGULARITY, "irregularity")))
        kwargs = {k: cfg[k] for k in IRREGULARITY_KEYS if k in cfg}
        for k in ("harmonics_per_decade", "wavelength_min_m", "wavelength_max_m"):
            if k in kwargs:
                kwargs[k] = float(kwargs[k])
        return cls(
            spectrum=GermanSpectrum.from_config(cfg["spectrum"]),
            seed=int(cfg.get("seed", 0) if seed is None else seed),
            **kwargs,
        )

    @property
    def repeat_length_m(self) -> float:
        """Length [m] after which the envelope repeats: ``2 pi / dOmega`` (uniform), else inf."""
        if self.spacing == "uniform":
            return float(2 * np.pi / (self.bin_edges[1] - self.bin_edges[0]))
        return math.inf

    def variance(self, channel: str) -> float:
        """Variance [m^2] of one profile: ``sum a_k^2 / 2`` (= band integral of S)."""
        if channel not in PROFILE_CHANNELS:
            raise ValueError(f"channel = {channel!r}; expected one of {PROFILE_CHANNELS}")
        return float(np.sum(self.amplitude[channel] ** 2) / 2)

    def evaluate(
        self, s: Any, channels: Sequence[str] = PROFILE_CHANNELS, chunk: int = 4096
    ) -> dict[str, np.ndarray]:
        """Profiles and their first and second derivatives with respect to distance.

        For a vehicle at speed ``V`` [m/s]: rail velocity = ``V * d1``, rail (axlebox)
        acceleration = ``V**2 * d2`` (constant speed).

        Parameters
        ----------
        s : array_like
            Distance [m], 1-D (any real values: the realisation is defined on the whole line).
        channels : sequence of str
            Subset of :data:`PROFILE_CHANNELS`.
        chunk : int
            Points per vectorised block (bounds memory: ``chunk * n_harmonics`` complex).

        Returns
        -------
        dict of str to ndarray
            For each channel ``c``: ``c`` [m], ``c_d1`` [m/m], ``c_d2`` [1/m], shape of ``s``.

        Notes
        -----
        On a uniform grid the phasors are built as ``exp(i Omega s_block) * exp(i Omega n ds)``
        with the second factor tabulated once (about 20x faster than a cosine per point and
        harmonic); other grids evaluate ``exp(i Omega s)`` directly. The two paths agree to
        ~1e-12 relative; each is deterministic, so a seed gives bit-identical arrays.
        """
        s_arr = np.asarray(s, dtype=float)
        shape = s_arr.shape
        flat = s_arr.ravel()
        if not np.all(np.isfinite(flat)):
            raise ValueError("s contains non-finite values")
        for c in channels:
            if c not in PROFILE_CHANNELS:
                raise ValueError(f"channels: {c!r} unknown; expected from {PROFILE_CHANNELS}")
        if int(chunk) < 1:
            raise ValueError(f"chunk = {chunk!r} must be >= 1")
        chunk = int(chunk)
        n_pts = flat.size
        out = {f"{c}{suffix}": np.empty(n_pts) for c in channels for suffix in ("", "_d1", "_d2")}
        uniform_ds = None
        if n_pts > 2:
            d = np.diff(flat)
            if d[0] != 0 and np.all(np.abs(d - d[0]) <= 1e-9 * abs(d[0])):
                uniform_ds = (flat[-1] - flat[0]) / (n_pts - 1)
        for c in channels:
            omega, amp, phi = self.omega[c], self.amplitude[c], self.phase[c]
            coef = amp * np.exp(1j * phi)  # complex amplitude of each harmonic
            weights = np.stack([coef, 1j * omega * coef, -(omega**2) * coef], axis=1)
            table = None
            if uniform_ds is not None:
                offsets = np.arange(min(chunk, n_pts)) * uniform_ds
                table = np.exp(1j * np.outer(offsets, omega))
            for start in range(0, n_pts, chunk):
                stop = min(start + chunk, n_pts)
                if table is not None:
                    s0 = flat[0] + start * uniform_ds
                    phasor = np.exp(1j * omega * s0) * table[: stop - start]
                else:
                    phasor = np.exp(1j * np.outer(flat[start:stop], omega))
                values = (phasor @ weights).real
                out[c][start:stop] = values[:, 0]
                out[f"{c}_d1"][start:stop] = values[:, 1]
                out[f"{c}_d2"][start:stop] = values[:, 2]
        return {k: v.reshape(shape) for k, v in out.items()}

    def __repr__(self) -> str:
        return (
            f"TrackIrregularities(spectrum={self.spectrum.name!r}, n_harmonics={self.n_harmonics} "
            f"({self.harmonics_per_decade:g} per decade), "
            f"band=[{self.wavelength_min_m}, {self.wavelength_max_m}] m, "
            f"spacing={self.spacing!r}, seed={self.seed}, lateral_rails={self.lateral_rails!r})"
        )


def load_irregularities(
    name_or_cfg: str | Mapping = "german_high", seed: int | None = None
) -> TrackIrregularities:
    """Load a realisation by config name (``conf/irregularity/<name>.yaml``) or config.

    Parameters
    ----------
    name_or_cfg : str or mapping
        ``"german_high"`` (the study), ``"german_low"``, or a composed ``cfg.irregularity``.
    seed : int, optional
        Overrides the config's seed.
    """
    if isinstance(name_or_cfg, str):
        return TrackIrregularities.from_config(load_config_group("irregularity", name_or_cfg), seed)
    return TrackIrregularities.from_config(name_or_cfg, seed)


BAND_EDGES_M: tuple[float, ...] = (1000.0, 200.0, 50.0, 20.0, 10.0, 5.0, 2.0, 1.0, 0.5)
"""Wavelength band edges [m] of :func:`wavelength_band_statistics` (docs/track.md)."""


def wavelength_band_statistics(
    spectrum: GermanSpectrum,
    band_edges_m: Sequence[float] = BAND_EDGES_M,
    speed_kmh: float = 160.0,
    harmonics_per_decade: float = 87.0,
) -> pd.DataFrame:
    """What each wavelength band of the spectrum contributes: heights, rail accelerations.

    Parameters
    ----------
    spectrum : GermanSpectrum
    band_edges_m : sequence of float
        Band edges [m], longest first (strictly decreasing, > 0).
    speed_kmh : float
        Speed [km/h] for the temporal frequencies and the rail acceleration (> 0).
    harmonics_per_decade : float
        Of the synthesis (:class:`TrackIrregularities`), for the harmonics column.

    Returns
    -------
    pandas.DataFrame
        One row per band (index ``"<long>-<short> m"``) and a last row ``"all"``: ``f_lo_hz``,
        ``f_hi_hz`` (temporal frequencies ``V / wavelength``), ``harmonics`` (per profile, not
        rounded), ``vertical_rms_mm``, ``alignment_rms_mm`` and ``vertical_rail_acc_rms_ms2``
        (``V^2`` times the curvature RMS: what the axlebox reads) from the closed-form band
        variances (:meth:`GermanSpectrum.band_variance`).

    Raises
    ------
    ValueError
        Edges not strictly decreasing and positive, or a non-positive speed.
    """
    edges = np.asarray(band_edges_m, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or not np.all(edges > 0) or np.any(np.diff(edges) >= 0):
        raise ValueError(
            f"band_edges_m = {list(band_edges_m)!r} must be > 0 and strictly decreasing"
        )
    if not (np.isfinite(speed_kmh) and speed_kmh > 0):
        raise ValueError(f"speed_kmh = {speed_kmh!r} must be > 0")
    v = speed_kmh / 3.6
    longs, shorts = np.append(edges[:-1], edges[0]), np.append(edges[1:], edges[-1])
    lo, hi = 2 * np.pi / longs, 2 * np.pi / shorts
    table = pd.DataFrame({
        "f_lo_hz": v / longs,
        "f_hi_hz": v / shorts,
        "harmonics": harmonics_per_decade * np.log10(longs / shorts),
        "vertical_rms_mm": 1e3 * np.sqrt(spectrum.band_variance(lo, hi, "vertical")),
        "alignment_rms_mm": 1e3 * np.sqrt(spectrum.band_variance(lo, hi, "lateral")),
        "vertical_rail_acc_rms_ms2": v**2 * np.sqrt(spectrum.band_variance(lo, hi, "vertical", 2)),
    }, index=[f"{a:g}-{b:g} m" for a, b in zip(longs[:-1], shorts[:-1])] + ["all"])
    return table


STAT_COLUMNS = {"Left Y": "y_left", "Left Z": "z_left", "Right Y": "y_right", "Right Z": "z_right"}
"""Column of Tab. 3/4 -> profile channel."""


STAT_ROWS = ("Min.", "Max.", "Standard dev.")


PAPER_TAB3 = pd.DataFrame(
    [[-5.28, -7.18, -3.31, -8.43], [3.32, 8.58, 5.28, 6.80], [2.58, 4.14, 2.58, 3.70]],
    index=list(STAT_ROWS), columns=list(STAT_COLUMNS),
)
"""Tab. 3 of the damper study: irregularity heights [mm] in the S-shaped curves."""


PAPER_TAB4 = pd.DataFrame(
    [[-10.10, -15.70, -11.00, -15.20], [11.0, 14.7, 10.10, 15.30], [3.06, 4.44, 3.06, 4.28]],
    index=list(STAT_ROWS), columns=list(STAT_COLUMNS),
)
"""Tab. 4 of the damper study: irregularity heights [mm] on the experimental track."""


def irregularity_statistics(irregularities: TrackIrregularities, s: Any) -> pd.DataFrame:
    """Min / max / standard deviation [mm] of each profile over the distances ``s``.

    Parameters
    ----------
    irregularities : TrackIrregularities
    s : array_like
        Distances [m] (e.g. a 0.1 m grid over a track).

    Returns
    -------
    pandas.DataFrame
        Index ``Min.``, ``Max.``, ``Standard dev.``; columns ``Left Y``, ``Left Z``,
        ``Right Y``, ``Right Z`` (the layout of Tab. 3 and Tab. 4), in mm. The standard
        deviation is the population one (about the sample mean).
    """
    prof = irregularities.evaluate(np.asarray(s, dtype=float), channels=PROFILE_CHANNELS)
    data = {}
    for column, channel in STAT_COLUMNS.items():
        r = 1e3 * prof[channel]
        data[column] = [r.min(), r.max(), r.std()]
    return pd.DataFrame(data, index=list(STAT_ROWS))


def expected_window_std(irregularities: TrackIrregularities, length_m: float) -> dict[str, float]:
    """Expected standard deviation [mm] of each profile over a window of ``length_m``.

    A harmonic ``a cos(Omega s + phi)`` with random phase has expected sample variance
    ``a^2/2 (1 - sinc^2(Omega L / 2))`` over a window of length ``L`` once the window mean is
    removed, so waves longer than the window barely count (why a 100 m S-curve shows less
    than the full-band RMS). Returns ``{column: std_mm}`` with the columns of Tab. 3/4.
    """
    if not length_m > 0:
        raise ValueError(f"length_m = {length_m!r} must be > 0")
    out = {}
    for column, channel in STAT_COLUMNS.items():
        x = 0.5 * irregularities.omega[channel] * length_m
        var = np.sum(irregularities.amplitude[channel] ** 2 / 2 * (1 - np.sinc(x / np.pi) ** 2))
        out[column] = 1e3 * float(np.sqrt(var))
    return out


def compare_with_paper(
    irregularities: TrackIrregularities,
    tracks: Mapping[str, TrackLayout] | None = None,
    step_m: float = 0.1,
) -> pd.DataFrame:
    """Side-by-side table of our statistics and Tab. 3 (S-curve) / Tab. 4 (Zmigrod).

    Parameters
    ----------
    irregularities : TrackIrregularities
        Evaluated from ``s = 0`` on each track.
    tracks : mapping of str to TrackLayout, optional
        ``{"s_curve": ..., "zmigrod": ...}``; default: both loaded from ``conf/track``.
    step_m : float
        Sampling step [m].

    Returns
    -------
    pandas.DataFrame
        Index ``(track, statistic)``; columns ``(Left Y|Left Z|Right Y|Right Z, ours|paper)``
        in mm.
    """
    if tracks is None:
        tracks = {"s_curve": load_track("s_curve"), "zmigrod": load_track("zmigrod")}
    if not (np.isfinite(step_m) and step_m > 0):
        raise ValueError(f"step_m = {step_m!r} must be positive")
    paper = {"s_curve": PAPER_TAB3, "zmigrod": PAPER_TAB4}
    blocks = []
    for key, layout in tracks.items():
        n = round(layout.length_m / step_m)
        s = np.linspace(0.0, layout.length_m, n + 1)
        ours = irregularity_statistics(irregularities, s)
        ref = paper.get(key, pd.DataFrame(np.nan, index=ours.index, columns=ours.columns))
        block = pd.concat({"ours": ours, "paper": ref}, axis=1).swaplevel(axis=1)
        block = block[[(c, w) for c in STAT_COLUMNS for w in ("ours", "paper")]]
        block.index = pd.MultiIndex.from_product([[key], block.index], names=["track", "stat"])
        blocks.append(block)
    return pd.concat(blocks)
