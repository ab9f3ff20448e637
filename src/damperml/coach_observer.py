"""Model-based damper fault detection on the coach: a bank of Kalman filters (multiple models).

The damper study's literature review (section 2 of Melnik et al.) names Kalman filters, and the
multiple-model approach of Tsunashima et al. [9], as the main model-based alternative to its
neural networks. This module implements that approach on the same simulated runs as the
classifiers (``docs/coach_observer.md`` justifies each choice):

* **Model**: the linearised coach of :mod:`damperml.vehicle` cut at the primary suspension:
  the carbody and the two bogie frames (6 DOF each, linear suspension, the eight faulted
  primary vertical dampers included) with the wheelsets as inputs. The wheel-rail contact, the
  coach's main nonlinearity, then lies outside the model: what the filter needs of the
  wheelsets is their motion, which the axlebox accelerometers measure. The vertical-plane
  reduction (bounce, pitch, roll only) is available (``dofs=VERTICAL_DOFS``) but biased: it
  drops the roll-lateral coupling of the bogie frames (``docs/coach_observer.md``).
* **Unknown inputs**: the detector never sees the irregularities. Each rail's vertical profile
  is shaped noise whose spatial PSD is the German spectrum (formula 12) times a Butterworth
  low-pass at the shortest wavelength, converted to time at the run's speed
  (:func:`rail_shaping_filter`); each wheelset's lateral displacement is the same with the
  alignment level ``A_a``, plus a random-walk bias for the curves' non-compensated
  acceleration on the axlebox lateral channels.
* **Measurements**: only accelerations: the 18 vertical channels and the 8 axlebox lateral
  channels of :data:`damperml.channels.CHANNELS` (:data:`MODEL_CHANNELS`); the detector knows
  the speed, the nominal vehicle and the track class (spectrum parameters).
* **Bank**: one steady-state discrete Kalman filter per fault hypothesis (the scenarios' damper
  fraction vectors, :mod:`damperml.scenarios`); each filter's innovations give a Gaussian
  log-likelihood of the record, and the hypothesis with the highest one wins
  (:class:`KalmanFilterBank`). Its condition category (Tab. 6) is the assessment. Three
  refinements keep the linear model honest on the nonlinear simulator: the curve's
  quasi-static operating point (bump stops, :func:`quasi_static_bump_stops`), a model-error
  level estimated per record by maximum likelihood, and a robust (trimmed) combination of the
  log-likelihoods of 100 m windows, so that local events cannot outvote a section.

Building blocks from :mod:`damperml.observer` are reused (:class:`~damperml.observer.StateSpace`
for every linear model); the filter itself is :class:`KalmanFilter` (steady-state gain from the
discrete algebraic Riccati equation, Van Loan discretisation of the process noise).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.linalg
import scipy.stats

from damperml.channels import CHANNELS, WHEELS
from damperml.observer import StateSpace
from damperml.scenarios import CATEGORY_LABELS, DAMPERS, Scenario
from damperml.track import GermanSpectrum

try:  # the innovation recursion is the hot loop: compiled when numba is there
    from numba import njit
except ImportError:  # pragma: no cover
    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

log = logging.getLogger(__name__)

__all__ = [
    "BODY_MODEL_DOFS",
    "MODEL_CHANNELS",
    "VERTICAL_CHANNELS",
    "VERTICAL_DOFS",
    "VERTICAL_MOTIONS",
    "Assessment",
    "CoachFilterModel",
    "FaultHypothesis",
    "KalmanFilter",
    "KalmanFilterBank",
    "assess_record",
    "assess_records",
    "bank_from_config",
    "coach_filter_model",
    "hypotheses_from_scenarios",
    "quasi_static_bump_stops",
    "rail_input_psd",
    "rail_shaping_filter",
    "simulate_linear",
]

VERTICAL_MOTIONS: tuple[str, ...] = ("x", "z", "roll", "pitch")
"""Motions of each rigid body (carbody, bogie frames) kept in the vertical model."""

VERTICAL_DOFS: tuple[str, ...] = tuple(
    f"{b}_{d}" for b in ("carbody", "bogie1", "bogie2") for d in VERTICAL_MOTIONS)
"""The 12 degrees of freedom of the vertical model (names of :data:`damperml.vehicle.DOF_NAMES`).

Longitudinal ``x`` stays in so that the longitudinal elements (traction rods, primary
longitudinal springs) couple pitch as in the full model instead of adding a spurious pitch
stiffness."""

BODY_MODEL_DOFS: tuple[str, ...] = tuple(
    f"{b}_{d}" for b in ("carbody", "bogie1", "bogie2")
    for d in ("x", "y", "z", "roll", "pitch", "yaw"))
"""The 18 degrees of freedom of the default model: carbody and bogie frames, 6 each."""

VERTICAL_CHANNELS: tuple[str, ...] = tuple(c for c in CHANNELS if c.endswith("_z"))
"""The 18 vertical acceleration channels (8 axlebox, 8 frame, 2 carbody)."""

MODEL_CHANNELS: tuple[str, ...] = VERTICAL_CHANNELS + tuple(
    c for c in CHANNELS if c.startswith("axlebox") and c.endswith("_y"))
"""The 26 channels the default detector reads: the vertical ones and the axlebox lateral ones
(the wheelsets' lateral motion, an input of the body model)."""


# --------------------------------------------------------------------------------------------
# Unknown inputs: the rails as shaped noise
# --------------------------------------------------------------------------------------------


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def rail_shaping_filter(spectrum: GermanSpectrum, speed_m_s: float,
                        wavelength_min_m: float = 5.0, lowpass_order: int = 2) -> StateSpace:
    """One rail's vertical profile as the output of a filter driven by unit white noise.

    The German vertical spectrum (formula 12 of the damper study) is rational in the
    wavenumber ``Omega``: ``S(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)
    (Omega^2 + Omega_c^2))``. At speed ``V`` the profile under a wheel is a time signal with
    ``omega = V Omega`` and one-sided PSD ``S_t(omega) = S(omega / V) / V`` per rad/s, which a
    filter ``H(s) = g / ((s + V Omega_r) (s + V Omega_c))`` reproduces from white noise of unit
    intensity when ``|H(j omega)|^2 / pi = S_t(omega)``, i.e. ``g = Omega_c sqrt(pi A_v V^3)``.
    The synthesised irregularities hold no wavelength shorter than ``wavelength_min_m``
    (section 5: 5 m); a Butterworth low-pass of order ``lowpass_order`` at
    ``omega_b = 2 pi V / wavelength_min_m`` models that cut, and makes the rail acceleration a
    state output (relative degree >= 3), so the axlebox measurement has no direct noise term.

    Parameters
    ----------
    spectrum : GermanSpectrum
        The assumed track class (its ``a_vertical``, ``omega_c``, ``omega_r``).
    speed_m_s : float
        Vehicle speed [m/s], > 0.
    wavelength_min_m : float, optional
        Shortest wavelength of the irregularities [m]; ``inf`` for no low-pass.
    lowpass_order : int, optional
        Order of the low-pass (>= 1; 0 only with an infinite ``wavelength_min_m``).

    Returns
    -------
    StateSpace
        Companion form, states ``z, z', z'', ...`` (``2 + lowpass_order``), one input ``w``
        (unit intensity: ``E[w(t) w(t')] = delta(t - t')``), outputs ``(z, z', z'')``: the
        rail's height [m], vertical velocity [m/s] and acceleration [m/s^2].

    Raises
    ------
    ValueError
        Non-positive speed or wavelength, or a bad order.

    Examples
    --------
    >>> f = rail_shaping_filter(GermanSpectrum.high(), 100 / 3.6)
    >>> f.n_states, f.output_names
    (4, ('z', 'dz', 'ddz'))
    """
    v = _check_positive("speed_m_s", speed_m_s)
    lam = float(wavelength_min_m)
    if not (lam > 0):
        raise ValueError(f"wavelength_min_m must be > 0, got {wavelength_min_m!r}")
    order = int(lowpass_order)
    if order != lowpass_order or order < 0 or (order == 0 and np.isfinite(lam)):
        raise ValueError(f"lowpass_order must be an integer >= 1 (0 only without a low-pass), "
                         f"got {lowpass_order!r}")
    if not np.isfinite(lam):
        order = 0
    gain = spectrum.omega_c * math.sqrt(math.pi * spectrum.a_vertical * v**3)
    den = np.polymul([1.0, v * spectrum.omega_r], [1.0, v * spectrum.omega_c])
    if order:
        wb = 2.0 * math.pi * v / lam
        # Butterworth poles on the left half circle of radius wb
        k = np.arange(order)
        poles_ = wb * np.exp(1j * np.pi * (2 * k + order + 1) / (2 * order))
        den = np.polymul(den, np.real(np.poly(poles_)))
        gain *= wb**order
    n = den.size - 1
    # companion form in the physical derivatives (z, z', z'', ...): the gain sits on the
    # input, so the states are of the profile's own scale (well-conditioned Riccati equation)
    a = np.zeros((n, n))
    a[:-1, 1:] = np.eye(n - 1)
    a[-1, :] = -den[::-1][:-1] / den[0]
    b = np.zeros((n, 1))
    b[-1, 0] = gain / den[0]
    c = np.zeros((3, n))
    c[0, 0] = 1.0
    c[1, 1] = 1.0
    if n > 2:
        c[2, 2] = 1.0
    else:  # no low-pass: z'' = (row of A) x + direct noise (the direct term is dropped)
        c[2] = a[-1]
    return StateSpace(a, b, c, state_names=["z", "dz", "ddz", "dddz", "ddddz"][:n] if n <= 5
                      else [f"d{i}z" for i in range(n)],
                      input_names=["w"], output_names=["z", "dz", "ddz"])


def rail_input_psd(shaping: StateSpace, omega_rad_s: Sequence[float], output: int = 0,
                   ) -> np.ndarray:
    """One-sided PSD per rad/s of a shaping filter's output: ``|H(j omega)|^2 / pi``.

    Parameters
    ----------
    shaping : StateSpace
        E.g. :func:`rail_shaping_filter`.
    omega_rad_s : sequence of float
        Angular frequencies [rad/s].
    output : int
        0: height, 1: velocity, 2: acceleration.

    Returns
    -------
    ndarray, shape (len(omega),)
    """
    from damperml.observer import frequency_response

    w = np.asarray(omega_rad_s, dtype=float)
    h = frequency_response(shaping, 1j * w)[:, output, 0]
    return np.abs(h) ** 2 / np.pi


# --------------------------------------------------------------------------------------------
# The vertical coach model with the rails as states
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CoachFilterModel:
    """The continuous-time model a filter of the bank runs on.

    ``x' = A x + B w``, ``y = C x + v`` with ``E[w w'] = Q delta`` and ``E[v v'] = R``.

    Attributes
    ----------
    system : StateSpace
        A (n, n), B (n, m) noise input, C (p, n); names of states, noise inputs and channels.
    Q : ndarray, shape (m, m)
        Intensity of the continuous white process noise (rails: unit; model error: given).
    R : ndarray, shape (p, p)
        Covariance of the sampled measurement noise [(m/s^2)^2].
    channels : tuple of str
        The measured channels (names of :data:`damperml.channels.CHANNELS`), rows of C.
    damper_fractions : ndarray, shape (8,)
        The hypothesis this model stands for (fractions of c_nom, :data:`DAMPERS` order).
    speed_kmh : float
    """

    system: StateSpace
    Q: np.ndarray
    R: np.ndarray
    channels: tuple[str, ...]
    damper_fractions: np.ndarray
    speed_kmh: float

    @property
    def channel_index(self) -> np.ndarray:
        """Columns of the 36-channel acceleration array that feed the filter."""
        return np.array([CHANNELS.index(c) for c in self.channels])


def _bump_tangent(coach, d: np.ndarray) -> np.ndarray:
    """Tangent stiffness [N/m] of the bump-stop force law at deflections d [m]."""
    t, f = coach.bump_table_m, coach.bump_table_N
    a = np.abs(np.asarray(d, dtype=float))
    slopes = np.diff(f) / np.diff(t)
    k = np.searchsorted(t, a, side="right") - 1
    return np.where(a <= t[0], 0.0, slopes[np.clip(k, 0, slopes.size - 1)])


def quasi_static_bump_stops(coach, dofs: Sequence[str], lateral_acc_ms2: float,
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Bump-stop deflections and tangent stiffnesses in a steady curve.

    Solves the bodies' static lateral balance ``K q + sum_j J_j' f(J_j q) = F`` by Newton
    iteration, with ``F`` the centrifugal load ``-m a_nc`` on each body's lateral DOF
    (:meth:`damperml.vehicle.CoachModel.linearised`'s ``*_anc`` input), the wheelsets held
    on the track centreline, ``J_j`` the bump stop's deflection row and ``f`` its force
    table.

    Parameters
    ----------
    coach : damperml.vehicle.CoachModel
    dofs : sequence of str
        Body DOFs of the model (the balance is solved in them).
    lateral_acc_ms2 : float
        Non-compensated lateral acceleration [m/s^2], the same at every body.

    Returns
    -------
    deflection_m : ndarray, shape (2,)
        Lateral carbody-to-bogie deflection at each bump stop [m].
    stiffness_N_m : ndarray, shape (2,)
        Tangent stiffness of each bump stop there [N/m] (0 inside the gap).
    """
    from damperml.vehicle import DOF_NAMES, INPUT_NAMES

    lin = coach.linearised(100.0)  # the suspension part of K does not depend on the speed
    idx = [DOF_NAMES.index(d) for d in dofs]
    K = lin.K[np.ix_(idx, idx)]
    F = np.zeros(len(idx))
    for b in ("carbody", "bogie1", "bogie2"):
        col = INPUT_NAMES.index(f"{b}_anc")
        F += lin.F_u[idx, col] * float(lateral_acc_ms2)
    jb = coach.bump_rows[:, idx]
    q = np.linalg.solve(K, F)
    for _ in range(50):
        d = jb @ q
        kt = _bump_tangent(coach, d)
        resid = K @ q + jb.T @ coach.bump_stop_force(d) - F
        step = np.linalg.solve(K + (jb.T * kt) @ jb, resid)
        q = q - step
        if np.abs(step).max() < 1e-10:
            break
    d = jb @ q
    return d, _bump_tangent(coach, d)


def coach_filter_model(coach, speed_kmh: float, damper_fractions: Any = None, *,
                       spectrum: GermanSpectrum | None = None, dofs: Sequence[str] = BODY_MODEL_DOFS,
                       channels: Sequence[str] = MODEL_CHANNELS, wavelength_min_m: float = 5.0,
                       lowpass_order: int = 2, model_error_acc: float = 0.001,
                       model_error_rot: float = 0.001, sensor_noise_ms2: float = 0.002,
                       lateral_bias_rate: float = 0.01, lateral_acc_ms2: float = 0.0,
                       ) -> CoachFilterModel:
    """Coach model for one fault hypothesis: the bodies on wheelsets that follow shaped noise.

    The mass, damping and stiffness of the chosen body DOFs and the forces of the wheelsets on
    them come from the coach's own assembly (:meth:`damperml.vehicle.CoachModel.linearised`,
    so the same damper scaling as the simulator). The wheelsets are not modelled as bodies
    but as inputs, so the nonlinear wheel-rail contact stays outside the model:

    * vertical: wheelset ``i`` follows its rails, ``z_i = (z_iL + z_iR) / 2``,
      ``roll_i = (z_iL - z_iR) / (2 b0)``, each rail a :func:`rail_shaping_filter` of the
      German vertical spectrum; measured by the axlebox vertical channels;
    * lateral (when ``dofs`` holds a lateral body DOF): wheelset ``i``'s lateral displacement
      is a shaping filter of the alignment spectrum (the wheelset follows the track alignment
      within its clearance); measured by the axlebox lateral channels, which also read the
      non-compensated acceleration of the curves, modelled as a random-walk bias per wheelset;
    * wheelset yaw and all DOFs not in ``dofs`` are held at zero.

    Channels are the simulator's sensor maps (:func:`damperml.simulation.sensor_matrices`).

    Parameters
    ----------
    coach : damperml.vehicle.CoachModel
        The nominal coach (its own damper fractions are replaced by ``damper_fractions``).
    speed_kmh : float
        Speed [km/h], > 0.
    damper_fractions : None, sequence of 8 float or mapping
        The hypothesis (see :func:`damperml.vehicle.validate_damper_fractions`).
    spectrum : GermanSpectrum, optional
        Assumed track spectrum (default :meth:`GermanSpectrum.high`, the study's).
    dofs : sequence of str, optional
        Body degrees of freedom kept (default :data:`BODY_MODEL_DOFS`; :data:`VERTICAL_DOFS`
        for the vertical-plane model); no wheelset DOF.
    channels : sequence of str, optional
        Measured channels (default :data:`MODEL_CHANNELS`); lateral frame and carbody
        channels are not supported (they read the curves' non-compensated acceleration).
    wavelength_min_m, lowpass_order : optional
        See :func:`rail_shaping_filter`.
    model_error_acc : float, optional
        Intensity of white acceleration noise on each translational DOF, as a standard
        deviation per sqrt(Hz) [m/s^2/sqrt(Hz)]: what the linear model leaves out.
    model_error_rot : float, optional
        The same for rotations [rad/s^2/sqrt(Hz)].
    sensor_noise_ms2 : float, optional
        Standard deviation of the measurement noise of every channel [m/s^2].
    lateral_bias_rate : float, optional
        Intensity of the random walk of the axlebox lateral bias [m/s^2/sqrt(s)].
    lateral_acc_ms2 : float, optional
        Quasi-static non-compensated lateral acceleration of the curve [m/s^2] (the carbody's
        lateral accelerometers read it). The model is linearised about the quasi-static
        state it causes: a carbody pushed onto its lateral bump stops (beyond their 25 mm
        gap, e.g. 160 km/h in the R = 900 m curve) adds their tangent stiffness
        (:func:`quasi_static_bump_stops`).

    Returns
    -------
    CoachFilterModel

    Raises
    ------
    ValueError
        Unknown DOF or channel, a wheelset DOF, an unsupported channel, bad noise levels or
        fractions.
    """
    from damperml.simulation import sensor_matrices
    from damperml.vehicle import DOF_NAMES, INPUT_NAMES

    spectrum = GermanSpectrum.high() if spectrum is None else spectrum
    dofs = tuple(dofs)
    channels = tuple(channels)
    for d in dofs:
        if d not in DOF_NAMES:
            raise ValueError(f"dofs: unknown DOF {d!r}; expected names of vehicle.DOF_NAMES")
        if d.startswith("ws"):
            raise ValueError(f"dofs: {d!r} is a wheelset DOF; wheelsets follow the rails")
    for c in channels:
        if c not in CHANNELS:
            raise ValueError(f"channels: unknown channel {c!r}")
        if c.endswith("_y") and not c.startswith("axlebox"):
            raise ValueError(f"channels: {c!r} is not supported (lateral body channels read "
                             "the curves' non-compensated acceleration)")
    for name, value in (("model_error_acc", model_error_acc),
                        ("model_error_rot", model_error_rot),
                        ("lateral_bias_rate", lateral_bias_rate)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be >= 0, got {value!r}")
    _check_positive("sensor_noise_ms2", sensor_noise_ms2)
    lateral = any(d.split("_")[1] in ("y", "yaw") for d in dofs)
    if any(c.endswith("_y") for c in channels) and not lateral:
        raise ValueError("channels: lateral axlebox channels need lateral body DOFs in dofs")
    model = coach.with_damper_fractions(damper_fractions)
    lin = model.linearised(float(speed_kmh))
    v = lin.speed_m_s
    idx = [DOF_NAMES.index(d) for d in dofs]
    nq = len(idx)
    M = lin.M[np.ix_(idx, idx)]
    C = lin.C[np.ix_(idx, idx)]
    K = lin.K[np.ix_(idx, idx)]
    bump_k = np.zeros(len(model.bump_elements))
    if lateral and lateral_acc_ms2:
        _, bump_k = quasi_static_bump_stops(model, dofs, float(lateral_acc_ms2))
        jb = model.bump_rows[:, idx]
        K = K + (jb.T * bump_k) @ jb
    u_cols = [INPUT_NAMES.index(f"ws{i}_{k}") for i in range(1, 5) for k in ("z", "roll")]
    Fu = lin.F_u[np.ix_(idx, u_cols)]
    Fud = lin.F_ud[np.ix_(idx, u_cols)]

    rail = rail_shaping_filter(spectrum, v, wavelength_min_m, lowpass_order)
    nr = rail.n_states
    n_rails = len(WHEELS)
    # wheel rails (1L, 1R, 2L, ...) -> wheelset inputs (ws1_z, ws1_roll, ...)
    T = np.zeros((8, n_rails))
    for i in range(4):
        T[2 * i, 2 * i] = T[2 * i, 2 * i + 1] = 0.5
        T[2 * i + 1, 2 * i] = 1.0 / (2 * model.b0)
        T[2 * i + 1, 2 * i + 1] = -1.0 / (2 * model.b0)
    n_v = n_rails * nr
    Zr = [np.kron(np.eye(n_rails), rail.C[k][None, :]) for k in range(3)]  # (8, n_v) each
    n_l = n_b = 0
    if lateral:
        align = rail_shaping_filter(
            GermanSpectrum(a_vertical=spectrum.a_alignment, omega_c=spectrum.omega_c,
                           omega_r=spectrum.omega_r), v, wavelength_min_m, lowpass_order)
        n_l, n_b = 4 * align.n_states, 4
    n_in = n_v + n_l + n_b  # input states: rails, wheelset lateral, lateral biases
    off_l, off_b = n_v, n_v + n_l

    def input_rows(k: int) -> np.ndarray:
        """Wheelset z/roll (8 rows) and, if lateral, wheelset y (4 rows): derivative k."""
        rows = np.zeros((8 + (4 if lateral else 0), n_in))
        rows[:8, :n_v] = T @ Zr[k]
        if lateral:
            rows[8:, off_l:off_b] = np.kron(np.eye(4), align.C[k][None, :])
        return rows

    ws_y = [DOF_NAMES.index(f"ws{i}_y") for i in range(1, 5)]
    if lateral:  # the wheelsets' lateral motion acts on the bodies through the suspension
        Fu = np.hstack([Fu, -lin.K[np.ix_(idx, ws_y)]])
        Fud = np.hstack([Fud, -lin.C[np.ix_(idx, ws_y)]])
    U0, U1, U2 = (input_rows(k) for k in range(3))

    minv = np.linalg.inv(M)
    n = 2 * nq + n_in
    A = np.zeros((n, n))
    A[:nq, nq:2 * nq] = np.eye(nq)
    A[nq:2 * nq, :nq] = -minv @ K
    A[nq:2 * nq, nq:2 * nq] = -minv @ C
    A[nq:2 * nq, 2 * nq:] = minv @ (Fu @ U0 + Fud @ U1)
    A[2 * nq:2 * nq + n_v, 2 * nq:2 * nq + n_v] = np.kron(np.eye(n_rails), rail.A)
    # noise inputs: one white noise per rail (and per wheelset lateral, per bias), one
    # model-error acceleration per DOF
    n_w_in = n_rails + (8 if lateral else 0)
    B = np.zeros((n, n_w_in + nq))
    B[2 * nq:2 * nq + n_v, :n_rails] = np.kron(np.eye(n_rails), rail.B)
    q_in = [1.0] * n_rails
    if lateral:
        s_l = 2 * nq + off_l
        A[s_l:s_l + n_l, s_l:s_l + n_l] = np.kron(np.eye(4), align.A)
        B[s_l:s_l + n_l, n_rails:n_rails + 4] = np.kron(np.eye(4), align.B)
        B[2 * nq + off_b:2 * nq + off_b + 4, n_rails + 4:n_rails + 8] = np.eye(4)
        q_in += [1.0] * 4 + [float(lateral_bias_rate) ** 2] * 4
    B[nq:2 * nq, n_w_in:] = np.eye(nq)
    rot = np.array([d.split("_")[1] in ("roll", "pitch", "yaw") for d in dofs])
    q_model = np.where(rot, float(model_error_rot), float(model_error_acc)) ** 2
    Q = np.diag(np.concatenate([q_in, q_model]))

    Sq, Sr, _ = sensor_matrices(model)
    rows = [CHANNELS.index(c) for c in channels]
    Sq_k = Sq[np.ix_(rows, idx)]
    Sw = Sr[rows]  # per unit wheelset z/roll acceleration
    if lateral:
        Sw = np.hstack([Sw, Sq[np.ix_(rows, ws_y)]])
    Cm = Sq_k @ A[nq:2 * nq] + Sw @ np.hstack([np.zeros((U2.shape[0], 2 * nq)), U2])
    if lateral:  # axlebox lateral channels: + bias of their wheelset
        for r, c in enumerate(channels):
            if c.endswith("_y"):
                Cm[r, 2 * nq + off_b + int(c.split("_")[1][0]) - 1] += 1.0
    R = np.eye(len(rows)) * float(sensor_noise_ms2) ** 2
    state_names = ([f"{d}" for d in dofs] + [f"d{d}" for d in dofs]
                   + [f"rail_{w}_{s}" for w in WHEELS for s in rail.state_names])
    noise_names = [f"w_rail_{w}" for w in WHEELS]
    if lateral:
        state_names += [f"ws{i}_y_{s}" for i in range(1, 5) for s in align.state_names]
        state_names += [f"ws{i}_y_bias" for i in range(1, 5)]
        noise_names += [f"w_ws{i}_y" for i in range(1, 5)] + [f"w_bias{i}" for i in range(1, 5)]
    noise_names += [f"w_model_{d}" for d in dofs]
    system = StateSpace(A, B, Cm, state_names=state_names, input_names=noise_names,
                        output_names=channels)
    return CoachFilterModel(system, Q, R, channels, model.damper_fractions.copy(),
                            float(speed_kmh))


# --------------------------------------------------------------------------------------------
# Steady-state Kalman filter
# --------------------------------------------------------------------------------------------


def _van_loan(A: np.ndarray, BQB: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``Phi = e^{A dt}``, ``Qd = int_0^dt e^{A s} BQB' e^{A' s} ds``."""
    n = A.shape[0]
    blk = np.zeros((2 * n, 2 * n))
    blk[:n, :n] = -A * dt
    blk[:n, n:] = BQB * dt
    blk[n:, n:] = A.T * dt
    E = scipy.linalg.expm(blk)
    phi = E[n:, n:].T
    qd = phi @ E[:n, n:]
    return phi, 0.5 * (qd + qd.T)


@njit(cache=True)
def _innovation_loop(af, bf, h, y, x0, out):
    """nu_k = y_k - H x_k ; x_{k+1} = Af x_k + Bf y_k (steady-state predictor form)."""
    n = af.shape[0]
    p = h.shape[0]
    x = x0.copy()
    xn = np.zeros(n)
    for k in range(y.shape[0]):
        for i in range(p):
            acc = y[k, i]
            for j in range(n):
                acc -= h[i, j] * x[j]
            out[k, i] = acc
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += af[i, j] * x[j]
            for j in range(p):
                acc += bf[i, j] * y[k, j]
            xn[i] = acc
        for i in range(n):
            x[i] = xn[i]


class KalmanFilter:
    """Steady-state discrete Kalman filter of a sampled continuous model.

    The continuous model ``x' = A x + B w`` (``E[w w'] = Q delta``) is discretised exactly at
    ``dt`` (``Phi = e^{A dt}``, process noise covariance by Van Loan's method); the
    measurements ``y_k = C x(k dt) + v_k`` (``E[v v'] = R``). The a-priori error covariance P
    solves the discrete algebraic Riccati equation; ``S = C P C' + R`` is the innovation
    covariance and ``K = P C' S^-1`` the gain. For a record generated by the model itself the
    innovations ``nu_k = y_k - C x_k|k-1`` are white with covariance S, so
    ``-1/2 sum (nu' S^-1 nu + log det 2 pi S)`` is the exact log-likelihood of the record
    (prediction error decomposition) once the start transient has passed.

    Parameters
    ----------
    system : StateSpace
        A, B (noise input) and C.
    Q : array_like, shape (m, m)
        Continuous process noise intensity.
    R : array_like, shape (p, p)
        Measurement noise covariance, positive definite.
    dt_s : float
        Sampling interval [s].

    Attributes
    ----------
    Phi, Qd, P, S, gain : ndarray
    """

    def __init__(self, system: StateSpace, Q: np.ndarray, R: np.ndarray, dt_s: float) -> None:
        self.system = system
        self.dt_s = _check_positive("dt_s", dt_s)
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        R = np.atleast_2d(np.asarray(R, dtype=float))
        if Q.shape != (system.n_inputs, system.n_inputs):
            raise ValueError(f"Q must have shape {(system.n_inputs,) * 2}, got {Q.shape}")
        if R.shape != (system.n_outputs, system.n_outputs):
            raise ValueError(f"R must have shape {(system.n_outputs,) * 2}, got {R.shape}")
        if np.any(np.linalg.eigvalsh(0.5 * (R + R.T)) <= 0):
            raise ValueError("R must be positive definite")
        A, B, H = system.A, system.B, system.C
        self.Phi, self.Qd = _van_loan(A, B @ Q @ B.T, self.dt_s)
        self.H = H
        self.R = R
        P = scipy.linalg.solve_discrete_are(self.Phi.T, H.T, self.Qd, R)
        P = 0.5 * (P + P.T)
        self.P = P
        S = H @ P @ H.T + R
        self.S = 0.5 * (S + S.T)
        self.gain = P @ H.T @ np.linalg.inv(self.S)
        self._chol = np.linalg.cholesky(self.S)
        self.logdet_S = 2.0 * float(np.sum(np.log(np.diag(self._chol))))
        # predictor form: x_{k+1|k} = Phi (I - K H) x_{k|k-1} + Phi K y_k
        self.Af = self.Phi @ (np.eye(A.shape[0]) - self.gain @ H)
        self.Bf = self.Phi @ self.gain

    @property
    def n_outputs(self) -> int:
        """Number of measured channels p."""
        return self.H.shape[0]

    def innovations(self, y: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Innovations ``nu_k = y_k - C x_k|k-1`` of a record, shape (T, p).

        Parameters
        ----------
        y : ndarray, shape (T, p)
            Measurements (columns in the order of the model's channels).
        x0 : ndarray, shape (n,), optional
            Initial prediction (zeros: start from rest; the transient decays with the
            filter's poles, eigenvalues of ``Af``).
        """
        y = np.ascontiguousarray(np.asarray(y, dtype=float))
        if y.ndim != 2 or y.shape[1] != self.n_outputs:
            raise ValueError(f"y must have shape (T, {self.n_outputs}), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise ValueError("y holds non-finite values")
        n = self.Af.shape[0]
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
        out = np.zeros_like(y)
        _innovation_loop(np.ascontiguousarray(self.Af), np.ascontiguousarray(self.Bf),
                         np.ascontiguousarray(self.H), y, np.ascontiguousarray(x0), out)
        return out

    def normalised_innovations(self, nu: np.ndarray) -> np.ndarray:
        """Whitened innovations ``L^-1 nu_k`` (``S = L L'``), shape (T, p): i.i.d. N(0, I)
        when the model is right."""
        return scipy.linalg.solve_triangular(self._chol, np.asarray(nu, dtype=float).T,
                                             lower=True).T

    def log_likelihood_terms(self, nu: np.ndarray) -> np.ndarray:
        """Per-sample Gaussian log-likelihood ``-1/2 (nu' S^-1 nu + log det S + p log 2 pi)``,
        shape (T,)."""
        e = self.normalised_innovations(nu)
        return -0.5 * (np.sum(e * e, axis=1) + self.logdet_S + self.n_outputs * math.log(2 * math.pi))


# --------------------------------------------------------------------------------------------
# The bank of filters, one per fault hypothesis
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FaultHypothesis:
    """A fault hypothesis of the bank: eight damper fractions and its condition category.

    Parameters
    ----------
    name : str
    damper_fractions : tuple of 8 float
        Fractions of c_nom in :data:`DAMPERS` order.
    category : int
        Condition category of Tab. 6 it is assessed as.
    """

    name: str
    damper_fractions: tuple[float, ...]
    category: int

    def __post_init__(self) -> None:
        fr = tuple(float(f) for f in self.damper_fractions)
        if len(fr) != len(DAMPERS):
            raise ValueError(f"hypothesis {self.name!r}: damper_fractions needs {len(DAMPERS)} "
                             f"values, got {len(fr)}")
        if int(self.category) not in CATEGORY_LABELS:
            raise ValueError(f"hypothesis {self.name!r}: unknown category {self.category!r}")
        object.__setattr__(self, "damper_fractions", fr)
        object.__setattr__(self, "category", int(self.category))


def hypotheses_from_scenarios(scenarios: Mapping[str, Scenario] | Iterable[Scenario],
                              ) -> list[FaultHypothesis]:
    """One hypothesis per scenario (its fault vector and Tab. 6 category)."""
    items = scenarios.values() if isinstance(scenarios, Mapping) else scenarios
    return [FaultHypothesis(s.name, s.fractions(), s.category) for s in items]


@dataclass
class Assessment:
    """The bank's verdict on one record.

    Attributes
    ----------
    hypothesis : str
        Name of the most likely hypothesis.
    category : int
        Its condition category (Tab. 6).
    log_likelihood : dict of str to float
        Innovation log-likelihood of the record under each hypothesis (the sum over its
        windows, or their median times their number, see :class:`KalmanFilterBank`).
    nis : dict of str to float
        Mean normalised innovation squared per channel, ``mean(nu' S^-1 nu) / p`` (1 when the
        hypothesis' model is exactly right).
    n_samples : int
        Samples scored.
    """

    hypothesis: str
    category: int
    log_likelihood: dict[str, float]
    nis: dict[str, float]
    n_samples: int
    extra: dict[str, Any] = field(default_factory=dict)

    def posterior(self) -> dict[str, float]:
        """Posterior probability of each hypothesis under equal priors (softmax of the
        log-likelihoods; nearly one-hot on long records)."""
        names = list(self.log_likelihood)
        ll = np.array([self.log_likelihood[k] for k in names])
        p = np.exp(ll - ll.max())
        return dict(zip(names, (p / p.sum()).tolist()))

    def category_proba(self, categories: Mapping[str, int], n_categories: int | None = None,
                       ) -> np.ndarray:
        """Posterior probability of each condition category, shape (n_categories,)."""
        n = len(CATEGORY_LABELS) if n_categories is None else int(n_categories)
        out = np.zeros(n)
        for name, p in self.posterior().items():
            out[categories[name]] += p
        return out


class KalmanFilterBank:
    """Multiple-model detector: one Kalman filter per fault hypothesis on the vertical coach.

    Parameters
    ----------
    coach : damperml.vehicle.CoachModel
        The nominal vehicle.
    hypotheses : sequence of FaultHypothesis
    model_options : mapping, optional
        Keyword arguments of :func:`coach_filter_model` (spectrum, noise levels, DOFs, ...).
    burn_in_s : float, optional
        Time at the start of a record left out of the likelihood (filter start transient) [s].
    decision : {"log_likelihood", "nis"}
        Highest log-likelihood, or smallest mean normalised innovation squared.
    noise_scales : sequence of float, optional
        Candidate factors on the model-error intensities (``model_error_acc``,
        ``model_error_rot``). How much the linear model misses grows with speed (the
        contact's nonlinearity), so the factor is a nuisance parameter estimated per record by
        maximum likelihood under the reference hypothesis before the bank runs at it (with
        the median of the window likelihoods unless ``aggregate="sum"``: local events the
        model cannot explain would inflate the estimate).
    reference : str, optional
        Hypothesis used to estimate the noise factor (default: the first one, normally the
        nominal vehicle Sc1).
    curving : bool, optional
        Linearise about the record's quasi-static curving state: the non-compensated lateral
        acceleration is read from the carbody's lateral accelerometers (median over the
        scored samples, rounded to ``curving_step_ms2``) and passed to
        :func:`coach_filter_model` as ``lateral_acc_ms2`` (bump stops).
    curving_step_ms2 : float, optional
        Rounding of that estimate [m/s^2] (filters are cached per value).
    window_m : float or None, optional
        Length of the windows the scored samples are split into [m] (None: one window).
    aggregate : {"trimmed", "median", "sum"}, optional
        How window log-likelihoods combine into a record's: ``sum`` is the exact likelihood
        of the record; ``trimmed`` (the mean after dropping the ``trim`` share of lowest and
        highest windows, times the number of windows) and ``median`` are robust to local
        events the linear model cannot explain (a flange contact, a bump-stop impact, a
        switch), which otherwise outvote the rest of the section.
    trim : float, optional
        Share of windows cut at each end by ``trimmed``, in [0, 0.5).

    Examples
    --------
    ``bank.assess(acc, speed_kmh=100, fs_hz=200)`` with ``acc`` (T, 36) in CHANNELS order.
    """

    DECISIONS = ("log_likelihood", "nis")
    AGGREGATES = ("trimmed", "median", "sum")

    def __init__(self, coach, hypotheses: Sequence[FaultHypothesis],
                 model_options: Mapping[str, Any] | None = None, burn_in_s: float = 3.0,
                 decision: str = "log_likelihood", noise_scales: Sequence[float] = (1.0,),
                 reference: str | None = None, curving: bool = True,
                 curving_step_ms2: float = 0.05, window_m: float | None = 100.0,
                 aggregate: str = "trimmed", trim: float = 0.2) -> None:
        hypotheses = list(hypotheses)
        if not hypotheses:
            raise ValueError("hypotheses is empty")
        names = [h.name for h in hypotheses]
        if len(set(names)) != len(names):
            raise ValueError(f"hypothesis names must be unique, got {names}")
        if decision not in self.DECISIONS:
            raise ValueError(f"decision must be one of {self.DECISIONS}, got {decision!r}")
        if not (np.isfinite(burn_in_s) and burn_in_s >= 0):
            raise ValueError(f"burn_in_s must be >= 0, got {burn_in_s!r}")
        scales = tuple(float(f) for f in noise_scales)
        if not scales or any(not (np.isfinite(f) and f > 0) for f in scales):
            raise ValueError(f"noise_scales must be positive numbers, got {noise_scales!r}")
        if reference is not None and reference not in names:
            raise ValueError(f"reference {reference!r} is not a hypothesis ({names})")
        self.noise_scales = scales
        if aggregate not in self.AGGREGATES:
            raise ValueError(f"aggregate must be one of {self.AGGREGATES}, got {aggregate!r}")
        if not 0 <= trim < 0.5:
            raise ValueError(f"trim must be in [0, 0.5), got {trim!r}")
        self.trim = float(trim)
        if window_m is not None:
            _check_positive("window_m", window_m)
        self.window_m = None if window_m is None else float(window_m)
        self.aggregate = aggregate
        self.curving = bool(curving)
        self.curving_step_ms2 = _check_positive("curving_step_ms2", curving_step_ms2)
        self.reference = names[0] if reference is None else str(reference)
        self.coach = coach
        self.hypotheses = hypotheses
        self.model_options = dict(model_options or {})
        self.burn_in_s = float(burn_in_s)
        self.decision = decision
        self._filters: dict[tuple, KalmanFilter] = {}
        self._models: dict[tuple, CoachFilterModel] = {}

    @property
    def categories(self) -> dict[str, int]:
        """Hypothesis name -> condition category."""
        return {h.name: h.category for h in self.hypotheses}

    def filter(self, hypothesis: FaultHypothesis, speed_kmh: float, fs_hz: float,
               noise_scale: float = 1.0, lateral_acc_ms2: float = 0.0) -> KalmanFilter:
        """The (cached) filter of one hypothesis at one speed, sampling rate, noise factor and
        curving acceleration."""
        key = (hypothesis.damper_fractions, round(float(speed_kmh), 6), round(float(fs_hz), 6),
               float(noise_scale), round(float(lateral_acc_ms2), 6))
        if key not in self._filters:
            opts = dict(self.model_options)
            opts["lateral_acc_ms2"] = float(lateral_acc_ms2)
            for name, default in (("model_error_acc", 0.001), ("model_error_rot", 0.001)):
                opts[name] = float(opts.get(name, default)) * float(noise_scale)
            model = coach_filter_model(self.coach, speed_kmh, hypothesis.damper_fractions,
                                       **opts)
            self._models[key] = model
            self._filters[key] = KalmanFilter(model.system, model.Q, model.R, 1.0 / fs_hz)
        return self._filters[key]

    def channel_index(self, speed_kmh: float = 100.0, fs_hz: float = 200.0) -> np.ndarray:
        """Columns of the 36-channel array the filters read."""
        self.filter(self.hypotheses[0], speed_kmh, fs_hz)
        return next(iter(self._models.values())).channel_index

    def assess(self, acc: np.ndarray, speed_kmh: float, fs_hz: float,
               score_mask: np.ndarray | None = None) -> Assessment:
        """Run every filter over a record and pick the most likely hypothesis.

        Parameters
        ----------
        acc : ndarray, shape (T, 36)
            Accelerations [m/s^2] in :data:`damperml.channels.CHANNELS` order (only the
            model's channels are read).
        speed_kmh : float
            The run's speed [km/h].
        fs_hz : float
            Sampling rate [Hz].
        score_mask : ndarray of bool, shape (T,), optional
            Samples that count (e.g. one track section); the filters run over the whole
            record so a section is scored without a start transient. Samples within
            ``burn_in_s`` of the record start never count.

        Returns
        -------
        Assessment

        Raises
        ------
        ValueError
            Bad shapes, speed or sampling rate, or no sample left to score.
        """
        acc = np.asarray(acc, dtype=float)
        if acc.ndim != 2 or acc.shape[1] != len(CHANNELS):
            raise ValueError(f"acc must have shape (T, {len(CHANNELS)}), got {acc.shape}")
        _check_positive("speed_kmh", speed_kmh)
        _check_positive("fs_hz", fs_hz)
        mask = np.ones(acc.shape[0], dtype=bool) if score_mask is None else np.asarray(
            score_mask, dtype=bool)
        if mask.shape != (acc.shape[0],):
            raise ValueError(f"score_mask must have shape ({acc.shape[0]},), got {mask.shape}")
        mask = mask.copy()
        mask[: round(self.burn_in_s * fs_hz)] = False
        if not mask.any():
            raise ValueError("no sample left to score (record shorter than burn_in_s, or an "
                             "empty score_mask)")
        cols = self.channel_index(speed_kmh, fs_hz)
        y = acc[:, cols]
        anc = 0.0
        if self.curving:
            body_y = [CHANNELS.index("carbody_1_y"), CHANNELS.index("carbody_2_y")]
            anc = float(np.median(acc[mask][:, body_y].mean(axis=1)))
            anc = self.curving_step_ms2 * round(anc / self.curving_step_ms2)
        n_scored = int(mask.sum())
        window = n_scored
        if self.window_m is not None:
            window = max(1, round(self.window_m / (float(speed_kmh) / 3.6) * fs_hz))
        groups = np.arange(n_scored) // window
        if groups[-1] > 0 and np.sum(groups == groups[-1]) < window / 2:
            groups[groups == groups[-1]] -= 1  # a short last window joins the one before
        n_windows = int(groups[-1]) + 1

        def aggregate(terms: np.ndarray, kind: str | None = None) -> float:
            kind = self.aggregate if kind is None else kind
            per_window = np.bincount(groups, terms, minlength=n_windows)
            if kind == "median":  # robust: a local event cannot outvote the section
                return float(np.median(per_window) * n_windows)
            if kind == "trimmed":
                return float(scipy.stats.trim_mean(per_window, self.trim) * n_windows)
            return float(per_window.sum())

        scale = self.noise_scales[0]
        scale_ll = {}
        if len(self.noise_scales) > 1:
            ref = next(h for h in self.hypotheses if h.name == self.reference)
            for f in self.noise_scales:
                kf = self.filter(ref, speed_kmh, fs_hz, f, anc)
                # the median: local events would inflate the estimated noise level
                scale_ll[f] = aggregate(kf.log_likelihood_terms(kf.innovations(y)[mask]),
                                        "sum" if self.aggregate == "sum" else "median")
            scale = max(scale_ll, key=scale_ll.get)
        lls, nis = {}, {}
        for h in self.hypotheses:
            kf = self.filter(h, speed_kmh, fs_hz, scale, anc)
            nu = kf.innovations(y)[mask]
            terms = kf.log_likelihood_terms(nu)
            e = kf.normalised_innovations(nu)
            lls[h.name] = aggregate(terms)
            nis[h.name] = float(np.mean(np.sum(e * e, axis=1)) / kf.n_outputs)
        if self.decision == "log_likelihood":
            best = max(lls, key=lls.get)
        else:
            best = min(nis, key=nis.get)
        return Assessment(best, self.categories[best], lls, nis, int(mask.sum()),
                          extra={"noise_scale": scale, "noise_scale_log_likelihood": scale_ll,
                                 "n_windows": n_windows,
                                 "lateral_acc_ms2": anc})


def bank_from_config(cfg: Mapping, coach=None, scenarios: Mapping | None = None,
                     spectrum: GermanSpectrum | None = None) -> KalmanFilterBank:
    """Build the bank from the ``coach_observer`` config group (``conf/coach_observer``).

    Parameters
    ----------
    cfg : mapping
        The root config (with ``coach_observer``, ``vehicle``, ``scenarios`` and
        ``irregularity`` groups) or the ``coach_observer`` group itself (then ``coach`` and
        ``scenarios`` must be given).
    coach : CoachModel, optional
        Default: built from ``cfg.vehicle``.
    scenarios : mapping, optional
        Scenario config (``cfg.scenarios``) whose fault vectors become the hypotheses when
        ``coach_observer.hypotheses`` is ``scenarios``.
    spectrum : GermanSpectrum, optional
        Default: ``coach_observer.model.spectrum`` if given, else ``cfg.irregularity.spectrum``.

    Returns
    -------
    KalmanFilterBank
    """
    from damperml.scenarios import scenarios_from_config
    from damperml.vehicle import CoachModel, _to_plain

    cfg = _to_plain(cfg)
    ocfg = cfg.get("coach_observer", cfg)
    if coach is None:
        coach = CoachModel.from_config(cfg["vehicle"])
    if scenarios is None:
        scenarios = cfg["scenarios"]
    mcfg = dict(ocfg.get("model") or {})
    spec_cfg = mcfg.pop("spectrum", None)
    if spectrum is None:
        if spec_cfg is None and "irregularity" in cfg:
            spec_cfg = cfg["irregularity"]["spectrum"]
        spectrum = GermanSpectrum.from_config(spec_cfg) if spec_cfg is not None else None
    hyp_cfg = ocfg.get("hypotheses", "scenarios")
    if hyp_cfg == "scenarios":
        hyps = hypotheses_from_scenarios(scenarios_from_config(scenarios))
    else:
        hyps = [FaultHypothesis(str(name), Scenario(str(name), dict(spec.get("faults") or {}),
                                                    spec.get("category", 0)).fractions(),
                                spec.get("category", 0)) for name, spec in hyp_cfg.items()]
    options = {"spectrum": spectrum}
    for key in ("wavelength_min_m", "lowpass_order", "model_error_acc", "model_error_rot",
                "sensor_noise_ms2", "lateral_bias_rate"):
        if key in mcfg:
            options[key] = mcfg[key]
    if "dofs" in mcfg and mcfg["dofs"] is not None:
        options["dofs"] = tuple(mcfg["dofs"])
    if "channels" in mcfg and mcfg["channels"] is not None:
        options["channels"] = tuple(mcfg["channels"])
    return KalmanFilterBank(coach, hyps, options, burn_in_s=float(ocfg.get("burn_in_s", 3.0)),
                            decision=str(ocfg.get("decision", "log_likelihood")),
                            noise_scales=list(ocfg.get("noise_scales") or [1.0]),
                            reference=ocfg.get("reference"),
                            curving=bool(ocfg.get("curving", True)),
                            curving_step_ms2=float(ocfg.get("curving_step_ms2", 0.05)),
                            window_m=ocfg.get("window_m", 100.0),
                            aggregate=str(ocfg.get("aggregate", "trimmed")),
                            trim=float(ocfg.get("trim", 0.2)))


# --------------------------------------------------------------------------------------------
# Runs and campaigns
# --------------------------------------------------------------------------------------------


def assess_record(bank: KalmanFilterBank, record, sections: Sequence[int] | None = None,
                  ) -> list[dict[str, Any]]:
    """Assess one run (:class:`damperml.data.RunRecord`) on each of its track sections.

    Parameters
    ----------
    bank : KalmanFilterBank
    record : RunRecord
        ``acc``, ``distance_m`` and ``meta`` (``speed_kmh``, ``fs_hz``, ``sections``,
        ``scenario``, ``category``, ``run_id``, ``seed``).
    sections : sequence of int, optional
        Section numbers to assess (default: all of the run's sections).

    Returns
    -------
    list of dict
        One row per section: ``run_id``, ``scenario``, ``category`` (true), ``speed_kmh``,
        ``seed``, ``section``, ``predicted`` (category), ``hypothesis``, ``n_samples``,
        ``proba`` (5 category probabilities), ``ll_<name>`` and ``nis_<name>`` per hypothesis.

    Raises
    ------
    ValueError
        A requested section the run does not have.
    """
    meta = record.meta
    secs = record.sections
    known = {n for n, _, _ in secs}
    wanted = sorted(known) if sections is None else [int(s) for s in sections]
    missing = [s for s in wanted if s not in known]
    if missing:
        raise ValueError(f"run {record.run_id}: no section(s) {missing}; has {sorted(known)}")
    rows = []
    for number, lo, hi in secs:
        if number not in wanted:
            continue
        mask = (record.distance_m >= lo) & (record.distance_m < hi)
        a = bank.assess(record.acc, float(meta["speed_kmh"]), record.fs_hz, score_mask=mask)
        row = {"run_id": record.run_id, "scenario": str(meta["scenario"]),
               "category": int(meta["category"]), "speed_kmh": float(meta["speed_kmh"]),
               "seed": int(meta.get("seed", 0)), "section": int(number),
               "predicted": a.category, "hypothesis": a.hypothesis, "n_samples": a.n_samples,
               "noise_scale": a.extra.get("noise_scale", 1.0),
               "lateral_acc_ms2": a.extra.get("lateral_acc_ms2", 0.0),
               "proba": a.category_proba(bank.categories)}
        row.update({f"ll_{k}": v for k, v in a.log_likelihood.items()})
        row.update({f"nis_{k}": v for k, v in a.nis.items()})
        rows.append(row)
    return rows


def assess_records(bank: KalmanFilterBank, paths: Iterable[str | Path],
                   sections: Sequence[int] | None = None) -> pd.DataFrame:
    """Assess run files (:func:`damperml.data.read_run`); one row per run and section.

    Returns
    -------
    pandas.DataFrame
        Rows of :func:`assess_record`, ``proba`` as columns ``proba_0 .. proba_4``.
    """
    from damperml.data import read_run

    rows = []
    for path in paths:
        rec = read_run(path)
        rows += assess_record(bank, rec, sections)
        log.info("%s: %s", rec.run_id, [(r["section"], r["hypothesis"]) for r in rows[-1:]])
    table = pd.DataFrame(rows)
    if len(table):
        proba = np.stack(table.pop("proba").to_numpy())
        for k in range(proba.shape[1]):
            table[f"proba_{k}"] = proba[:, k]
    return table


# --------------------------------------------------------------------------------------------
# Data from the filter's own linear model (tests, notebook)
# --------------------------------------------------------------------------------------------


def simulate_linear(kf: KalmanFilter, n_samples: int, rng: np.random.Generator | int | None = None,
                    ) -> np.ndarray:
    """Measurements generated by the filter's own discrete model, shape (n_samples, p).

    ``x_{k+1} = Phi x_k + w_k`` with ``w_k ~ N(0, Qd)``, ``y_k = H x_k + v_k`` with
    ``v_k ~ N(0, R)``, from a stationary initial state (``x_0 ~ N(0, Pinf)``, the
    discrete Lyapunov solution).
    """
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = kf.Phi.shape[0]
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
    p_inf = scipy.linalg.solve_discrete_lyapunov(kf.Phi, kf.Qd)
    lq = np.linalg.cholesky(kf.Qd + 1e-18 * np.eye(n) * max(np.trace(kf.Qd), 1e-30))
    lp = np.linalg.cholesky(0.5 * (p_inf + p_inf.T) + 1e-18 * np.eye(n) * np.trace(p_inf))
    lr = np.linalg.cholesky(kf.R)
    x = lp @ gen.standard_normal(n)
    w = gen.standard_normal((int(n_samples), n)) @ lq.T
    y = np.empty((int(n_samples), kf.H.shape[0]))
    v = gen.standard_normal(y.shape) @ lr.T
    for k in range(int(n_samples)):
        y[k] = kf.H @ x + v[k]
        x = kf.Phi @ x + w[k]
    return y
