"""Time-domain simulation of the coach on a track: 36 acceleration channels and wheel forces.

Integrator (docs/vehicle.md): the assembled linear system ``x' = A x + B w(t) + G g(x, t)`` is
discretised exactly for its linear part (matrix exponential, first-order hold on the inputs
``w = [u; u']``), and the nonlinear forces ``g`` (creep saturation, flange contact, bump stops)
are added by an exponential predictor-corrector: "etd2" (exponential Euler predictor,
trapezoidal first-order-hold corrector; second order, 8 substeps per 200 Hz sample by default)
or "etd3" (Adams-Bashforth predictor, corrector on the parabola through the previous, current
and predicted forces; third order, for the same two force evaluations a step), or "etd3_pec"
(etd3 with one evaluation a step; the study's default, 5 substeps). The stiff creep
damping (time constants of a few ms) lives in the exactly integrated linear part, so the step
is limited only by the much slower nonlinear forces. The per-step loop is compiled with numba;
the input response is one matrix product per chunk. A batch (several damper vectors on the
same track, speed and irregularity realisation) is one state array. The contact is the coach's
``contact.model``: the linear law of :func:`damperml.sim.contact.wheelset_contact` (default) or
the real-profile contact of :func:`damperml.sim.contact.profile_wheelset_contact`, a value
(:class:`~damperml.sim.contact.LinearContactLaw`, :class:`~damperml.sim.contact.ProfileContactLaw`)
whose type selects the force evaluation: each law has its own compiled loop.

Acceleration channels (one per sensor of the coach's layout, ``CoachModel.sensors``; the
default is :data:`damperml.channels.CHANNELS`) are specific forces [m/s^2] at the
sensor point in the track-following frame of the sensor's body: vertical without static g;
lateral = point acceleration relative to that frame + the non-compensated acceleration
``V^2 kappa - g cant/(2 b0)`` at the body (so a carbody on a steady curve reads the cant
deficiency, positive towards the left). Axlebox vertical = rail motion ``V^2 d2z/ds2``.

Longer than 1000 lines: one concept, the time integration of a batch. The compiled step loop of
the three schemes, the batch's stacked matrices, the post-processing of its outputs and the
``solve_ivp`` reference share private kernel structures (the NamedTuples the loop takes) that a
split would have to make public.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numba.core.caching import FunctionCache
from numba.extending import overload
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline, CubicSpline
from scipy.optimize import fsolve
from threadpoolctl import threadpool_limits

from damperml.channels import WHEELS
from damperml.lti import hold_integrals
from damperml.scenarios import ComponentFaults
from damperml.sim import contact
from damperml.sim.contact import (
    LinearContactLaw,
    ProfileContactLaw,
    profile_params,
    profile_wheelset_contact,
    wheelset_contact,
)
from damperml.sim.vehicle import (
    BODIES,
    DOF_NAMES,
    INPUT_NAMES,
    N_DOF,
    N_INPUT,
    CoachModel,
    LinearSystem,
    sensor_matrices,
)

__all__ = [
    "CHUNK_STEPS",
    "EXTRA_KEYS",
    "INPUT_ERROR_LIMIT",
    "INPUT_GRID_MAX_M",
    "INPUT_POINTS_PER_WAVELENGTH",
    "N_STATE",
    "N_W",
    "INTEGRATORS",
    "InputProfile",
    "RunResult",
    "critical_speed_kmh",
    "input_grid_m",
    "max_real_part",
    "nonlinear_forces",
    "quasi_static_state",
    "reference_solve_ivp",
    "simulate",
    "simulate_batch",
    "spline_error_bound",
]


_KERNEL_DEPENDENCIES = (contact,)
"""Modules whose compiled functions the kernels below compile into themselves."""


def _dependency_digest() -> str:
    """sha256 of the source of :data:`_KERNEL_DEPENDENCIES` (read, never written)."""
    h = hashlib.sha256()
    for module in _KERNEL_DEPENDENCIES:
        try:
            h.update(Path(module.__file__).read_bytes())
        except OSError:  # not a plain file (a zipped install): the loader has the source
            h.update(module.__spec__.loader.get_source(module.__name__).encode())
    return h.hexdigest()


class _KernelCache(FunctionCache):
    """numba's on-disk cache of a kernel, keyed also on the contact law's source.

    numba keys a cached function on its own file and bytecode only; the kernels here compile
    :mod:`damperml.sim.contact`'s functions into themselves, so an edit of contact.py would be
    served the kernels of the old law. With its digest in the index key, a changed contact.py
    misses the cache and compiles afresh (the stale entries stay, unused), and importing this
    module deletes nothing.
    """

    def _index_key(self, sig, codegen):
        return (*super()._index_key(sig, codegen), _dependency_digest())


def _kernel(**options: Any) -> Any:
    """``numba.njit(cache=True, **options)`` with :class:`_KernelCache` as its cache."""
    def compile_(fn):
        dispatcher = njit(**options)(fn)
        dispatcher._cache = _KernelCache(fn)  # what njit(cache=True) does, with the subclass
        return dispatcher
    return compile_


N_STATE = 2 * N_DOF
N_W = 2 * N_INPUT
CHUNK_STEPS = 8192
EXTRA_KEYS = ("wheel_force_y_N", "wheel_force_z_N", "creep_force_x_N", "creep_force_y_N",
              "creepage_x", "creepage_y", "flange_force_N", "flange_contact", "wear_number_N")


@dataclass
class RunResult:
    """One simulated run.

    Attributes
    ----------
    time_s : ndarray (n,)
    distance_m : ndarray (n,)
        Position of the carbody centre along the track [m]; wheelset ``i`` is at
        ``distance_m + x_i`` (x_1 = +10.78 m ... x_4 = -10.78 m).
    acc : ndarray (n, n_sensors)
        Acceleration channels [m/s^2], one per sensor of the coach's layout, in its order.
    extra : dict of str to ndarray
        Per wheel (columns 1L, 1R, ... 4R), shape (n, 8): ``wheel_force_y_N`` (lateral
        force of the rail on the wheel: creep + flange + gravitational share),
        ``wheel_force_z_N`` (normal load Q incl. dynamics), ``creep_force_x_N``,
        ``creep_force_y_N`` (saturated), ``creepage_x``, ``creepage_y`` [-],
        ``flange_force_N`` (lateral flange force, 0 when not in contact),
        ``flange_contact`` (bool), ``wear_number_N`` (T-gamma, eq. 15).
    meta : dict
        ``speed_kmh``, ``faults`` (:class:`damperml.scenarios.ComponentFaults`),
        ``damper_fractions`` (its primary vertical dampers, the study's view),
        ``fs_hz``, ``s_start_m``, ``s_end_m`` (the last sample's carbody position),
        ``substeps``, ``integrator``, ``payload_kg``, ``sensor_noise`` and
        ``critical_speed_kmh`` of this configuration: all deterministic, so a run file that
        keeps them stays reproducible.
    states : ndarray (n, 52) or None
        State history, with ``keep_states`` only.
    sensors : SensorLayout or None
        The coach's sensor layout: the columns of ``acc``.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    acc: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    states: np.ndarray | None = None
    sensors: Any = None

    def arrays(self) -> dict[str, np.ndarray]:
        """Flat dict ready for ``np.savez``: time, distance, acc, channel names, extras."""
        out = {"time_s": self.time_s, "distance_m": self.distance_m, "acc": self.acc,
               "channels": np.asarray(self.sensors.names), "wheels": np.asarray(WHEELS),
               "damper_fractions": np.asarray(self.meta.get("damper_fractions", np.ones(8)))}
        out.update(self.extra)
        return out


# -- inputs --------------------------------------------------------------------------------


INPUT_GRID_MAX_M = 0.25
"""Coarsest input grid [m] (the study's: 20 points per 5 m wavelength)."""

INPUT_POINTS_PER_WAVELENGTH = 8
"""Grid points per shortest irregularity wavelength when that is below 2 m."""

INPUT_ERROR_LIMIT = 0.01
"""Largest allowed relative error of the spline-interpolated rail inputs at the shortest
wavelength (:func:`spline_error_bound`); a coarser grid is an error."""


def spline_error_bound(wavelength_m: float, grid_m: float) -> float:
    """Worst relative error of a cubic spline through a sinusoid sampled on a uniform grid.

    The interpolating cubic spline of ``exp(i Omega s)`` on an unbounded grid of step ``h`` is
    ``exp(i Omega s) * c * sum_k exp(-i theta (t - k)) B3(t - k)`` with ``theta = Omega h``,
    ``t = s / h - floor(s / h)``, ``B3`` the centred cubic B-spline and ``c = 3 / (2 + cos
    theta)`` (interpolation at the knots). The bound is the largest ``|spline / exact - 1|``
    over ``t``, which is also the worst case over the phase of a real harmonic. The same
    factor applies to the value, the slope and the curvature tables (each is splined
    separately), so it bounds the error of the rail acceleration ``V^2 d2z/ds2``.

    Parameters
    ----------
    wavelength_m : float
        Wavelength [m] of the harmonic (> 0).
    grid_m : float
        Grid step [m] (> 0).

    Returns
    -------
    float
        Relative error [-]: 0.12 % at 8 points per wavelength, 2.8 % at 4, 100 % at 2.

    Examples
    --------
    >>> round(spline_error_bound(1.0, 0.125), 4)
    0.0012
    """
    if not (np.isfinite(wavelength_m) and wavelength_m > 0):
        raise ValueError(f"wavelength_m = {wavelength_m!r} must be > 0")
    if not (np.isfinite(grid_m) and grid_m > 0):
        raise ValueError(f"grid_m = {grid_m!r} must be > 0")
    theta = 2 * np.pi * grid_m / wavelength_m
    t = np.linspace(0.0, 1.0, 201)[:, None]
    x = np.abs(t - np.arange(-2, 4)[None, :])
    b3 = np.where(x < 1, 2 / 3 - x**2 + x**3 / 2, np.where(x < 2, (2 - x) ** 3 / 6, 0.0))
    ratio = 3 / (2 + np.cos(theta)) * np.sum(np.exp(-1j * theta * (t - np.arange(-2, 4))) * b3,
                                               axis=1)
    return float(np.abs(ratio - 1).max())


def input_grid_m(wavelength_min_m: float | None) -> float:
    """Input grid [m] for irregularities down to ``wavelength_min_m`` [m] (None: none).

    ``min(0.25 m, wavelength_min_m / 8)``: the study's 0.25 m down to 2 m wavelengths (so its
    data stay as they are), then 8 points per shortest wavelength (error <= 0.12 %,
    :func:`spline_error_bound`): 0.125 m for 1 m, 0.0625 m for 0.5 m.
    """
    if wavelength_min_m is None:
        return INPUT_GRID_MAX_M
    return min(INPUT_GRID_MAX_M, float(wavelength_min_m) / INPUT_POINTS_PER_WAVELENGTH)


class InputProfile:
    """Prescribed inputs ``u``, ``u'`` and rail accelerations along the track for one speed.

    Track geometry is tabulated on the input grid (heading, its integral, curvature, cant)
    and interpolated linearly; irregularities are tabulated on the same grid and interpolated
    with cubic splines (value, first and second derivative separately). The grid follows the
    irregularities' shortest wavelength (:func:`input_grid_m`: 0.25 m for the study's 5 m).

    Parameters
    ----------
    model : CoachModel
    layout : TrackLayout-like
        ``curvature(s)``, ``cant(s)``, ``heading(s)`` (optional) and ``length_m``.
    irregularities : object with ``evaluate(s)`` or None
        None: ideal track. An optional attribute ``wavelength_min_m`` [m] (as
        :class:`damperml.sim.irregularity.TrackIrregularities` has) sets the grid; without it
        the grid is 0.25 m.
    speed_m_s : float
    s_lo_m, s_hi_m : float
        Range of the carbody centre position to cover.
    grid_m : float, optional
        Input grid [m] instead of :func:`input_grid_m` (e.g. for a convergence study).

    Raises
    ------
    ValueError
        ``grid_m`` too coarse for the shortest wavelength: the spline error there would
        exceed :data:`INPUT_ERROR_LIMIT`.
    """

    def __init__(self, model: CoachModel, layout: Any, irregularities: Any, speed_m_s: float,
                 s_lo_m: float, s_hi_m: float, grid_m: float | None = None) -> None:
        wavelength_min = getattr(irregularities, "wavelength_min_m", None)
        ds = input_grid_m(wavelength_min) if grid_m is None else float(grid_m)
        if not (np.isfinite(ds) and ds > 0):
            raise ValueError(f"grid_m = {grid_m!r} must be > 0 [m]")
        if wavelength_min is not None:
            error = spline_error_bound(float(wavelength_min), ds)
            if error > INPUT_ERROR_LIMIT:
                raise ValueError(
                    f"input grid_m = {ds:g} m cannot represent the irregularities' shortest "
                    f"wavelength {float(wavelength_min):g} m: the spline error there would be "
                    f"{100 * error:.1f} % (limit {100 * INPUT_ERROR_LIMIT:g} %); leave grid_m unset "
                    f"({input_grid_m(wavelength_min):g} m for this wavelength)")
        self.grid_m = ds
        self.model = model
        self.v = float(speed_m_s)
        self.offsets = np.array([model.bodies[b].x_m for b in BODIES])
        reach = float(np.abs(self.offsets).max()) + 2.0
        grid = np.arange(s_lo_m - reach, s_hi_m + reach + ds, ds)
        self.grid = grid
        length = float(layout.length_m)
        sc = np.clip(grid, 0.0, length)
        kappa = np.asarray(layout.curvature(sc), dtype=float)
        cant = np.asarray(layout.cant(sc), dtype=float)
        if hasattr(layout, "heading"):
            heading = np.asarray(layout.heading(sc), dtype=float)
        else:
            heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
        # beyond the track ends: straight continuation (heading constant)
        self.kappa = np.where((grid < 0) | (grid > length), 0.0, kappa)
        self.cant = cant
        self.heading = heading
        self.heading_int = np.concatenate(
            [[0.0], np.cumsum(0.5 * (heading[1:] + heading[:-1]) * ds)])
        # the frame offset is a small difference of the heading integral: a linear
        # interpolation's ripple (kappa ds^2 / 8) would shake the vehicle at V / ds, so use the
        # Hermite cubic with the exact slope (the heading)
        self.heading_int_spline = CubicHermiteSpline(grid, self.heading_int, heading)
        self.dcant = np.gradient(cant, ds)
        self.irr = None
        if irregularities is not None:
            self.irr = _irregularity_splines(irregularities, float(grid[0]), float(grid[-1]), ds)

    def _interp(self, table: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self.grid, table)

    def __call__(self, s_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inputs at carbody positions ``s_c`` (n,).

        Returns
        -------
        w : ndarray (n, 88)
            ``[u, u']`` in :data:`damperml.sim.vehicle.INPUT_NAMES` order.
        rail_acc : ndarray (n, 8)
            Second time derivatives of the wheelset z [m/s^2] and roll [rad/s^2] inputs
            (columns ws1_z, ws1_roll, ...).
        kappa_c : ndarray (n,)
            Curvature at the carbody centre.
        """
        m, v = self.model, self.v
        s_c = np.asarray(s_c, dtype=float)
        n = s_c.size
        w = np.zeros((n, N_W))
        rail_acc = np.zeros((n, 8))
        b2 = 2 * m.b0
        th_c = self._interp(self.heading, s_c)
        yi_c = self.heading_int_spline(s_c)
        k_c = self._interp(self.kappa, s_c)
        ui = INPUT_NAMES.index
        for b, a in zip(BODIES, self.offsets):
            s_b = s_c + a
            th_b = self._interp(self.heading, s_b)
            k_b = self._interp(self.kappa, s_b)
            cant_b = self._interp(self.cant, s_b)
            w[:, ui(f"{b}_frame_y")] = self.heading_int_spline(s_b) - yi_c - a * th_c
            w[:, N_INPUT + ui(f"{b}_frame_y")] = v * (th_b - th_c - a * k_c)
            w[:, ui(f"{b}_frame_yaw")] = th_b - th_c
            w[:, N_INPUT + ui(f"{b}_frame_yaw")] = v * (k_b - k_c)
            w[:, ui(f"{b}_frame_roll")] = -cant_b / b2
            w[:, N_INPUT + ui(f"{b}_frame_roll")] = -v * self._interp(self.dcant, s_b) / b2
            w[:, ui(f"{b}_anc")] = v * v * k_b - m.g * cant_b / b2
            if b.startswith("ws"):
                i = int(b[2:])
                w[:, ui(f"ws{i}_curvature")] = k_b
                if self.irr is not None:
                    r = {key: spl(s_b) for key, spl in self.irr.items()}
                    cz, cr, cy = ui(f"ws{i}_z"), ui(f"ws{i}_roll"), ui(f"ws{i}_track_y")
                    w[:, cz] = 0.5 * (r["z_left"] + r["z_right"])
                    w[:, cr] = (r["z_left"] - r["z_right"]) / b2
                    # rails' mean alignment, seen from the axle centre: a cross-level roll of
                    # the wheelset moves its contact points (r0 below the axle) by r0 * roll
                    w[:, cy] = 0.5 * (r["y_left"] + r["y_right"]) - m.r0 * w[:, cr]
                    w[:, N_INPUT + cz] = v * 0.5 * (r["z_left_d1"] + r["z_right_d1"])
                    w[:, N_INPUT + cr] = v * (r["z_left_d1"] - r["z_right_d1"]) / b2
                    w[:, N_INPUT + cy] = (v * 0.5 * (r["y_left_d1"] + r["y_right_d1"])
                                          - m.r0 * w[:, N_INPUT + cr])
                    rail_acc[:, 2 * (i - 1)] = v * v * 0.5 * (r["z_left_d2"] + r["z_right_d2"])
                    rail_acc[:, 2 * (i - 1) + 1] = v * v * (r["z_left_d2"] - r["z_right_d2"]) / b2
        return w, rail_acc, k_c


_IRR_CACHE: dict[tuple, dict] = {}


def _irregularity_splines(irr: Any, lo: float, hi: float, ds: float) -> dict:
    key = (id(irr), round(lo, 6), round(hi, 6), ds)
    if key not in _IRR_CACHE:
        grid = lo + ds * np.arange(math.ceil((hi - lo) / ds) + 1)
        vals = irr.evaluate(grid)
        for k, arr in vals.items():
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"irregularities: {k} has non-finite values in [{lo:.1f}, {hi:.1f}] m")
        _IRR_CACHE.clear()  # one realisation at a time: bounds memory
        _IRR_CACHE[key] = {k: CubicSpline(grid, np.asarray(vals[k], dtype=float))
                           for k in vals if k.split("_d")[0] in ("z_left", "z_right", "y_left", "y_right")}
        _IRR_CACHE[key]["_ref"] = irr  # keep the object alive while cached (id reuse)
    out = dict(_IRR_CACHE[key])
    out.pop("_ref")
    return out


# -- discretisation ------------------------------------------------------------------------


INTEGRATORS = ("etd2", "etd3", "etd3_pec")
"""Schemes for the nonlinear forces (docs/vehicle.md, "Integrator"): ``etd2`` exponential
Euler predictor and trapezoidal corrector (second order); ``etd3`` exponential Adams-Bashforth
predictor and a corrector on the parabola through the last, the current and the predicted
forces (third order, the same two force evaluations per step); ``etd3_pec`` etd3 with one
evaluation per step, the predicted state's forces standing in for the corrected state's in
the next step (its error O(h^3), so still third order), plus one at every output sample so
that the stored forces and accelerations are the state's own."""


@dataclass
class _Discrete:
    lin: LinearSystem
    Phi: np.ndarray
    Bd0: np.ndarray  # multiplies w_n
    Bd1: np.ndarray  # multiplies w_{n+1}
    P0G: np.ndarray  # times g held constant over the step
    P1G: np.ndarray  # times the slope of g over the step, (g_{n+1} - g_n) for etd2
    C3G: np.ndarray  # (P1 + P2) G / 2: etd3's corrector, times g_{n+1} - 2 g_n + g_{n-1}


def _discrete_system(lin: LinearSystem, h: float) -> _Discrete:
    Phi, P0, P1, P2 = hold_integrals(lin.A, h)
    return _Discrete(lin, Phi, (P0 - P1) @ lin.B, P1 @ lin.B, P0 @ lin.G, P1 @ lin.G,
                     0.5 * (P1 + P2) @ lin.G)


def _kernel_propagators(discs: Sequence[_Discrete]) -> "Propagators":
    """Every member's Phi, P0G, P1G, C3G stacked and transposed, (nb, 52, 52),
    (nb, 10, 52) x 3 (:class:`Propagators`)."""
    return Propagators(*(np.ascontiguousarray(np.stack([getattr(d, name).T for d in discs]))
                         for name in Propagators._fields))


# -- critical speed ------------------------------------------------------------------------


def max_real_part(model: CoachModel, speed_kmh: float) -> float:
    """Largest real part [1/s] of the linearised coach's eigenvalues at a speed."""
    return float(model.linearised(speed_kmh).eigenvalues().real.max())


def critical_speed_kmh(model: CoachModel, v_max_kmh: float = 600.0, tol_kmh: float = 0.1) -> float:
    """Nominal (linear) critical speed: the lowest speed at which an eigenvalue crosses Re = 0.

    Scans 10 km/h steps from 5 km/h, then bisects.

    Returns
    -------
    float
        Critical speed [km/h]; ``inf`` if stable up to ``v_max_kmh``.
    """
    cached = getattr(model, "_critical_speed_kmh", None)
    if cached is not None:
        return cached
    key = _model_key(model)
    if key in _CRITICAL_CACHE:
        model._critical_speed_kmh = _CRITICAL_CACHE[key]
        return model._critical_speed_kmh
    lo = 5.0
    if max_real_part(model, lo) >= 0:
        model._critical_speed_kmh = lo
        return lo
    v = lo
    crit = math.inf
    while v < v_max_kmh:
        v_next = min(v + 10.0, v_max_kmh)
        if max_real_part(model, v_next) >= 0:
            a, b = v, v_next
            while b - a > tol_kmh:
                mid = 0.5 * (a + b)
                a, b = (a, mid) if max_real_part(model, mid) >= 0 else (mid, b)
            crit = 0.5 * (a + b)
            break
        v = v_next
    model._critical_speed_kmh = crit
    _CRITICAL_CACHE[key] = crit
    return crit


_CRITICAL_CACHE: dict[str, float] = {}


def _model_key(model: CoachModel) -> str:
    """Hash of a model's parameters and faults (for caching analyses)."""
    blob = json.dumps([model.params, model.damper_fractions.tolist(), model.faults.others],
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


# -- nonlinear forces (numba) --------------------------------------------------------------


@njit(cache=True)
def _bump_force(d, table_d, table_f, slope):
    a = abs(d)
    if a <= table_d[0]:
        return 0.0
    n = table_d.shape[0]
    if a >= table_d[n - 1]:
        mag = table_f[n - 1] + (a - table_d[n - 1]) * slope
    else:
        j = 1
        while table_d[j] < a:
            j += 1
        t = (a - table_d[j - 1]) / (table_d[j] - table_d[j - 1])
        mag = table_f[j - 1] + t * (table_f[j] - table_f[j - 1])
    return mag if d > 0 else -mag


@njit(cache=True, inline="always")
def _wheel_loads(i, x, b, k, fin, maps):  # pragma: no cover - compiled
    """Left and right wheel loads of wheelset i [N] of member b at step k: the inputs' part
    plus the state's share."""
    ql = fin.qin[b, k, 2 * i]
    qr = fin.qin[b, k, 2 * i + 1]
    qx = maps.Qx
    for jj in range(maps.qcols.shape[0]):
        j = maps.qcols[jj]
        ql += qx[b, 2 * i, j] * x[j]
        qr += qx[b, 2 * i + 1, j] * x[j]
    return ql, qr


@njit(cache=True, inline="always")
def _bump_forces(x, k, fin, maps, g):  # pragma: no cover - compiled
    """The two secondary lateral bump-stop forces at step k into g[8], g[9]."""
    for s in range(2):
        d = fin.bsin[k, s]
        for jj in range(maps.bcols.shape[0]):
            j = maps.bcols[jj]
            d += maps.Jbs[s, j] * x[j]
        g[8 + s] = _bump_force(d, maps.bump_m, maps.bump_N, maps.bump_slope)


def _linear_forces(law, x, b, k, fin, maps, g, det, rows, normal):  # pragma: no cover - compiled
    """:func:`_nl_eval` of the linear contact law (:func:`damperml.sim.contact.wheelset_contact`):
    g is the saturated creep forces minus their linear part (which the LinearSystem holds)
    plus the flange forces."""
    b0 = law.b0
    for i in range(4):
        ql, qr = _wheel_loads(i, x, b, k, fin, maps)
        res = wheelset_contact(x[maps.iy[i]] - fin.yt[k, i], x[maps.ivy[i]] - fin.vyt[k, i],
                               x[maps.ip[i]], x[maps.ivp[i]], fin.kap[k, i], ql, qr, law)
        fxl, fxr, fyl, fyr, fxl_lin, fy_lin, fl_l, fl_r = (res[3], res[4], res[5], res[6],
                                                           res[7], res[8], res[9], res[10])
        g[i] = (fyl - fy_lin) + (fyr - fy_lin) + fl_l + fl_r
        g[4 + i] = -b0 * (fxl - fxl_lin) + b0 * (fxr + fxl_lin)
    _bump_forces(x, k, fin, maps, g)


def _profile_forces(law, x, b, k, fin, maps, g, det, rows, normal):  # pragma: no cover - compiled
    """:func:`_nl_eval` of the real-profile contact
    (:func:`damperml.sim.contact.profile_wheelset_contact`): g is the profile contact's lateral
    force and yaw moment minus the linear part the LinearSystem holds (linear creep with the
    quasi-linearised conicity and the gravitational stiffness K_gy; K_gpsi stays linear).
    ``det`` (4, 2, 8) receives the per-wheel details."""
    v, f11, f22, lam, r0, b0, k_gy = (law.speed_m_s, law.f11, law.f22, law.conicity, law.r0,
                                      law.b0, law.K_gy)
    for i in range(4):
        ql, qr = _wheel_loads(i, x, b, k, fin, maps)
        y_r = x[maps.iy[i]] - fin.yt[k, i]
        vy_r = x[maps.ivy[i]] - fin.vyt[k, i]
        psi = x[maps.ip[i]]
        dpsi = x[maps.ivp[i]]
        kap = fin.kap[k, i]
        fy, mz = profile_wheelset_contact(y_r, vy_r, psi, dpsi, kap, ql, qr, law, det, i, rows,
                                          normal)
        g[i] = fy + 2.0 * f22 * (vy_r / v - psi) + k_gy * y_r
        g[4 + i] = mz + 2.0 * f11 * b0 * (lam * y_r / r0 + b0 * (dpsi / v + kap))
    _bump_forces(x, k, fin, maps, g)


def _nl_eval(law, x, b, k, fin, maps, g, det, rows, normal):  # pragma: no cover - compiled
    """Nonlinear generalised forces g (10,) of ``law``'s contact model at the state x (52,) of
    member b and the inputs' row k, written into g (inputs indexed, not sliced: no array views
    in the step loop); ``det``, ``rows``, ``normal``: the profile contact's details and
    scratch. Compiled only: the implementation is chosen by the law's type (overload below),
    so each contact model gets its own step loop with no branch on it."""
    raise NotImplementedError("_nl_eval is compiled into the step loop only")


# called, not inlined: inlining the profile contact at every call site of the step loop took
# numba 77 s to compile (13 s linear) against 15.5 s (8.9 s) called, for the same run time
# (1000 m, 4 members: 0.88 s profile, 0.45-0.49 s linear either way) and the same results
@overload(_nl_eval)
def _nl_eval_of_law(law, x, b, k, fin, maps, g, det, rows, normal):
    cls = getattr(law, "instance_class", None)
    if cls is LinearContactLaw:
        return _linear_forces
    if cls is ProfileContactLaw:
        return _profile_forces
    return None


class Propagators(NamedTuple):
    """Every batch member's discrete propagators, transposed (:func:`_kernel_propagators`):
    the step loop propagates column by column (axpy over the rows vectorises; the rows' dot
    products did not)."""

    Phi: np.ndarray  # (nb, 52, 52) e^{A h}
    P0G: np.ndarray  # (nb, 10, 52) P0 G: times g held over the step
    P1G: np.ndarray  # (nb, 10, 52) P1 G: times g's slope over the step
    C3G: np.ndarray  # (nb, 10, 52) (P1 + P2) G / 2: etd3's corrector


class ForceInputs(NamedTuple):
    """The inputs the nonlinear forces read, one row per step boundary k = 0 .. n of a chunk."""

    yt: np.ndarray    # (n + 1, 4) lateral track position under each wheelset [m]
    vyt: np.ndarray   # (n + 1, 4) its rate [m/s]
    kap: np.ndarray   # (n + 1, 4) curvature under each wheelset [1/m]
    qin: np.ndarray   # (nb, n + 1, 8) wheel loads from the inputs [N], per member
    bsin: np.ndarray  # (n + 1, 2) bump-stop deflections from the inputs [m]


class ForceMaps(NamedTuple):
    """How a member's state enters the nonlinear forces (fixed over a run)."""

    Qx: np.ndarray      # (nb, 8, 52) wheel loads per state [N], per member
    qcols: np.ndarray   # state columns some member's Qx uses
    Jbs: np.ndarray     # (2, 52) bump-stop deflections per state
    bcols: np.ndarray   # state columns Jbs uses
    iy: np.ndarray      # (4,) state index of each wheelset's lateral displacement
    ivy: np.ndarray     # (4,) ... its velocity
    ip: np.ndarray      # (4,) ... its yaw
    ivp: np.ndarray     # (4,) ... its yaw rate
    bump_m: np.ndarray  # bump-stop table: deflections [m]
    bump_N: np.ndarray  # ... forces [N]
    bump_slope: float   # force slope beyond the table [N/m]


class Scheme(NamedTuple):
    """An exponential predictor-corrector of :data:`INTEGRATORS` as the step loop runs it."""

    substeps: int          # steps per output sample
    adams_bashforth: bool  # etd3, etd3_pec: AB predictor, parabolic corrector (etd2: neither)
    pec: bool              # etd3_pec: one force evaluation a step (plus one per output sample)


_SCHEMES = {"etd2": (False, False), "etd3": (True, False), "etd3_pec": (True, True)}
"""(adams_bashforth, pec) of each of :data:`INTEGRATORS`."""


def _scheme(integrator: str, substeps: int) -> Scheme:
    return Scheme(int(substeps), *_SCHEMES[integrator])


class ChunkOutputs(NamedTuple):
    """What the step loop stores at the output samples of a chunk."""

    X: np.ndarray  # (nb, n_out, 52) the state after each output interval
    G: np.ndarray  # (nb, n_out, 10) the forces at the state before each output interval
    D: np.ndarray  # (nb, n_out or 0, 4, 2, 8) their per-wheel details (profile contact only)


@_kernel(fastmath=True)
def _integrate_chunk(X, G_prev, first, prop, R, fin, maps, law, scheme, out):
    """Advance the batch X (nb, 52) over R.shape[1] steps; store every substeps-th state.

    ``prop``: :class:`Propagators`; ``R`` (nb, n, 52): every member's input response over each
    step; ``fin``, ``maps``: :class:`ForceInputs`, :class:`ForceMaps`; ``law``: the contact law
    (:class:`damperml.sim.contact.LinearContactLaw` or
    :class:`~damperml.sim.contact.ProfileContactLaw`, one compiled loop each); ``scheme``:
    :class:`Scheme`. etd3's previous step's forces ``G_prev`` (nb, 10) carry over from chunk
    to chunk (``first``: this chunk starts the run, whose first step has none and
    extrapolates nothing). A chunk starts on an output sample, where etd3_pec evaluates the
    state's forces anyway.

    ``out.X[b, j]`` (:class:`ChunkOutputs`) receives the state after step
    ``(j + 1) substeps``; ``out.G[b, j]`` the forces at the state before step ``j substeps``
    (the previous output sample: evaluated by the step anyway), ``out.D[b, j]`` their
    per-wheel details (when ``out.D`` has rows: the profile contact)."""
    nb, n = X.shape
    nsteps = R.shape[1]
    n_sub = scheme.substeps
    ab = scheme.adams_bashforth
    pec = scheme.pec
    details = out.D.shape[1] != 0
    ng = 10
    g0 = np.zeros(ng)
    g1 = np.zeros(ng)
    xp = np.zeros(n)
    det = np.zeros((4, 2, 8))
    rows = np.zeros((2, 2, 12))
    normal = np.zeros((2, 4))
    k_out = 0
    for b in range(nb):
        k_out = 0
        x = X[b].copy()
        phi = prop.Phi[b]
        p0g = prop.P0G[b]
        p1g = prop.P1G[b]
        c3g = prop.C3G[b]
        gm = G_prev[b]
        rb = R[b]
        for k in range(nsteps):
            if not pec or k % n_sub == 0:
                _nl_eval(law, x, b, k, fin, maps, g0, det, rows, normal)
            else:  # etd3_pec: the forces at the last step's predicted state (same input row)
                for c in range(ng):
                    g0[c] = g1[c]
            if k % n_sub == 0:
                j = k // n_sub
                for c in range(ng):
                    out.G[b, j, c] = g0[c]
                if details:
                    for i in range(4):
                        for side in range(2):
                            for f in range(8):
                                out.D[b, j, i, side, f] = det[i, side, f]
            if ab and first and k == 0:
                for c in range(ng):
                    gm[c] = g0[c]
            # predictor; column form (axpy over the rows): vectorises; phi, p0g are transposed
            for r in range(n):
                xp[r] = rb[k, r]
            for c in range(n):
                xc = x[c]
                for r in range(n):
                    xp[r] += phi[c, r] * xc
            for c in range(ng):
                gc = g0[c]
                for r in range(n):
                    xp[r] += p0g[c, r] * gc
            if ab:  # Adams-Bashforth: g extrapolated along its last slope
                for c in range(ng):
                    gc = g0[c] - gm[c]
                    for r in range(n):
                        xp[r] += p1g[c, r] * gc
            _nl_eval(law, xp, b, k + 1, fin, maps, g1, det, rows, normal)
            # corrector: etd2 g linear from g_n to g(x*); etd3 the parabola through g_{n-1},
            # g_n, g(x*) (x+ - x* = (P1 + P2) G / 2 times its second difference)
            for r in range(n):
                x[r] = xp[r]
            if ab:
                for c in range(ng):
                    gc = g1[c] - 2.0 * g0[c] + gm[c]
                    gm[c] = g0[c]
                    for r in range(n):
                        x[r] += c3g[c, r] * gc
            else:
                for c in range(ng):
                    gc = g1[c] - g0[c]
                    for r in range(n):
                        x[r] += p1g[c, r] * gc
            if (k + 1) % n_sub == 0:
                for r in range(n):
                    out.X[b, k_out, r] = x[r]
                k_out += 1
        X[b] = x
    return k_out


@_kernel()
def _contact_details(x_all, yt, vyt, kap, qx_all, law, out):
    """Per-wheel contact quantities of the linear law at output samples: out (n, 8, 6) =
    (creepage_x, creepage_y, Fx, Fy, flange, Q_qs)."""
    n = x_all.shape[0]
    for k in range(n):
        for i in range(4):
            ql = qx_all[k, 2 * i]
            qr = qx_all[k, 2 * i + 1]
            res = wheelset_contact(x_all[k, 4 * i], x_all[k, 4 * i + 1] - vyt[k, i],
                                   x_all[k, 4 * i + 2], x_all[k, 4 * i + 3], kap[k, i], ql, qr,
                                   law)
            out[k, 2 * i, 0] = res[0]
            out[k, 2 * i + 1, 0] = res[1]
            out[k, 2 * i, 1] = res[2]
            out[k, 2 * i + 1, 1] = res[2]
            out[k, 2 * i, 2] = res[3]
            out[k, 2 * i + 1, 2] = res[4]
            out[k, 2 * i, 3] = res[5]
            out[k, 2 * i + 1, 3] = res[6]
            out[k, 2 * i, 4] = res[9]
            out[k, 2 * i + 1, 4] = res[10]
            out[k, 2 * i, 5] = ql
            out[k, 2 * i + 1, 5] = qr


# -- the simulator ---------------------------------------------------------------------------


def _nonzero_columns(qx: np.ndarray, jbs_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """State columns the wheel loads (any batch member) and bump-stop deflections use."""
    qcols = np.flatnonzero(np.abs(qx).sum(axis=(0, 1)) > 0).astype(np.int64)
    bcols = np.flatnonzero(np.abs(jbs_q).sum(axis=0) > 0).astype(np.int64)
    return qcols, bcols


def _contact_law(model: CoachModel, v: float) -> LinearContactLaw | ProfileContactLaw:
    """The coach's contact law at the speed v [m/s], as the compiled loops take it."""
    c = model.contact
    if model.profile_contact is not None:
        return profile_params(model.profile_contact, v, model.r0, model.b0,
                              c.friction_coefficient, c.shear_modulus_Pa)
    return LinearContactLaw(*(float(x) for x in (
        v, model.f11, model.f22, model.conicity, model.r0, model.b0, c.friction_coefficient,
        c.flangeway_clearance_m, c.flange_stiffness_N_m, c.flange_damping_Ns_m,
        c.flange_blend_m)))


def _same_law(a: LinearContactLaw | ProfileContactLaw,
              b: LinearContactLaw | ProfileContactLaw) -> bool:
    """Equal contact laws: the same type, scalars and tables."""
    return type(a) is type(b) and all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b))


def _force_maps(m: CoachModel, Qx: np.ndarray) -> ForceMaps:
    """:class:`ForceMaps` of the coach ``m`` with the wheel-load rows ``Qx`` (nb, 8, 52)."""
    iy, ivy, ip, ivp = _index_arrays()
    qcols, bcols = _nonzero_columns(Qx, m.bump_rows[:, :N_DOF])
    bt, bf = m.bump_table_m, m.bump_table_N
    return ForceMaps(Qx=np.ascontiguousarray(Qx), qcols=qcols, Jbs=_bump_state_rows(m),
                     bcols=bcols, iy=iy, ivy=ivy, ip=ip, ivp=ivp, bump_m=bt, bump_N=bf,
                     bump_slope=float((bf[-1] - bf[-2]) / (bt[-1] - bt[-2])))


def _index_arrays():
    iy = np.array([DOF_NAMES.index(f"ws{i}_y") for i in range(1, 5)])
    ip = np.array([DOF_NAMES.index(f"ws{i}_yaw") for i in range(1, 5)])
    return iy, iy + N_DOF, ip, ip + N_DOF


_TRACK_Y_INPUTS = [INPUT_NAMES.index(f"ws{i}_track_y") for i in range(1, 5)]
"""Input columns of the four wheelsets' lateral track position (+ N_INPUT: its rate)."""
_CURVATURE_INPUTS = [INPUT_NAMES.index(f"ws{i}_curvature") for i in range(1, 5)]
"""Input columns of the track curvature under the four wheelsets."""


def _bump_state_rows(m: CoachModel) -> np.ndarray:
    """Bump-stop deflection rows on the state (2, 52): the displacement part, zero velocities."""
    rows = np.zeros((2, N_STATE))
    rows[:, :N_DOF] = m.bump_rows[:, :N_DOF]
    return rows


def _validate_speed(speed_kmh: Any) -> float:
    try:
        v = float(speed_kmh)
    except (TypeError, ValueError) as err:
        raise ValueError(f"speed_kmh = {speed_kmh!r} is not a number") from err
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"speed_kmh = {speed_kmh!r} must be a finite number > 0")
    return v


@dataclass(frozen=True)
class _BatchGrid:
    """The checked segment and time grid of a batch."""

    speed_kmh: float
    s_start_m: float
    s_end_m: float
    fs_hz: float
    substeps: int
    integrator: str

    @property
    def speed_m_s(self) -> float:
        return self.speed_kmh / 3.6

    @property
    def step_s(self) -> float:
        """Integrator step h [s]."""
        return 1.0 / (self.fs_hz * self.substeps)

    @property
    def n_out(self) -> int:
        """Output samples, both ends included."""
        return math.floor((self.s_end_m - self.s_start_m) / self.speed_m_s * self.fs_hz + 1e-9) + 1

    @property
    def n_steps(self) -> int:
        return (self.n_out - 1) * self.substeps


def _check_batch_arguments(layout: Any, speed_kmh: Any, fs_hz: float, s_start_m: float,
                           s_end_m: float | None, substeps: int, payload_kg: float,
                           sensor_noise: float | None, integrator: str) -> _BatchGrid:
    """Validate the scalar arguments of :func:`simulate_batch` (errors name the argument)."""
    v_kmh = _validate_speed(speed_kmh)
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz = {fs_hz!r} must be > 0")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps = {substeps!r} must be an integer >= 1")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator = {integrator!r}; expected one of {INTEGRATORS}")
    if not (np.isfinite(payload_kg) and payload_kg >= 0):
        raise ValueError(f"payload_kg = {payload_kg!r} must be >= 0")
    if sensor_noise is not None and not (np.isfinite(sensor_noise) and sensor_noise >= 0):
        raise ValueError(f"sensor_noise = {sensor_noise!r} must be >= 0 [m/s^2]")
    length = float(layout.length_m)
    s_end = length if s_end_m is None else float(s_end_m)
    s_start = float(s_start_m)
    if not (0.0 <= s_start < s_end <= length + 1e-9):
        raise ValueError(f"segment [{s_start_m!r}, {s_end_m!r}] m must lie within [0, {length}] "
                         "with s_start_m < s_end_m")
    return _BatchGrid(v_kmh, s_start, s_end, float(fs_hz), int(substeps), str(integrator))


def _batch_models(model: CoachModel, fractions: Sequence[ComponentFaults], payload_kg: float,
                  names: Sequence[str], speed_kmh: float) -> list[CoachModel]:
    """One coach per fault vector, with the payload; error if a speed reaches hunting."""
    params = model.params
    if payload_kg:
        mass = dict(params["mass"])
        mass["carbody_kg"] = float(mass["carbody_kg"]) + float(payload_kg)
        params = {**params, "mass": mass}
    models = [CoachModel(params, f, checked=True) for f in fractions]  # model's own, + payload
    for name, m in zip(names, models):
        vc = critical_speed_kmh(m)
        if speed_kmh >= vc:
            raise ValueError(f"{name}: speed_kmh = {speed_kmh} is at or above the critical (hunting) "
                             f"speed {vc:.1f} km/h of this configuration; results would diverge")
    return models


@dataclass
class _BatchMatrices:
    """Every batch member's discrete system and contact data, stacked for the kernel."""

    discs: list[_Discrete]
    prop: Propagators    # (nb, ...) transposed (_kernel_propagators)
    B_stack: np.ndarray  # (176, nb * 52): input response of [w_n, w_n+1]
    b_used: np.ndarray   # (176,) inputs some member responds to
    Q0: tuple            # static wheel load per member [N]
    Qx_list: tuple       # per member (8, 52)
    Qw_list: tuple       # per member (8, 88)
    Qw_all: np.ndarray   # (88, nb * 8)
    Q0_all: np.ndarray   # (1, nb, 1)
    maps: ForceMaps      # its Qx: (nb, 8, 52)
    Jbs_u: np.ndarray    # (2, 44) bump-stop deflection per input
    law: LinearContactLaw | ProfileContactLaw  # the batch's one contact law


def _stack_matrices(models: Sequence[CoachModel], grid: _BatchGrid) -> _BatchMatrices:
    """Discretise every member at the batch's step and stack what the kernel reads."""
    discs = [_discrete_system(m.linearised(grid.speed_kmh), grid.step_s) for m in models]
    B_stack = np.ascontiguousarray(np.concatenate(
        [np.concatenate([d.Bd0, d.Bd1], axis=1) for d in discs], axis=0).T)  # (176, nb * 52)
    Q0, Qx_list, Qw_list = zip(*[m.wheel_load_matrices() for m in models])
    modes = {m.contact_model for m in models}
    if len(modes) != 1:
        raise ValueError(f"a batch needs one contact model; got {sorted(modes)}")
    # damper faults leave the contact as it is: one law serves the batch
    law = _contact_law(models[0], grid.speed_m_s)
    if not all(_same_law(law, _contact_law(m, grid.speed_m_s)) for m in models[1:]):
        raise ValueError("a batch needs one contact law; its members' contact constants differ")
    return _BatchMatrices(
        discs=discs,
        prop=_kernel_propagators(discs),
        B_stack=B_stack,
        b_used=np.any(B_stack != 0.0, axis=1),
        Q0=Q0, Qx_list=Qx_list, Qw_list=Qw_list,
        Qw_all=np.ascontiguousarray(np.concatenate(Qw_list, axis=0).T),  # (88, nb * 8)
        Q0_all=np.asarray(Q0, dtype=float)[None, :, None],
        maps=_force_maps(models[0], np.stack(Qx_list)),
        Jbs_u=models[0].bump_rows[:, N_DOF:],
        law=law,
    )


def _integrate_batch(models: Sequence[CoachModel], mats: _BatchMatrices, profile: InputProfile,
                     grid: _BatchGrid, names: Sequence[str],
                     fractions: Sequence[ComponentFaults]) -> tuple[np.ndarray, ...]:
    """March the batch from its quasi-static start over the segment, chunk by chunk.

    Returns
    -------
    out_X : ndarray (nb, n_out, 52)
        States at the output samples.
    out_G : ndarray (nb, n_out, 10)
        Nonlinear forces at the output samples (the step loop's own evaluations, the last
        sample's added here).
    out_D : ndarray (nb, n_out, 4, 2, 8) or None
        Their per-wheel details (profile contact; None for the linear contact).
    out_W : ndarray (n_out, 88)
        Inputs ``[u, u']`` at the output samples.
    out_rail : ndarray (n_out, 8)
        Rail accelerations at the output samples.
    """
    nb, substeps, h, v = len(models), grid.substeps, grid.step_s, grid.speed_m_s
    s_start, n_out, n_steps = grid.s_start_m, grid.n_out, grid.n_steps
    iy = mats.maps.iy
    it, ik = _TRACK_Y_INPUTS, _CURVATURE_INPUTS

    # initial state: nonlinear quasi-static equilibrium under the inputs at the start
    w0, _, _ = profile(np.array([s_start]))
    X = np.stack([quasi_static_state(m, d.lin, w0[0], mats.law)
                  for m, d in zip(models, mats.discs)])
    out_X = np.zeros((nb, n_out, N_STATE))
    out_X[:, 0] = X
    out_W = np.zeros((n_out, N_W))
    out_rail = np.zeros((n_out, 8))
    out_W[0] = w0[0]
    out_rail[0] = profile(np.array([s_start]))[1][0]
    out_G = np.zeros((nb, n_out, 10))
    profile_mode = isinstance(mats.law, ProfileContactLaw)
    out_D = np.zeros((nb, n_out, 4, 2, 8)) if profile_mode else None
    scheme = _scheme(grid.integrator, substeps)
    G_prev = np.zeros((nb, 10))
    k_done = 0
    chunk = CHUNK_STEPS - CHUNK_STEPS % substeps
    while k_done < n_steps:
        k1 = min(k_done + chunk, n_steps)
        ks = np.arange(k_done, k1 + 1)
        s_c = s_start + v * h * ks
        W, rail, _ = profile(s_c)
        # input response of every member over every step: one GEMM (n, 176) @ (176, nb * 52)
        # (inputs that are zero over the chunk - geometry on tangents, no irregularities,
        # structurally unused rates - are skipped)
        wcat = np.hstack([W[:-1], W[1:]])
        used = np.flatnonzero(mats.b_used & np.any(wcat != 0.0, axis=0))
        R = (wcat[:, used] @ mats.B_stack[used]).reshape(len(ks) - 1, nb, N_STATE)
        R = np.ascontiguousarray(R.transpose(1, 0, 2))
        fin = ForceInputs(
            yt=np.ascontiguousarray(W[:, it]),
            vyt=np.ascontiguousarray(W[:, [N_INPUT + j for j in it]]),
            kap=np.ascontiguousarray(W[:, ik]),
            qin=np.ascontiguousarray(
                ((W @ mats.Qw_all).reshape(len(ks), nb, 8) + mats.Q0_all).transpose(1, 0, 2)),
            bsin=np.ascontiguousarray(W[:, :N_INPUT] @ mats.Jbs_u.T))
        n_chunk_out = (k1 - k_done) // substeps
        o0 = k_done // substeps + 1
        buf = np.zeros((nb, n_chunk_out, N_STATE))
        # forces at outputs o0 - 1 ... (before each output interval's first step)
        g_buf = np.zeros((nb, n_chunk_out, 10))
        d_buf = np.zeros((nb, n_chunk_out if profile_mode else 0, 4, 2, 8))
        _integrate_chunk(X, G_prev, k_done == 0, mats.prop, R, fin, mats.maps, mats.law, scheme,
                         ChunkOutputs(buf, g_buf, d_buf))
        out_X[:, o0:o0 + n_chunk_out] = buf
        out_G[:, o0 - 1:o0 - 1 + n_chunk_out] = g_buf
        if profile_mode:
            out_D[:, o0 - 1:o0 - 1 + n_chunk_out] = d_buf
        out_W[o0:o0 + n_chunk_out] = W[substeps::substeps][:n_chunk_out]
        out_rail[o0:o0 + n_chunk_out] = rail[substeps::substeps][:n_chunk_out]
        bad = ~np.isfinite(X).all(axis=1) | (np.abs(X[:, iy]).max(axis=1) > 0.2) | \
            (np.abs(X[:, :N_DOF]).max(axis=1) > 2.0)
        if bad.any():
            b = int(np.argmax(bad))
            raise RuntimeError(
                f"{names[b]}: the solution diverged or became non-finite near s = "
                f"{s_start + v * h * k1:.1f} m (speed {grid.speed_kmh} km/h, faults "
                f"{dict(fractions[b])})")
        k_done = k1
    # the last sample's forces: the only ones no step evaluates
    for b, m in enumerate(models):
        g, det = nonlinear_forces(m, out_X[b, -1:], out_W[-1:], mats.law, return_details=True)
        out_G[b, -1] = g[0]
        if profile_mode:
            out_D[b, -1] = det[0]
    return out_X, out_G, out_D, out_W, out_rail


def simulate_batch(
    model: CoachModel,
    layout: Any,
    irregularities: Any,
    speed_kmh: float,
    faults_list: Sequence[Any],
    *,
    fs_hz: float = 200.0,
    s_start_m: float = 0.0,
    s_end_m: float | None = None,
    sensor_noise: float | None = None,
    rng: np.random.Generator | int | None = None,
    substeps: int = 8,
    integrator: str = "etd2",
    payload_kg: float = 0.0,
    run_names: Sequence[str] | None = None,
    keep_states: bool = False,
) -> list[RunResult]:
    """Simulate several fault configurations on one track, speed and irregularity realisation.

    Parameters
    ----------
    model : CoachModel
        The coach (its own faults are replaced by each entry of the list).
    layout : TrackLayout-like
        Vectorised ``curvature(s)`` [1/m], ``cant(s)`` [m], ``length_m``; optional ``heading``.
    irregularities : object with ``evaluate(s) -> dict`` or None
        Keys ``z_left``, ``z_right``, ``y_left``, ``y_right`` [m] and ``*_d1``, ``*_d2``;
        an optional ``wavelength_min_m`` [m] sets the input grid (:class:`InputProfile`).
        None: ideal (smooth) track.
    speed_kmh : float
        Constant speed, ``0 < speed_kmh <`` the critical speed of every configuration.
    faults_list : sequence
        One fault vector per run: a :class:`damperml.scenarios.ComponentFaults` (used as it
        is), a mapping of degraded components (component names, or corners for the primary
        vertical dampers), a :class:`~damperml.scenarios.DamperFractions` or 8 fractions of
        c_nom in DAMPERS order, or None.
    fs_hz : float
        Output sampling rate [Hz] (>= 200 recommended; the paper's analyses use 20 Hz bands).
    s_start_m, s_end_m : float
        Carbody-centre distance range [m]; ``s_end_m`` defaults to ``layout.length_m``.
    sensor_noise : float or None
        Standard deviation [m/s^2] of white Gaussian noise added to every channel (None: off).
    rng : numpy Generator, int or None
        Noise source (only used with ``sensor_noise``).
    substeps : int
        Integrator steps per output sample (default 8: 0.625 ms at 200 Hz; worst state and
        channel error below 1 % against a converged solution, see docs/vehicle.md).
    integrator : {"etd2", "etd3", "etd3_pec"}
        Scheme for the nonlinear forces (:data:`INTEGRATORS`): ``etd3`` at 4 substeps and
        ``etd3_pec`` at 5 are more accurate than ``etd2`` at 8, at 0.5x and 0.4x its force
        evaluations (docs/vehicle.md).
    payload_kg : float
        Extra carbody mass [kg] (>= 0; 0 = the benchmark's empty coach). Payload and speed
        variation across runs are the simulate app's (``simulate.payload_variation``,
        ``simulate.speed_sampling``).
    run_names : sequence of str, optional
        Names used in error messages.
    keep_states : bool
        Store the state history (n, 52) in ``RunResult.states``.

    Returns
    -------
    list of RunResult
        In the order of ``faults_list``.

    Raises
    ------
    ValueError
        Unknown component, fraction outside [0, 1.5], speed <= 0 or above the critical speed,
        bad sampling/segment parameters, an input grid too coarse for the irregularities.
    RuntimeError
        Non-finite or diverging states during a run (names the run).
    """
    grid = _check_batch_arguments(layout, speed_kmh, fs_hz, s_start_m, s_end_m, substeps,
                                  payload_kg, sensor_noise, integrator)
    fractions = [ComponentFaults(f) for f in faults_list]
    if not fractions:
        raise ValueError("faults_list is empty")
    names = list(run_names) if run_names is not None else [f"run{i}" for i in range(len(fractions))]
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    # BLAS single-threaded for the whole call: the matrices are small (52 x 52 ... 176 x 416),
    # and multi-threaded BLAS only burns CPU in spin-waits on a loaded machine
    with threadpool_limits(limits=1, user_api="blas"):
        models = _batch_models(model, fractions, payload_kg, names, grid.speed_kmh)
        profile = InputProfile(models[0], layout, irregularities, grid.speed_m_s,
                               grid.s_start_m, grid.s_end_m)
        mats = _stack_matrices(models, grid)
        out_X, out_G, out_D, out_W, out_rail = _integrate_batch(models, mats, profile, grid,
                                                                names, fractions)
        return _batch_results(models, mats, grid, out_X, out_G, out_D, out_W, out_rail,
                              fractions, names,
                              payload_kg, sensor_noise, gen, keep_states)


def _batch_results(models: Sequence[CoachModel], mats: _BatchMatrices, grid: _BatchGrid,
                   out_X: np.ndarray, out_G: np.ndarray, out_D: np.ndarray | None,
                   out_W: np.ndarray, out_rail: np.ndarray,
                   fractions: Sequence[ComponentFaults], names: Sequence[str], payload_kg: float,
                   sensor_noise: float | None, gen: np.random.Generator,
                   keep_states: bool) -> list[RunResult]:
    """Channels, wheel forces and meta of every member (noise drawn in member order)."""
    t_out = np.arange(grid.n_out) / grid.fs_hz
    s_out = grid.s_start_m + grid.speed_m_s * t_out
    results = []
    for b, m in enumerate(models):
        res = _postprocess(m, mats.discs[b].lin, out_X[b], out_G[b],
                           None if out_D is None else out_D[b], out_W, out_rail, mats.Qx_list[b],
                           mats.Qw_list[b], mats.Q0[b], mats.law, t_out, s_out)
        if sensor_noise:
            res.acc = res.acc + gen.normal(0.0, sensor_noise, res.acc.shape)
        res.sensors = m.sensors
        res.meta = {"speed_kmh": grid.speed_kmh, "faults": fractions[b],
                    "damper_fractions": fractions[b].damper_fractions,
                    "fs_hz": grid.fs_hz, "s_start_m": grid.s_start_m,
                    "s_end_m": float(s_out[-1]), "substeps": grid.substeps,
                    "integrator": grid.integrator,
                    "payload_kg": float(payload_kg), "sensor_noise": sensor_noise,
                    "critical_speed_kmh": critical_speed_kmh(m)}
        if keep_states:
            res.states = out_X[b]
        if not np.isfinite(res.acc).all():
            raise RuntimeError(f"{names[b]}: non-finite accelerations")
        results.append(res)
    return results


def _postprocess(m: CoachModel, lin: LinearSystem, X: np.ndarray, g: np.ndarray,
                 pdet: np.ndarray | None, W: np.ndarray,
                 rail: np.ndarray, Qx: np.ndarray, Qw: np.ndarray, Q0: float,
                 law: LinearContactLaw | ProfileContactLaw, t_out: np.ndarray,
                 s_out: np.ndarray) -> RunResult:
    """One member's channels and wheel forces from its output states X, nonlinear forces g
    (n, 10) and, for the profile contact, their per-wheel details pdet (n, 4, 2, 8)."""
    n = X.shape[0]
    iy, ivy, ip, ivp = _index_arrays()
    it, ik = _TRACK_Y_INPUTS, _CURVATURE_INPUTS
    xdot = X @ lin.A.T + W @ lin.B.T + g @ lin.G.T
    qdd = xdot[:, N_DOF:]
    Sq, Sr, Su = sensor_matrices(m)
    acc = qdd @ Sq.T + rail @ Sr.T + W[:, :N_INPUT] @ Su.T
    qqs = Q0 + X @ Qx.T + W @ Qw.T
    if m.profile_contact is None:
        # contact details
        cols = np.stack([X[:, iy] - W[:, it], X[:, ivy], X[:, ip], X[:, ivp]],
                        axis=2).reshape(n, 16)
        det = np.zeros((n, 8, 6))
        vyt = np.ascontiguousarray(W[:, [N_INPUT + j for j in it]])
        _contact_details(np.ascontiguousarray(cols), vyt, vyt, np.ascontiguousarray(W[:, ik]),
                         np.ascontiguousarray(qqs), law, det)
    # dynamic load: wheelset inertia in z, roll and lateral (roll moment r0 m_w y'')
    m_w = m.bodies["ws1"].mass_kg
    i_wx = m.bodies["ws1"].inertia_kgm2[0]
    q_dyn = qqs.copy()
    for i in range(4):
        zdd, rdd = rail[:, 2 * i], rail[:, 2 * i + 1]
        ydd = qdd[:, iy[i]]
        diff = (i_wx * rdd - m.r0 * m_w * ydd) / m.b0
        q_dyn[:, 2 * i] += (m_w * zdd + diff) / 2
        q_dyn[:, 2 * i + 1] += (m_w * zdd - diff) / 2
    if m.profile_contact is not None:
        return RunResult(t_out, s_out, acc, _profile_extra(pdet.reshape(n, 8, 8), q_dyn))
    grav = np.repeat(-m.K_gy * (X[:, iy] - W[:, it]) / 2, 2, axis=1)
    fx, fy, fl = det[:, :, 2], det[:, :, 3], det[:, :, 4]
    extra = {
        "wheel_force_y_N": fy + fl + grav,
        "wheel_force_z_N": q_dyn,
        "creep_force_x_N": fx,
        "creep_force_y_N": fy,
        "creepage_x": det[:, :, 0],
        "creepage_y": det[:, :, 1],
        "flange_force_N": fl,
        "flange_contact": fl != 0.0,
        "wear_number_N": np.abs(fx * det[:, :, 0]) + np.abs(fy * det[:, :, 1]),
    }
    return RunResult(t_out, s_out, acc, extra)


def _profile_extra(det: np.ndarray, q_dyn: np.ndarray) -> dict[str, np.ndarray]:
    """``RunResult.extra`` of the profile contact from the per-wheel details (n, 8, 8):
    the lateral force Y is creep + the normal forces' lateral components of both patches, the
    flange force the flange patch's, in contact while that patch carries load."""
    return {
        "wheel_force_y_N": det[:, :, 1] + det[:, :, 2] + det[:, :, 3],
        "wheel_force_z_N": q_dyn,
        "creep_force_x_N": det[:, :, 0],
        "creep_force_y_N": det[:, :, 1],
        "creepage_x": det[:, :, 4],
        "creepage_y": det[:, :, 5],
        "flange_force_N": det[:, :, 3],
        "flange_contact": det[:, :, 7] > 0.0,
        "wear_number_N": det[:, :, 6],
    }


def nonlinear_forces(m: CoachModel, X: np.ndarray, W: np.ndarray,
                     law: LinearContactLaw | ProfileContactLaw,
                     return_details: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Nonlinear generalised forces g (n, 10) for states X (n, 52) and inputs W (n, 88) under
    the contact law ``law`` (``_contact_law(m, v)``).

    With ``return_details`` (profile contact) also the per-wheel details (n, 4, 2, 8) of
    :func:`damperml.sim.contact.profile_wheelset_contact` (zeros for the linear contact)."""
    Q0, Qx, Qw = m.wheel_load_matrices()
    it, ik = _TRACK_Y_INPUTS, _CURVATURE_INPUTS
    fin = ForceInputs(
        yt=np.ascontiguousarray(W[:, it]),
        vyt=np.ascontiguousarray(W[:, [N_INPUT + j for j in it]]),
        kap=np.ascontiguousarray(W[:, ik]),
        qin=np.ascontiguousarray((Q0 + W @ Qw.T)[None]),
        bsin=np.ascontiguousarray(W[:, :N_INPUT] @ m.bump_rows[:, N_DOF:].T))
    out = np.zeros((X.shape[0], 10))
    det = np.zeros((X.shape[0], 4, 2, 8))
    _nl_rows(law, np.ascontiguousarray(X), fin, _force_maps(m, Qx[None]), out, det)
    if return_details:
        return out, det
    return out


@_kernel()
def _nl_rows(law, X, fin, maps, out, det_out):
    """:func:`_nl_eval` of member 0 at every row k of X, into out[k] and det_out[k]."""
    rows = np.zeros((2, 2, 12))
    normal = np.zeros((2, 4))
    for k in range(X.shape[0]):
        _nl_eval(law, X[k], 0, k, fin, maps, out[k], det_out[k], rows, normal)


def simulate(
    model: CoachModel,
    layout: Any,
    irregularities: Any,
    speed_kmh: float,
    faults: Any = None,
    *,
    fs_hz: float = 200.0,
    s_start_m: float = 0.0,
    s_end_m: float | None = None,
    sensor_noise: float | None = None,
    rng: np.random.Generator | int | None = None,
    **kwargs: Any,
) -> RunResult:
    """Simulate one run; see :func:`simulate_batch` for parameters, returns and errors.

    Examples
    --------
    >>> from damperml.sim.vehicle import load_vehicle
    >>> from damperml.sim.track import load_track
    >>> r = simulate(load_vehicle(), load_track("zmigrod"), None, 100.0, s_end_m=50.0)
    >>> r.acc.shape[1]
    36
    """
    return simulate_batch(model, layout, irregularities, speed_kmh, [faults],
                          fs_hz=fs_hz, s_start_m=s_start_m, s_end_m=s_end_m,
                          sensor_noise=sensor_noise, rng=rng, **kwargs)[0]


def quasi_static_state(m: CoachModel, lin: LinearSystem, w: np.ndarray,
                       law: LinearContactLaw | ProfileContactLaw) -> np.ndarray:
    """Quasi-static state (52,) under the inputs ``w = [u; u']`` at the start of a run.

    Velocities follow the inputs quasi-statically, ``q' = K^-1 F_u u'`` (the vehicle moving
    with the rails' slow motion: no creep from the rails' lateral velocity), and
    displacements solve the nonlinear balance ``K q + C q' = F_u u + F_ud u' + L_nl g(q, q')``
    by Newton iteration (scipy ``fsolve``) from the linear solution. A run may so start inside
    a curve (in flange contact, on the bump stops) with only a small start transient (the
    inertia forces of the quasi-static motion are not balanced).
    """
    u, ud = w[:N_INPUT], w[N_INPUT:]
    qd = np.linalg.solve(lin.K, lin.F_u @ ud)
    f_ext = lin.F_u @ u + lin.F_ud @ ud - lin.C @ qd
    q_lin = np.linalg.solve(lin.K, f_ext)

    def residual(q):
        x = np.concatenate([q, qd])
        g = nonlinear_forces(m, x[None, :], w[None, :], law)[0]
        return (lin.K @ q - f_ext - lin.L_nl @ g) / 1e4

    q, _info, ier, msg = fsolve(residual, q_lin, full_output=True, xtol=1e-12)
    if ier != 1 and m.profile_contact is not None:
        # the profile contact's tables have kinks (the centred tread's contact jump) and
        # bounded forces beyond them (flange climb), where MINPACK stalls or runs off the
        # table: a damped Newton from the linear solution, steps of at most 1 mm
        def residual_rows(qs):
            xs = np.hstack([qs, np.repeat(qd[None, :], qs.shape[0], axis=0)])
            g = nonlinear_forces(m, xs, np.repeat(w[None, :], qs.shape[0], axis=0), law)
            return (qs @ lin.K.T - f_ext - g @ lin.L_nl.T) / 1e4

        q, ok = _damped_newton(residual_rows, q_lin, max_step_m=1e-3, tol=1e-3)
        if not ok:
            # no steady state near: on the flange root (local conicity 0.3) a wheelset may
            # oscillate under the start's inputs. The run starts in motion instead: the state
            # after 1.5 s under the start's inputs frozen (docs/vehicle.md)
            x = _relax(m, lin, w, law, np.concatenate([q, np.zeros_like(q)]))
            if np.all(np.isfinite(x)):
                return np.concatenate([x[:N_DOF], qd + x[N_DOF:]])
        ier = 1 if ok else ier
    if ier != 1 or not np.all(np.isfinite(q)):
        raise RuntimeError(f"no quasi-static equilibrium at the start of the run: {msg}")
    return np.concatenate([q, qd])


def _relax(m: CoachModel, lin: LinearSystem, w: np.ndarray,
           law: LinearContactLaw | ProfileContactLaw, x0: np.ndarray, seconds: float = 1.5,
           steps_per_s: int = 1600) -> np.ndarray:
    """The state after ``seconds`` of motion under the inputs ``w`` frozen (rates zeroed) from
    ``x0``: the compiled integrator (etd2) on a constant input (dynamic relaxation)."""
    wf = np.array(w, dtype=float)
    wf[N_INPUT:] = 0.0
    n = int(round(seconds * steps_per_s))
    disc = _discrete_system(lin, 1.0 / steps_per_s)
    q0, qx, qw = m.wheel_load_matrices()
    it, ik = _TRACK_Y_INPUTS, _CURVATURE_INPUTS
    X = np.ascontiguousarray(x0[None, :], dtype=float)
    R = np.ascontiguousarray(np.broadcast_to((disc.Bd0 + disc.Bd1) @ wf, (1, n, N_STATE)))
    rows = lambda v: np.ascontiguousarray(np.broadcast_to(v, (n + 1, len(v))))
    fin = ForceInputs(yt=rows(wf[it]), vyt=rows(np.zeros(4)), kap=rows(wf[ik]),
                      qin=np.ascontiguousarray(rows(q0 + qw @ wf)[None]),
                      bsin=rows(wf[:N_INPUT] @ m.bump_rows[:, N_DOF:].T))
    details = 1 if isinstance(law, ProfileContactLaw) else 0
    out = ChunkOutputs(np.zeros((1, 1, N_STATE)), np.zeros((1, 1, 10)),
                       np.zeros((1, details, 4, 2, 8)))
    _integrate_chunk(X, np.zeros((1, 10)), True, _kernel_propagators([disc]), R, fin,
                     _force_maps(m, qx[None]), law, _scheme("etd2", n), out)
    return X[0]


def _damped_newton(residual_rows: Any, q0: np.ndarray, max_step_m: float = 1e-3,
                   tol: float = 1e-2, max_iter: int = 100) -> tuple[np.ndarray, bool]:
    """Newton on ``residual_rows`` (rows of q -> rows of residuals) with a finite-difference
    Jacobian, steps scaled to at most ``max_step_m`` in any coordinate and halved until the
    residual norm falls. On the tables' kinks it ends circling the root within some 10 N (the
    residuals are in 1e4 N): returns the best iterate and whether its ``max |r| < tol``."""
    q = np.array(q0, dtype=float)
    r = residual_rows(q[None, :])[0]
    best, best_r = q, np.abs(r).max()
    since_best = 0
    for _ in range(max_iter):
        if not np.all(np.isfinite(r)) or best_r < 1e-8 or since_best >= 8:
            break  # converged, or stalled for 8 iterations (a kink: see quasi_static_state)
        since_best += 1
        eps = 1e-8 * np.maximum(1.0, np.abs(q))
        jac = (residual_rows(q[None, :] + np.diag(eps)) - r[None, :]).T / eps[None, :]
        dq = -np.linalg.lstsq(jac, r, rcond=None)[0]
        t = min(1.0, max_step_m / max(np.abs(dq).max(), 1e-300))
        norm = np.linalg.norm(r)
        while True:
            q_new = q + t * dq
            r_new = residual_rows(q_new[None, :])[0]
            if np.linalg.norm(r_new) < norm or t < 1e-6:
                break
            t *= 0.5
        q, r = q_new, r_new
        if np.abs(r).max() < 0.99 * best_r:
            since_best = 0
        if np.abs(r).max() < best_r:
            best, best_r = q, np.abs(r).max()
    return best, bool(best_r < tol)


# -- reference solver ----------------------------------------------------------------------


def reference_solve_ivp(model: CoachModel, layout: Any, irregularities: Any, speed_kmh: float,
                        faults: Any = None, *, fs_hz: float = 200.0,
                        s_start_m: float = 0.0, s_end_m: float | None = None,
                        method: str = "Radau", rtol: float = 1e-8, atol: float = 1e-10,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Solve the same equations with ``scipy.integrate.solve_ivp`` (reference for the tests).

    The right-hand side ``A x + B w(t) + G g(x, t)`` uses the same model, inputs
    (:class:`InputProfile`) and contact law as :func:`simulate`, the initial state the same
    quasi-static solution.

    Returns
    -------
    t : ndarray (n,)
        Output times [s] (same grid as :func:`simulate`).
    X : ndarray (n, 52)
        States.
    """
    v_kmh = _validate_speed(speed_kmh)
    m = CoachModel(model.params, faults)
    v = v_kmh / 3.6
    s_end = float(layout.length_m) if s_end_m is None else float(s_end_m)
    n_out = math.floor((s_end - s_start_m) / v * fs_hz + 1e-9) + 1
    t_eval = np.arange(n_out) / fs_hz
    profile = InputProfile(m, layout, irregularities, v, s_start_m, s_end)
    lin = m.linearised(v_kmh)
    law = _contact_law(m, v)
    w0 = profile(np.array([s_start_m]))[0]
    x0 = quasi_static_state(m, lin, w0[0], law)

    def rhs(t, x):
        w = profile(np.array([s_start_m + v * t]))[0]
        g = nonlinear_forces(m, x[None, :], w, law)[0]
        return lin.A @ x + lin.B @ w[0] + lin.G @ g

    with threadpool_limits(limits=1, user_api="blas"):  # same conditions as simulate()
        sol = solve_ivp(rhs, (0.0, t_eval[-1]), x0, method=method, t_eval=t_eval, rtol=rtol,
                        atol=atol)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return sol.t, sol.y.T
