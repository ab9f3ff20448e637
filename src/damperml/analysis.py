"""The damper study's vehicle-dynamics analyses (section 6 of Melnik et al.) with our coach.

Plain functions of the model and track objects; the physics lives in
:mod:`damperml.sim.vehicle` (assembled once), :mod:`damperml.sim.contact` and
:mod:`damperml.sim.simulation`, the spectral estimate in :mod:`damperml.ml.features`. Nothing here
re-derives the vehicle equations.

* **S-curve safety** (section 6.1, Figs. 5-7): lateral force ``Y``, ``Y/Q`` (against Nadal's
  limit, formula 14) and the wear number ``T-gamma`` (formula 15) on wheels 1L and 1R, nominal
  vs 10 % c_nom on both primary vertical dampers of wheelset 1, as percentage changes of min,
  max, standard deviation and mean: :func:`s_curve_safety`, :func:`plot_s_curve_changes`,
  :func:`plot_s_curve_signals`.
* **PSD comparison** (section 6.2, Figs. 9-14): Welch PSD of the vertical acceleration of
  axlebox 1L, the bogie frame above wheel 1L and the carbody above bogie 1 in sections 1 and 6
  of the experimental track, nominal vs the same fault: :func:`psd_comparison`,
  :func:`psd_change_summary`, :func:`plot_psd_comparison`.
* **Modes** (Fig. 8): :func:`modes_comparison` pairs the modes of
  :func:`damperml.sim.vehicle.modes_table` nominal vs faulty (the figure itself is
  :func:`damperml.sim.vehicle.eigenvalue_figure`, the critical speed
  :func:`damperml.sim.simulation.critical_speed_kmh`).

Conventions: SI units, x forward, y lateral positive to the LEFT, z up. ``Y`` is the lateral
force of the rail on the wheel in these axes (``RunResult.extra["wheel_force_y_N"]``), so the
rail pushing a flanging right wheel towards the track centre gives ``Y > 0`` and a flanging
left wheel ``Y < 0``. The flange-climb ratio compared with Nadal's limit is therefore
``-Y/Q`` on a left wheel and ``+Y/Q`` on a right wheel (:func:`flange_climb_ratio`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from damperml.channels import CHANNELS, WHEELS
from damperml.io import atomic_savefig, atomic_write, to_plain
from damperml.ml.features import FeatureConfig, binned_psd, welch_psd
from damperml.schema import ANALYSIS, Node, validate
from damperml.sim.irregularity import load_irregularities
from damperml.sim.simulation import RunResult, simulate_batch
from damperml.sim.track import TrackLayout, load_track
from damperml.sim.vehicle import CoachModel, eigenvalue_figure, modes_table

PAPER_FAULT: dict[str, float] = {"1L": 0.1, "1R": 0.1}
"""The fault of section 6.1/6.2 and Fig. 8: 90 % damping loss on both wheels of wheelset 1."""

SAFETY_WHEELS: tuple[str, ...] = ("1L", "1R")
"""Wheels of the S-curve analysis (Figs. 5-7)."""

SAFETY_QUANTITIES: tuple[str, ...] = ("Y_N", "Y/Q", "T_gamma_N")
"""Quantities of Figs. 5, 6 and 7: lateral force [N], Y/Q [-], wear number T-gamma [N]."""

STATISTICS: tuple[str, ...] = ("min", "max", "std", "mean")
"""Statistics whose percentage change Figs. 5-7 show."""

PSD_CHANNELS: tuple[str, ...] = ("axlebox_1L_z", "frame_1L_z", "carbody_1_z")
"""Channels of Figs. 9/12 (axlebox), 10/13 (bogie frame) and 11/14 (carbody)."""

PSD_SECTIONS: tuple[int, ...] = (1, 6)
"""Track sections of Figs. 9-14."""

CONDITIONS: tuple[str, ...] = ("nominal", "faulty")


# --------------------------------------------------------------------------------------------
# Formulas 14 and 15, percentage change
# --------------------------------------------------------------------------------------------


def nadal_limit(flange_angle_deg: float = 70.0, mu: float = 0.3) -> float:
    """Nadal's flange-climb limit of Y/Q (formula 14).

    ``Y/Q = (tan beta - mu) / (1 + mu tan beta)``, the static equilibrium of the lateral force
    ``Y`` and vertical force ``Q`` on a flange inclined at ``beta`` sliding up the rail with
    friction ``mu`` (Fig. 4). Equal to ``tan(beta - arctan mu)``.

    Parameters
    ----------
    flange_angle_deg : float
        Flange angle beta [deg], in (0, 90).
    mu : float
        Wheel-rail friction coefficient [-], finite and >= 0 (the limit is positive while
        ``mu < tan(beta)``).

    Returns
    -------
    float
        Limit Y/Q [-]; 1.342 for beta = 70 deg, mu = 0.3.

    Raises
    ------
    ValueError
        ``flange_angle_deg`` outside (0, 90) or ``mu`` negative / not finite.

    Examples
    --------
    >>> round(nadal_limit(70.0, 0.3), 4)
    1.3416
    """
    if not (np.isfinite(flange_angle_deg) and 0.0 < flange_angle_deg < 90.0):
        raise ValueError(f"flange_angle_deg = {flange_angle_deg!r} must lie in (0, 90) deg")
    if not (np.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu = {mu!r} must be a finite friction coefficient >= 0")
    tb = math.tan(math.radians(flange_angle_deg))
    return (tb - mu) / (1.0 + mu * tb)


def t_gamma(creep_force_x_N: Any, creep_force_y_N: Any, creepage_x: Any, creepage_y: Any) -> np.ndarray:
    """Wear number T-gamma (formula 15): ``|F_x gamma_x + F_y gamma_y|`` [N].

    The energy the creep forces dissipate per metre rolled. With the project's convention
    (:mod:`damperml.sim.contact`: the creep force on the wheel opposes the creepage, ``F = -f xi``,
    also after saturation) both products are <= 0; the magnitude is the wear number.

    Parameters
    ----------
    creep_force_x_N, creep_force_y_N : array_like
        Longitudinal and lateral creep forces [N].
    creepage_x, creepage_y : array_like
        Longitudinal and lateral creepages [-], broadcastable with the forces.

    Returns
    -------
    ndarray
        T-gamma [N] (= [J/m]), the broadcast shape.
    """
    fx, fy, gx, gy = (np.asarray(a, dtype=float) for a in
                      (creep_force_x_N, creep_force_y_N, creepage_x, creepage_y))
    return np.abs(fx * gx + fy * gy)


def percentage_change(nominal: Any, faulty: Any) -> Any:
    """Percentage change ``100 (faulty - nominal) / |nominal|`` (Figs. 5-7).

    Dividing by ``|nominal|`` keeps the sign meaningful for negative statistics: a positive
    change always means the faulty value is larger (a minimum of -50 kN that becomes -49 kN
    is +2 %).

    Parameters
    ----------
    nominal, faulty : float or array_like
        Statistic of the nominal and of the faulty vehicle (same units).

    Returns
    -------
    float or ndarray
        Change [%]; NaN where ``nominal == 0``.
    """
    nom = np.asarray(nominal, dtype=float)
    fau = np.asarray(faulty, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(nom != 0.0, 100.0 * (fau - nom) / np.abs(nom), np.nan)
    return float(out) if out.ndim == 0 else out


def flange_climb_ratio(y_N: Any, q_N: Any, wheel: str) -> np.ndarray:
    """Y/Q in the sense of Nadal's criterion: positive when the rail pushes the flange outwards.

    A left wheel (``y = +b0``) climbs when the left rail pushes it to the right (``Y < 0`` in
    the project's axes), a right wheel when the right rail pushes it to the left (``Y > 0``).

    Parameters
    ----------
    y_N, q_N : array_like
        Lateral force (project axes, positive left) and vertical load [N].
    wheel : str
        Wheel name ending in ``L`` or ``R`` (e.g. ``"1L"``).

    Returns
    -------
    ndarray
        ``-Y/Q`` for a left wheel, ``+Y/Q`` for a right wheel; NaN where ``Q <= 0`` (lift).
    """
    if wheel not in WHEELS:
        raise ValueError(f"wheel = {wheel!r}; expected one of {WHEELS}")
    sign = -1.0 if wheel.endswith("L") else 1.0
    return sign * _y_over_q(y_N, q_N)


def _y_over_q(y_N: Any, q_N: Any) -> np.ndarray:
    """Y/Q, NaN where the wheel has lifted (Q <= 0): the ratio means nothing there."""
    y = np.asarray(y_N, dtype=float)
    q = np.asarray(q_N, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(q > 0.0, y / q, np.nan)


# --------------------------------------------------------------------------------------------
# Runs
# --------------------------------------------------------------------------------------------


class _ShiftedIrregularities:
    """Irregularities seen from a track that starts ``shift_m`` earlier (lead-in)."""

    def __init__(self, base: Any, shift_m: float) -> None:
        self.base = base
        self.shift_m = float(shift_m)

    def evaluate(self, s: Any, *args: Any, **kwargs: Any) -> dict[str, np.ndarray]:
        return self.base.evaluate(np.asarray(s, dtype=float) - self.shift_m, *args, **kwargs)


def with_lead_in(layout: TrackLayout, lead_in_m: float) -> TrackLayout:
    """The layout with a straight tangent of ``lead_in_m`` in front of it.

    Lets the carbody start before the track so that the leading wheelset (10.78 m ahead of
    the carbody centre) runs over the whole original track.

    Parameters
    ----------
    layout : TrackLayout
    lead_in_m : float
        Length of the tangent [m], > 0.

    Returns
    -------
    TrackLayout
        Elements shifted by ``lead_in_m``; one section covering everything.
    """
    if not (np.isfinite(lead_in_m) and lead_in_m > 0):
        raise ValueError(f"lead_in_m = {lead_in_m!r} must be > 0")
    els = [{"type": "tangent", "start_m": 0.0, "end_m": float(lead_in_m)}]
    for e in layout.elements:
        spec = {"type": e.kind, "start_m": e.start_m + lead_in_m, "end_m": e.end_m + lead_in_m}
        if e.kind == "curve":
            spec.update(radius_m=e.radius_m, cant_m=e.cant_m, direction=e.direction)
        els.append(spec)
    if els[1]["type"] == "tangent":  # merge two leading tangents (keeps the layout minimal)
        els[1]["start_m"] = 0.0
        els.pop(0)
    return TrackLayout(els, name=f"{layout.name}+lead_in", length_m=layout.length_m + lead_in_m)


def _fault_vector(fault: Any) -> Any:
    if fault is None:
        raise ValueError("fault = None: give the faulty damper fractions, e.g. {'1L': 0.1}")
    return dict(fault) if isinstance(fault, Mapping) else fault


def simulate_pair(
    model: Any, layout: Any, irregularities: Any, speed_kmh: float,
    fault: Any = PAPER_FAULT, **simulate_kwargs: Any,
) -> dict[str, RunResult]:
    """Nominal and faulty run on the same track, speed and irregularity realisation.

    Parameters
    ----------
    model : CoachModel
    layout, irregularities, speed_kmh
        As for :func:`damperml.sim.simulation.simulate`.
    fault : mapping or sequence of 8 float
        Damper fractions of the faulty run (default :data:`PAPER_FAULT`).
    **simulate_kwargs
        Passed to :func:`damperml.sim.simulation.simulate_batch` (``fs_hz``, ``s_start_m``, ...).

    Returns
    -------
    dict
        ``{"nominal": RunResult, "faulty": RunResult}``.
    """
    nominal, faulty = simulate_batch(model, layout, irregularities, speed_kmh,
                                     [None, _fault_vector(fault)],
                                     run_names=["nominal", "faulty"], **simulate_kwargs)
    return {"nominal": nominal, "faulty": faulty}


def _wheel_index(wheel: str) -> int:
    if wheel not in WHEELS:
        raise ValueError(f"wheel = {wheel!r}; expected one of {WHEELS}")
    return WHEELS.index(wheel)


def wheel_signals(
    result: RunResult, model: Any, wheels: Sequence[str] = SAFETY_WHEELS,
    track_range_m: tuple[float, float] | None = None, shift_m: float = 0.0,
) -> pd.DataFrame:
    """Time series of Y, Q, Y/Q, flange-climb ratio and T-gamma of some wheels of a run.

    Parameters
    ----------
    result : RunResult
        A run of :func:`damperml.sim.simulation.simulate` (``extra`` holds the wheel forces).
    model : CoachModel
        The coach of the run (for the wheelsets' positions relative to the carbody).
    wheels : sequence of str
        Wheel names (:data:`damperml.channels.WHEELS`).
    track_range_m : (float, float), optional
        Keep only samples where the wheelset of the first wheel is within this distance
        range [m] of the (shifted) track; default: all samples.
    shift_m : float
        Subtracted from the wheelset positions (the lead-in of :func:`with_lead_in`), so
        ``s_<ws>_m`` are distances along the original track.

    Returns
    -------
    pandas.DataFrame
        Index: sample; columns ``time_s``, ``s_ws<i>_m`` (wheelset of the first wheel), and per
        wheel ``<w>_Y_N``, ``<w>_Q_N``, ``<w>_Y/Q``, ``<w>_climb_Y/Q``, ``<w>_T_gamma_N``,
        ``<w>_flange``.
    """
    ex = result.extra
    missing = [k for k in ("wheel_force_y_N", "wheel_force_z_N", "creep_force_x_N",
                           "creep_force_y_N", "creepage_x", "creepage_y") if k not in ex]
    if missing:
        raise ValueError(f"result.extra lacks {missing}: not a simulator RunResult?")
    if not wheels:
        raise ValueError("wheels is empty")
    ws = f"ws{wheels[0][0]}"
    s_ws = np.asarray(result.distance_m, dtype=float) + model.bodies[ws].x_m - shift_m
    data: dict[str, np.ndarray] = {"time_s": np.asarray(result.time_s), f"s_{ws}_m": s_ws}
    for w in wheels:
        j = _wheel_index(w)
        y, q = ex["wheel_force_y_N"][:, j], ex["wheel_force_z_N"][:, j]
        data[f"{w}_Y_N"] = y
        data[f"{w}_Q_N"] = q
        data[f"{w}_Y/Q"] = _y_over_q(y, q)
        data[f"{w}_climb_Y/Q"] = flange_climb_ratio(y, q, w)
        data[f"{w}_T_gamma_N"] = t_gamma(ex["creep_force_x_N"][:, j], ex["creep_force_y_N"][:, j],
                                         ex["creepage_x"][:, j], ex["creepage_y"][:, j])
        if "flange_contact" in ex:
            data[f"{w}_flange"] = np.asarray(ex["flange_contact"][:, j], dtype=bool)
    df = pd.DataFrame(data)
    if track_range_m is not None:
        lo, hi = track_range_m
        df = df[(s_ws >= lo) & (s_ws <= hi)].reset_index(drop=True)
    return df


def safety_statistics(
    signals: Mapping[str, pd.DataFrame], wheels: Sequence[str] = SAFETY_WHEELS,
) -> pd.DataFrame:
    """Min / max / std / mean of Y, Y/Q and T-gamma per wheel and condition, and their change.

    Parameters
    ----------
    signals : mapping
        ``{"nominal": df, "faulty": df}`` from :func:`wheel_signals`.
    wheels : sequence of str

    Returns
    -------
    pandas.DataFrame
        Index ``(quantity, wheel, statistic)`` with quantity in :data:`SAFETY_QUANTITIES`,
        statistic in :data:`STATISTICS`; columns ``nominal``, ``faulty``, ``change_pct``
        (:func:`percentage_change`). The standard deviation is the population one. Samples
        where Y/Q is NaN (wheel lift, ``Q <= 0``) are left out of the Y/Q statistics.
    """
    for c in CONDITIONS:
        if c not in signals:
            raise ValueError(f"signals lacks {c!r}; got {sorted(signals)}")
    rows = []
    for qty in SAFETY_QUANTITIES:
        for w in wheels:
            col = f"{w}_{qty}"
            vals = {c: signals[c][col].to_numpy() for c in CONDITIONS}
            for stat in STATISTICS:
                fn = {"min": np.nanmin, "max": np.nanmax, "std": np.nanstd,
                      "mean": np.nanmean}[stat]
                nom, fau = float(fn(vals["nominal"])), float(fn(vals["faulty"]))
                rows.append((qty, w, stat, nom, fau, percentage_change(nom, fau)))
    df = pd.DataFrame(rows, columns=["quantity", "wheel", "statistic", "nominal", "faulty",
                                     "change_pct"])
    return df.set_index(["quantity", "wheel", "statistic"])


def s_curve_safety(
    model: Any, layout: TrackLayout, irregularities: Any, speed_kmh: float = 50.0,
    fault: Any = PAPER_FAULT, *, wheels: Sequence[str] = SAFETY_WHEELS, fs_hz: float = 200.0,
    lead_in_m: float = 20.0, flange_angle_deg: float = 70.0, mu: float | None = None,
    return_signals: bool = False,
) -> pd.DataFrame | tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """Safety and wear on wheels 1L/1R in the S-curve, nominal vs faulty (section 6.1).

    The coach runs at constant speed from a straight lead-in (so the leading wheelset passes
    the whole S-curve) with the nominal dampers and with ``fault``, on the same irregularity
    realisation (:func:`simulate_pair`). Statistics are taken over the samples where the
    leading wheelset is on the S-curve track ``[0, layout.length_m]``.

    Parameters
    ----------
    model : CoachModel
    layout : TrackLayout
        The S-shaped track (``conf/track/s_curve.yaml``).
    irregularities : TrackIrregularities or None
        Evaluated on the original track's distances (``s = 0`` at the S-curve start).
    speed_kmh : float
        50 km/h in the study.
    fault : mapping or sequence
        Faulty damper fractions (default 10 % c_nom on 1L and 1R).
    wheels : sequence of str
        Wheels to analyse, all of one wheelset (default 1L, 1R).
    fs_hz : float
        Sampling rate [Hz].
    lead_in_m : float
        Straight track [m] in front of the S-curve (> the 10.78 m from carbody centre to
        wheelset 1; the remainder lets the start transient decay).
    flange_angle_deg, mu : float
        Nadal's limit (formula 14); ``mu`` defaults to the model's friction coefficient.
    return_signals : bool
        Also return the time series of :func:`wheel_signals`.

    Returns
    -------
    pandas.DataFrame
        :func:`safety_statistics` table. ``attrs``: ``nadal_limit``, ``max_climb_ratio``
        (``{condition: {wheel: max flange-climb Y/Q}}``), ``flange_contact_fraction``,
        ``speed_kmh``, ``fault``.
    dict, optional
        ``{"nominal": df, "faulty": df}`` signals (when ``return_signals``).
    """
    if len({w[0] for w in wheels}) != 1:
        raise ValueError(f"wheels = {list(wheels)!r} must belong to one wheelset")
    for w in wheels:
        _wheel_index(w)
    reach = max(abs(model.bodies[f"ws{w[0]}"].x_m) for w in wheels)
    if not lead_in_m > reach:
        raise ValueError(f"lead_in_m = {lead_in_m!r} must exceed the wheelset's {reach} m "
                         "distance from the carbody centre")
    track = with_lead_in(layout, lead_in_m)
    irr = None if irregularities is None else _ShiftedIrregularities(irregularities, lead_in_m)
    x_ws = model.bodies[f"ws{wheels[0][0]}"].x_m
    # the carbody stops when the wheelset leaves the S-curve
    s_end = min(track.length_m, lead_in_m + layout.length_m - x_ws) if x_ws > 0 else track.length_m
    runs = simulate_pair(model, track, irr, speed_kmh, fault, fs_hz=fs_hz, s_start_m=0.0,
                         s_end_m=s_end)
    signals = {c: wheel_signals(r, model, wheels, (0.0, layout.length_m), shift_m=lead_in_m)
               for c, r in runs.items()}
    table = safety_statistics(signals, wheels)
    mu_eff = float(model.contact.friction_coefficient) if mu is None else float(mu)
    table.attrs.update({
        "nadal_limit": nadal_limit(flange_angle_deg, mu_eff),
        "flange_angle_deg": float(flange_angle_deg), "mu": mu_eff,
        "max_climb_ratio": {c: {w: float(df[f"{w}_climb_Y/Q"].max()) for w in wheels}
                            for c, df in signals.items()},
        "flange_contact_fraction": {c: {w: float(df[f"{w}_flange"].mean()) for w in wheels
                                        if f"{w}_flange" in df} for c, df in signals.items()},
        "speed_kmh": float(speed_kmh),
        "fault": dict(_fault_vector(fault)) if isinstance(fault, Mapping) else list(fault),
    })
    return (table, signals) if return_signals else table


_QTY_LABEL = {"Y_N": "lateral force Y (Fig. 5)", "Y/Q": "Y/Q (Fig. 6)",
              "T_gamma_N": "wear number T-gamma (Fig. 7)"}


def plot_s_curve_changes(df: pd.DataFrame):
    """Bar charts of the percentage changes (Figs. 5, 6, 7), one panel per quantity.

    Parameters
    ----------
    df : pandas.DataFrame
        Output of :func:`s_curve_safety` / :func:`safety_statistics`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    if "change_pct" not in df.columns:
        raise ValueError(f"df has no 'change_pct' column (columns: {list(df.columns)})")
    quantities = [q for q in SAFETY_QUANTITIES if q in df.index.get_level_values(0)]
    wheels = list(dict.fromkeys(df.index.get_level_values(1)))
    fig = Figure(figsize=(4.2 * len(quantities), 3.4), layout="constrained")
    axes = fig.subplots(1, len(quantities), squeeze=False)
    width = 0.8 / max(1, len(wheels))
    x = np.arange(len(STATISTICS))
    for ax, q in zip(axes[0], quantities):
        for k, w in enumerate(wheels):
            vals = [df.loc[(q, w, s), "change_pct"] for s in STATISTICS]
            ax.bar(x + (k - (len(wheels) - 1) / 2) * width, vals, width,
                   label=f"wheel {w}")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xticks(x, STATISTICS)
        ax.set_title(_QTY_LABEL.get(q, q), fontsize=10)
        ax.set_ylabel("change [%]")
        ax.legend(fontsize=8)
    v = df.attrs.get("speed_kmh")
    fig.suptitle("S-curve, faulty vs nominal" + (f", v = {v:g} km/h" if v else ""), fontsize=11)
    return fig


def plot_s_curve_signals(signals: Mapping[str, pd.DataFrame], nadal: float | None = None,
                         wheels: Sequence[str] = SAFETY_WHEELS):
    """Y, flange-climb Y/Q (with Nadal's limit) and T-gamma along the S-curve.

    Parameters
    ----------
    signals : mapping
        ``{"nominal": df, "faulty": df}`` from :func:`s_curve_safety` (``return_signals``).
    nadal : float, optional
        Nadal's limit to draw on the Y/Q panel.
    wheels : sequence of str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    panels = [("Y_N", "Y [kN]", 1e-3), ("climb_Y/Q", "flange-climb Y/Q [-]", 1.0),
              ("T_gamma_N", "T-gamma [N]", 1.0)]
    fig = Figure(figsize=(5.5 * len(wheels), 7), layout="constrained")
    axes = fig.subplots(len(panels), len(wheels), sharex=True, squeeze=False)
    for j, w in enumerate(wheels):
        for i, (key, label, scale) in enumerate(panels):
            ax = axes[i, j]
            for c, style in zip(CONDITIONS, ("-", "--")):
                df = signals[c]
                s_col = next(col for col in df.columns if col.startswith("s_ws"))
                ax.plot(df[s_col], df[f"{w}_{key}"] * scale, style, lw=1.0, label=c)
            if key == "climb_Y/Q" and nadal is not None:
                ax.axhline(nadal, color="r", lw=1.0, label=f"Nadal {nadal:.2f}")
            ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"wheel {w}")
            ax.legend(fontsize=7)
        axes[-1, j].set_xlabel("distance of the wheelset along the S-curve [m]")
    return fig


def plot_run_channels(result: RunResult, channels: Sequence[str] = PSD_CHANNELS + ("carbody_1_y",)):
    """Acceleration channels of a run against the carbody's distance along the track.

    Parameters
    ----------
    result : RunResult
    channels : sequence of str
        Names from :data:`damperml.channels.CHANNELS`, one panel each.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    bad = [c for c in channels if c not in CHANNELS]
    if bad:
        raise ValueError(f"channels: unknown {bad}; see damperml.channels.CHANNELS")
    fig = Figure(figsize=(10, 1.8 * len(channels) + 0.6), layout="constrained")
    axes = fig.subplots(len(channels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, ch in zip(axes, channels):
        ax.plot(result.distance_m, result.acc[:, CHANNELS.index(ch)], lw=0.7)
        ax.set_ylabel(f"{ch}\n[m/s$^2$]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("distance of the carbody centre [m]")
    return fig


# --------------------------------------------------------------------------------------------
# PSDs (Figs. 9-14)
# --------------------------------------------------------------------------------------------


def _feature_config(features: Any) -> FeatureConfig:
    if features is None:
        return FeatureConfig()
    if isinstance(features, FeatureConfig):
        return features
    return FeatureConfig.from_mapping(to_plain(features))


def psd_comparison(
    model: Any, layout: TrackLayout, irregularities: Any, speed_kmh: float | Sequence[float],
    fault: Any = PAPER_FAULT, *, sections: Sequence[int] = PSD_SECTIONS,
    channels: Sequence[str] = PSD_CHANNELS, fs_hz: float = 200.0,
    max_length_m: float | None = None, features: Any = None, binned: bool = False,
) -> pd.DataFrame:
    """PSDs of selected channels per section and speed, nominal vs faulty (Figs. 9-14).

    Each (speed, section) pair is one :func:`simulate_pair` over the section (carbody centre
    within the section bounds, as the features use), and each channel's PSD is the Welch
    estimate of :mod:`damperml.ml.features` with the features config's settings (Hann window,
    segment length, overlap, detrend, the bin-aligned frequency grid), cut at the last bin
    edge (20.02 Hz for the study).

    Parameters
    ----------
    model : CoachModel
    layout : TrackLayout
        The experimental track (``conf/track/zmigrod.yaml``).
    irregularities : TrackIrregularities or None
    speed_kmh : float or sequence of float
        100 and 160 km/h in the study.
    fault : mapping or sequence
        Faulty damper fractions (default 10 % c_nom on 1L and 1R).
    sections : sequence of int
        Section numbers (default 1 and 6).
    channels : sequence of str
        Channel names (default :data:`PSD_CHANNELS`).
    fs_hz : float
        Sampling rate [Hz].
    max_length_m : float, optional
        Simulate only the first ``max_length_m`` of each section (quick looks, tests).
    features : FeatureConfig or mapping, optional
        The ``features`` config (default :class:`damperml.ml.features.FeatureConfig()`, the
        study's settings).
    binned : bool
        Return the 0.22 Hz bin means (the classifier's features, un-normalised) instead of
        the Welch grid.

    Returns
    -------
    pandas.DataFrame
        Long format: columns ``speed_kmh``, ``section``, ``channel``, ``condition``,
        ``freq_hz``, ``psd`` [(m/s^2)^2/Hz]. ``attrs["segments"]`` lists the simulated
        ranges and ``attrs["welch"]`` the settings used.
    """
    cfg = _feature_config(features)
    chans = list(channels)
    bad = [c for c in chans if c not in CHANNELS]
    if bad:
        raise ValueError(f"channels: unknown {bad}; see damperml.channels.CHANNELS")
    cols = [CHANNELS.index(c) for c in chans]
    speeds = [float(speed_kmh)] if np.isscalar(speed_kmh) else [float(v) for v in speed_kmh]
    if max_length_m is not None and not (np.isfinite(max_length_m) and max_length_m > 0):
        raise ValueError(f"max_length_m = {max_length_m!r} must be > 0 or None")
    if not speeds or not list(sections):
        raise ValueError(f"speed_kmh = {speed_kmh!r} and sections = {sections!r} must not be empty")
    max_freq = cfg.n_bins * cfg.bin_width_hz
    frames, segments = [], []
    for v in speeds:
        for sec in sections:
            a, b = layout.section_bounds(int(sec))
            if max_length_m is not None:
                b = min(b, a + float(max_length_m))
            runs = simulate_pair(model, layout, irregularities, v, fault, fs_hz=fs_hz,
                                 s_start_m=a, s_end_m=b)
            segments.append({"speed_kmh": v, "section": int(sec), "start_m": a, "end_m": b})
            for cond, r in runs.items():
                acc = r.acc[:, cols]
                if binned:
                    bp = binned_psd(acc, fs_hz, cfg, channels=chans, normalise=False)
                    freqs, psd = bp.freqs_hz, bp.values
                else:
                    freqs, psd, _ = welch_psd(acc, fs_hz, cfg.welch, cfg.bin_width_hz,
                                              max_freq_hz=max_freq)
                for k, ch in enumerate(chans):
                    frames.append(pd.DataFrame({
                        "speed_kmh": v, "section": int(sec), "channel": ch, "condition": cond,
                        "freq_hz": freqs, "psd": psd[:, k]}))
    out = pd.concat(frames, ignore_index=True)
    out.attrs["segments"] = segments
    out.attrs["welch"] = cfg.to_dict()["welch"]
    out.attrs["fault"] = dict(fault) if isinstance(fault, Mapping) else list(fault)
    return out


def psd_change_summary(df: pd.DataFrame, band_hz: tuple[float, float] | None = None) -> pd.DataFrame:
    """Band power (PSD integral) per speed, section and channel, nominal vs faulty.

    Parameters
    ----------
    df : pandas.DataFrame
        Output of :func:`psd_comparison` (Welch grid or bins: both are uniform grids).
    band_hz : (float, float), optional
        Frequency band [Hz] to integrate; default all of ``df``.

    Returns
    -------
    pandas.DataFrame
        Index ``(speed_kmh, section, channel)``; columns ``nominal_ms2`` and ``faulty_ms2``
        (RMS acceleration in the band [m/s^2], sqrt of sum(psd) * df) and ``change_pct``
        (:func:`percentage_change` of the RMS).
    """
    d = df if band_hz is None else df[(df.freq_hz >= band_hz[0]) & (df.freq_hz < band_hz[1])]
    rows = []
    for (v, sec, ch), g in d.groupby(["speed_kmh", "section", "channel"], sort=False):
        rms = {}
        for cond, gc in g.groupby("condition"):
            f = gc.freq_hz.to_numpy()
            step = float(np.median(np.diff(f))) if f.size > 1 else 0.0
            rms[cond] = float(np.sqrt(gc.psd.sum() * step))
        rows.append((v, sec, ch, rms["nominal"], rms["faulty"],
                     percentage_change(rms["nominal"], rms["faulty"])))
    out = pd.DataFrame(rows, columns=["speed_kmh", "section", "channel", "nominal_ms2",
                                      "faulty_ms2", "change_pct"])
    return out.set_index(["speed_kmh", "section", "channel"])


_CH_LABEL = {"axlebox_1L_z": "axlebox 1L", "frame_1L_z": "bogie frame above 1L",
             "carbody_1_z": "carbody above bogie 1"}


def plot_psd_comparison(df: pd.DataFrame, logy: bool = True, dynamic_range: float | None = 1e8):
    """PSD panels (Figs. 9-14): rows = channels, columns = (speed, section).

    Parameters
    ----------
    df : pandas.DataFrame
        Output of :func:`psd_comparison`.
    logy : bool
        Logarithmic PSD axis.
    dynamic_range : float or None
        With ``logy``, show each panel from its peak down to peak / ``dynamic_range`` (the
        spectra above the excitation band fall by many decades); None: all of it.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    need = {"speed_kmh", "section", "channel", "condition", "freq_hz", "psd"}
    if not need <= set(df.columns):
        raise ValueError(f"df lacks columns {sorted(need - set(df.columns))}")
    chans = list(dict.fromkeys(df.channel))
    combos = list(dict.fromkeys(zip(df.speed_kmh, df.section)))
    fig = Figure(figsize=(3.6 * len(combos), 2.6 * len(chans)), layout="constrained")
    axes = fig.subplots(len(chans), len(combos), squeeze=False, sharex=True)
    for i, ch in enumerate(chans):
        for j, (v, sec) in enumerate(combos):
            ax = axes[i, j]
            g = df[(df.channel == ch) & (df.speed_kmh == v) & (df.section == sec)]
            for cond, style in zip(CONDITIONS, ("-", "--")):
                gc = g[g.condition == cond]
                ax.plot(gc.freq_hz, gc.psd, style, lw=0.9, label=cond)
            if logy:
                ax.set_yscale("log")
                peak = float(g.psd.max()) if len(g) else 0.0
                if dynamic_range and peak > 0:
                    ax.set_ylim(peak / dynamic_range, 3 * peak)
            if i == 0:
                ax.set_title(f"section {sec}, {v:g} km/h", fontsize=10)
            if j == 0:
                ax.set_ylabel(f"{_CH_LABEL.get(ch, ch)}\nPSD [(m/s$^2$)$^2$/Hz]", fontsize=8)
            if i == len(chans) - 1:
                ax.set_xlabel("frequency [Hz]")
            ax.legend(fontsize=7)
    return fig


# --------------------------------------------------------------------------------------------
# Eigenvalues (Fig. 8)
# --------------------------------------------------------------------------------------------


def modes_comparison(model: Any, speed_kmh: float, fault: Any = PAPER_FAULT,
                     oscillatory_only: bool = True) -> pd.DataFrame:
    """Modes of the nominal and the faulty coach side by side (the table behind Fig. 8).

    Both mode sets come from :func:`damperml.sim.vehicle.modes_table`; each faulty mode is paired
    with the nominal one whose eigenvalue is closest (optimal one-to-one assignment on
    ``|lambda_nominal - lambda_faulty|``), so a mode keeps its pair even where the damping
    change reorders frequencies.

    Parameters
    ----------
    model : CoachModel
    speed_kmh : float
        Linearisation speed [km/h].
    fault : mapping or sequence
        Faulty damper fractions (default 10 % c_nom on 1L and 1R).
    oscillatory_only : bool
        Only oscillatory modes (complex pairs, counted once).

    Returns
    -------
    pandas.DataFrame
        Columns ``name`` (nominal mode's name), ``frequency_hz``, ``damping_ratio``,
        ``frequency_hz_faulty``, ``damping_ratio_faulty``, ``d_damping_ratio``
        (faulty - nominal), ``name_faulty``, ``eigenvalue``, ``eigenvalue_faulty`` [1/s];
        sorted by nominal frequency. Unpaired modes
        (a different count) are left out; ``attrs["counts"]`` gives both counts.
    """
    nom = modes_table(model.with_damper_fractions(None), speed_kmh, oscillatory_only)
    fau = modes_table(model.with_damper_fractions(_fault_vector(fault)), speed_kmh,
                      oscillatory_only)
    ln = nom["eigenvalue"].to_numpy(dtype=complex)
    lf = fau["eigenvalue"].to_numpy(dtype=complex)
    rows, cols = linear_sum_assignment(np.abs(ln[:, None] - lf[None, :]))
    out = pd.DataFrame({
        "name": nom["name"].to_numpy()[rows],
        "frequency_hz": nom["frequency_hz"].to_numpy()[rows],
        "damping_ratio": nom["damping_ratio"].to_numpy()[rows],
        "frequency_hz_faulty": fau["frequency_hz"].to_numpy()[cols],
        "damping_ratio_faulty": fau["damping_ratio"].to_numpy()[cols],
        "name_faulty": fau["name"].to_numpy()[cols],
        "eigenvalue": ln[rows],
        "eigenvalue_faulty": lf[cols],
    })
    out["d_damping_ratio"] = out.damping_ratio_faulty - out.damping_ratio
    out = out.sort_values("frequency_hz", kind="stable").reset_index(drop=True)
    out.attrs["counts"] = {"nominal": len(nom), "faulty": len(fau)}
    out.attrs["speed_kmh"] = float(speed_kmh)
    return out


# --------------------------------------------------------------------------------------------
# All figures and tables of section 6 at once (for `make demo`)
# --------------------------------------------------------------------------------------------

STUDY_SETTINGS: dict[str, frozenset[str] | None] = {
    name: frozenset(spec) if isinstance(spec, Node) else None for name, spec in ANALYSIS.items()
}
"""Keys of the ``analysis`` group (``conf/analysis/study.yaml``) that :func:`save_study_figures`
reads, per analysis (None: a free mapping, the fault's damper fractions), from its schema
:data:`damperml.schema.ANALYSIS`. The values live in ``conf/`` only."""


def study_settings(cfg: Mapping) -> dict[str, Any]:
    """The ``analysis`` group of a composed config, checked against :data:`damperml.schema.ANALYSIS`.

    Parameters
    ----------
    cfg : mapping
        The root config composed with ``+analysis=study`` (or any mapping with an ``analysis``
        node of that form).

    Returns
    -------
    dict
        The ``analysis`` node as plain containers.

    Raises
    ------
    ValueError
        No ``analysis`` node; or (:class:`damperml.schema.ConfigError`) an unknown or missing
        key or a bad value, named with its path (``analysis.s_curve.speed_kmh``).
    """
    if "analysis" not in cfg:
        raise ValueError("cfg has no analysis group: compose the config with +analysis=study")
    return to_plain(validate(cfg["analysis"], ANALYSIS, "analysis"))


def _atomic_csv(df: pd.DataFrame, path: Any) -> None:
    atomic_write(path, df.to_csv)


def save_study_figures(out_dir: Any, cfg: Mapping, model: Any = None) -> dict[str, Any]:
    """Compute the analyses of section 6 and write their figures and tables.

    Writes (atomically) into ``out_dir``: ``fig05-07_s_curve_changes.png``,
    ``s_curve_signals.png``, ``s_curve_safety.csv``, ``fig08_eigenvalues.png``,
    ``modes.csv``, ``fig09-14_psd.png`` and ``psd_summary.csv``.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    cfg : mapping
        The composed root config with the ``analysis`` group (``+analysis=study``, see
        :func:`study_settings`); the irregularities are ``cfg.irregularity`` with seed
        ``cfg.seed``, the sampling rate ``cfg.simulate.fs_hz`` [Hz] and the PSDs' Welch
        settings ``cfg.features``.
    model : CoachModel, optional
        Default: built from ``cfg.vehicle``.

    Returns
    -------
    dict
        ``{name: Path}`` of the written files, plus ``"s_curve"``, ``"psd_summary"`` and
        ``"modes"`` DataFrames.

    Raises
    ------
    ValueError
        A bad ``analysis`` node (:func:`study_settings`).
    """
    c = study_settings(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = CoachModel.from_config(to_plain(cfg["vehicle"])) if model is None else model
    irr = load_irregularities(to_plain(cfg["irregularity"]), seed=int(cfg["seed"]))
    fs_hz = float(cfg["simulate"]["fs_hz"])
    fault = c["fault"]
    written: dict[str, Any] = {}

    sc = c["s_curve"]
    table, signals = s_curve_safety(
        model, load_track(sc["track"]), irr, float(sc["speed_kmh"]), fault,
        fs_hz=fs_hz, lead_in_m=float(sc["lead_in_m"]),
        flange_angle_deg=float(sc["flange_angle_deg"]), mu=sc["mu"], return_signals=True)
    atomic_savefig(plot_s_curve_changes(table), out / "fig05-07_s_curve_changes.png", dpi=120)
    atomic_savefig(plot_s_curve_signals(signals, table.attrs["nadal_limit"]),
                   out / "s_curve_signals.png", dpi=120)
    _atomic_csv(table, out / "s_curve_safety.csv")

    v_modes = float(c["modes"]["speed_kmh"])
    fig8 = eigenvalue_figure(model.with_damper_fractions(None),
                             model.with_damper_fractions(fault), v_modes)
    atomic_savefig(fig8, out / "fig08_eigenvalues.png", dpi=120)
    modes = modes_comparison(model, v_modes, fault)
    _atomic_csv(modes.drop(columns=["eigenvalue", "eigenvalue_faulty"]), out / "modes.csv")

    pc = c["psd"]
    psd = psd_comparison(model, load_track(pc["track"]), irr, list(pc["speeds_kmh"]), fault,
                         sections=list(pc["sections"]), channels=list(pc["channels"]),
                         fs_hz=fs_hz, max_length_m=pc["max_length_m"],
                         features=to_plain(cfg["features"]))
    atomic_savefig(plot_psd_comparison(psd), out / "fig09-14_psd.png", dpi=120)
    summary = psd_change_summary(psd)
    _atomic_csv(summary, out / "psd_summary.csv")

    for name in ("fig05-07_s_curve_changes.png", "s_curve_signals.png", "s_curve_safety.csv",
                 "fig08_eigenvalues.png", "modes.csv", "fig09-14_psd.png", "psd_summary.csv"):
        written[name] = out / name
    written.update({"s_curve": table, "psd_summary": summary, "modes": modes})
    return written


__all__ = [
    "CONDITIONS",
    "PAPER_FAULT",
    "PSD_CHANNELS",
    "PSD_SECTIONS",
    "SAFETY_QUANTITIES",
    "SAFETY_WHEELS",
    "STATISTICS",
    "STUDY_SETTINGS",
    "flange_climb_ratio",
    "modes_comparison",
    "nadal_limit",
    "percentage_change",
    "plot_psd_comparison",
    "plot_run_channels",
    "plot_s_curve_changes",
    "plot_s_curve_signals",
    "psd_change_summary",
    "psd_comparison",
    "s_curve_safety",
    "safety_statistics",
    "save_study_figures",
    "simulate_pair",
    "study_settings",
    "t_gamma",
    "wheel_signals",
    "with_lead_in",
]
