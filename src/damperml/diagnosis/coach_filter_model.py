"""The coach's linear filter model: carbody and bogie frames driven by the wheelsets.

The linearised coach of :mod:`damperml.sim.vehicle` cut at the primary suspension: the carbody
and the two bogie frames (6 DOF each, linear suspension, the eight faulted primary vertical
dampers included) with the wheelsets as inputs. The wheel-rail contact, the coach's main
nonlinearity, then lies outside the model: what the filter needs of the wheelsets is their
motion, which the axlebox accelerometers measure (``docs/coach_observer.md``).

* **Unknown inputs**: each rail's vertical profile is shaped noise whose spatial PSD is the
  German spectrum (formula 12) times a Butterworth low-pass at the shortest wavelength,
  converted to time at the run's speed (:func:`rail_shaping_filter`); each wheelset's lateral
  displacement is the same with the alignment level ``A_a``, plus a random-walk bias for the
  curves' non-compensated acceleration on the axlebox lateral channels.
* **Measurements**: by default every vertical sensor of the coach's layout and the axlebox
  lateral ones (:func:`model_channels`; for the study's 36 channels the 18 vertical and 8
  axlebox lateral channels, :data:`MODEL_CHANNELS`), chosen by the sensors' tags and axes.
* **Operating point**: the curve's quasi-static bump-stop state
  (:func:`quasi_static_bump_stops`).

:func:`coach_filter_model` assembles the state-space model (a :class:`~damperml.lti.StateSpace`)
with its process and measurement noise from four blocks, each a small function of this module:
the bodies' equations of motion, the rails' input states, the wheelsets' lateral input states and
the measurement map. :mod:`damperml.diagnosis.kalman_bank` runs the filters; the detector's
settings live in ``conf/coach_observer/default.yaml`` (``bank.model_options``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from damperml.channels import WHEELS, SensorLayout, study_layout
from damperml.components import corner_wheelset
from damperml.lti import StateSpace, frequency_response
from damperml.sim.irregularity import GermanSpectrum
from damperml.sim.simulation import sensor_matrices
from damperml.sim.vehicle import DOF_NAMES, INPUT_NAMES

VERTICAL_MOTIONS: tuple[str, ...] = ("x", "z", "roll", "pitch")
"""Motions of each rigid body (carbody, bogie frames) kept in the vertical model."""


VERTICAL_DOFS: tuple[str, ...] = tuple(
    f"{b}_{d}" for b in ("carbody", "bogie1", "bogie2") for d in VERTICAL_MOTIONS)
"""The 12 degrees of freedom of the vertical model (names of :data:`damperml.sim.vehicle.DOF_NAMES`).

Longitudinal ``x`` stays in so that the longitudinal elements (traction rods, primary
longitudinal springs) couple pitch as in the full model instead of adding a spurious pitch
stiffness."""


BODY_MODEL_DOFS: tuple[str, ...] = tuple(
    f"{b}_{d}" for b in ("carbody", "bogie1", "bogie2")
    for d in ("x", "y", "z", "roll", "pitch", "yaw"))
"""The 18 degrees of freedom of the default model: carbody and bogie frames, 6 each."""


def vertical_channels(layout: SensorLayout) -> tuple[str, ...]:
    """The vertical sensors of a layout, in its order (the study's: 8 axlebox, 8 frame,
    2 carbody)."""
    return tuple(layout.names[i] for i in layout.select(axis="z"))


def model_channels(layout: SensorLayout) -> tuple[str, ...]:
    """The channels the default detector reads: the vertical sensors, then the axlebox
    lateral ones (the wheelsets' lateral motion, an input of the body model)."""
    return vertical_channels(layout) + tuple(
        layout.names[i] for i in layout.select(kind="axlebox", axis="y"))


def __getattr__(name: str) -> tuple[str, ...]:
    # the study layout's channel sets, read from conf/ when first asked for, not at import
    if name == "VERTICAL_CHANNELS":
        return vertical_channels(study_layout())
    if name == "MODEL_CHANNELS":
        return model_channels(study_layout())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_positive(name: str, value: float) -> float:
    """``value`` as a float, checked to be positive and finite.

    Parameters
    ----------
    name : str
        The parameter's name, for the error message.
    value : float

    Returns
    -------
    float

    Raises
    ------
    ValueError
        ``value`` is not a positive finite number (the message names ``name`` and ``value``).
    """
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def rail_shaping_filter(spectrum: GermanSpectrum, speed_m_s: float, wavelength_min_m: float,
                        lowpass_order: int) -> StateSpace:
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
    wavelength_min_m : float
        Shortest wavelength of the irregularities [m] (the synthesis' 5 m); ``inf`` for no
        low-pass.
    lowpass_order : int
        Order of the low-pass (>= 1; 0 only with an infinite ``wavelength_min_m``).

    Returns
    -------
    StateSpace
        Companion form, states ``z, z', z''`` and the higher derivatives ``z^(k)`` scaled by
        ``omega_b^-(k-2)`` (``2 + lowpass_order`` states), one input ``w``
        (unit intensity: ``E[w(t) w(t')] = delta(t - t')``), outputs ``(z, z', z'')``: the
        rail's height [m], vertical velocity [m/s] and acceleration [m/s^2].

    Raises
    ------
    ValueError
        Non-positive speed or wavelength, or a bad order.

    Examples
    --------
    >>> f = rail_shaping_filter(GermanSpectrum.high(), 100 / 3.6, wavelength_min_m=5.0,
    ...                         lowpass_order=2)
    >>> f.n_states, f.output_names
    (4, ('z', 'dz', 'ddz'))
    """
    v = check_positive("speed_m_s", speed_m_s)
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
    # companion form in the derivatives (z, dz, ddz, ...), the gain on the input, so the
    # states are of the profile's own scale; the derivatives of order k >= 3 are scaled by
    # wb^-(k-2), to the size of the acceleration: unscaled, a 6th-order low-pass spans
    # wb^7 ~ 1e17 between states and the Riccati iteration loses all precision
    scale = np.ones(n)
    if order:
        scale[3:] = (2.0 * math.pi * v / lam) ** -np.arange(1.0, n - 2.0)
    a = np.zeros((n, n))
    a[:-1, 1:] = np.eye(n - 1)
    a[-1, :] = -den[::-1][:-1] / den[0]
    a = a * scale[:, None] / scale[None, :]   # state k = scale_k * (k-th derivative)
    b = np.zeros((n, 1))
    b[-1, 0] = scale[-1] * gain / den[0]
    c = np.zeros((3, n))
    c[0, 0] = 1.0
    c[1, 1] = 1.0
    if n > 2:
        c[2, 2] = 1.0
    else:  # no low-pass: z'' = (row of A) x + direct noise (the direct term is dropped)
        c[2] = a[-1]
    names = ["z", "dz", "ddz"] + [f"d{k}z_scaled" for k in range(3, n)]
    return StateSpace(a, b, c, state_names=names[:n],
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
        0: height [m^2 s/rad], 1: velocity, 2: acceleration [(m/s^2)^2 s/rad].

    Returns
    -------
    ndarray, shape (len(omega),)
    """
    w = np.asarray(omega_rad_s, dtype=float)
    h = frequency_response(shaping, 1j * w)[:, output, 0]
    return np.abs(h) ** 2 / np.pi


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
        The measured channels (sensor names of the coach's layout), rows of C.
    channel_columns : tuple of int
        Their columns in the coach's acceleration arrays (one per sensor of its layout).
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
    channel_columns: tuple[int, ...] = ()

    @property
    def channel_index(self) -> np.ndarray:
        """Columns of the coach's acceleration array that feed the filter."""
        return np.array(self.channel_columns, dtype=int)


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
    (:meth:`damperml.sim.vehicle.CoachModel.linearised`'s ``*_anc`` input), the wheelsets held
    on the track centreline, ``J_j`` the bump stop's deflection row and ``f`` its force
    table.

    Parameters
    ----------
    coach : damperml.sim.vehicle.CoachModel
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




@dataclass(frozen=True)
class _InputStates:
    """Unknown-input states ``x_u' = A x_u + B w`` (``E[w w'] = diag(intensity) delta``).

    ``motion[k]`` maps ``x_u`` to the k-th time derivative (k = 0, 1, 2) of the wheelset inputs
    of the body model: ``ws<i>_z, ws<i>_roll`` of each wheelset, then, in the lateral model,
    ``ws<i>_y`` of each wheelset. ``bias_states`` are the rows of the axlebox lateral biases of
    wheelsets 1-4 (empty without them).
    """

    A: np.ndarray
    B: np.ndarray
    intensity: tuple[float, ...]
    motion: tuple[np.ndarray, np.ndarray, np.ndarray]
    state_names: tuple[str, ...]
    noise_names: tuple[str, ...]
    bias_states: tuple[int, ...] = ()

    @property
    def n_states(self) -> int:
        """Number of input states."""
        return self.A.shape[0]


def _check_model_arguments(dofs: tuple[str, ...], channels: tuple[str, ...], layout: SensorLayout,
                           noise_levels: Mapping[str, float], sensor_noise_ms2: float) -> bool:
    """Validate the DOFs, channels and noise levels; True when the model is lateral too."""
    for d in dofs:
        if d not in DOF_NAMES:
            raise ValueError(f"dofs: unknown DOF {d!r}; expected names of vehicle.DOF_NAMES")
        if d.startswith("ws"):
            raise ValueError(f"dofs: {d!r} is a wheelset DOF; wheelsets follow the rails")
    for c in channels:
        if c not in layout.names:
            raise ValueError(f"channels: unknown channel {c!r} (not a sensor of the coach's "
                             f"layout: {', '.join(layout.names)})")
        sensor = layout[layout.index(c)]
        if sensor.axis == "x" or (sensor.axis == "y" and sensor.tags.get("kind") != "axlebox"):
            raise ValueError(f"channels: {c!r} is not supported (lateral body channels read "
                             "the curves' non-compensated acceleration; longitudinal ones are "
                             "not modelled)")
    for name, value in noise_levels.items():
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be >= 0, got {value!r}")
    check_positive("sensor_noise_ms2", sensor_noise_ms2)
    lateral = any(d.split("_")[1] in ("y", "yaw") for d in dofs)
    if any(layout[layout.index(c)].axis == "y" for c in channels) and not lateral:
        raise ValueError("channels: lateral axlebox channels need lateral body DOFs in dofs")
    return lateral


def _body_block(model, lin, dofs: tuple[str, ...], lateral: bool, lateral_acc_ms2: float,
                ) -> tuple[np.ndarray, ...]:
    """``M q'' + C q' + K q = F_u u + F_ud u'`` of the body DOFs, ``u`` the wheelset inputs.

    Returns ``M, C, K, F_u, F_ud``; ``u`` is ``ws<i>_z, ws<i>_roll`` (8) and, in the lateral
    model, ``ws<i>_y`` (4), whose suspension forces are the coupling columns ``-K``, ``-C``.
    In a curve the bump stops' tangent stiffness at the quasi-static state is added to ``K``.
    """
    idx = [DOF_NAMES.index(d) for d in dofs]
    M = lin.M[np.ix_(idx, idx)]
    C = lin.C[np.ix_(idx, idx)]
    K = lin.K[np.ix_(idx, idx)]
    if lateral and lateral_acc_ms2:
        _, bump_k = quasi_static_bump_stops(model, dofs, float(lateral_acc_ms2))
        jb = model.bump_rows[:, idx]
        K = K + (jb.T * bump_k) @ jb
    u_cols = [INPUT_NAMES.index(f"ws{i}_{k}") for i in range(1, 5) for k in ("z", "roll")]
    Fu = lin.F_u[np.ix_(idx, u_cols)]
    Fud = lin.F_ud[np.ix_(idx, u_cols)]
    if lateral:  # the wheelsets' lateral motion acts on the bodies through the suspension
        ws_y = [DOF_NAMES.index(f"ws{i}_y") for i in range(1, 5)]
        Fu = np.hstack([Fu, -lin.K[np.ix_(idx, ws_y)]])
        Fud = np.hstack([Fud, -lin.C[np.ix_(idx, ws_y)]])
    return M, C, K, Fu, Fud


def _rail_inputs(rail: StateSpace, half_gauge_m: float) -> _InputStates:
    """The eight rails' vertical profiles, one :func:`rail_shaping_filter` each.

    Wheelset ``i`` follows its rails: ``z_i = (z_iL + z_iR) / 2``,
    ``roll_i = (z_iL - z_iR) / (2 b0)`` with ``b0 = half_gauge_m``.
    """
    n_rails = len(WHEELS)
    # wheel rails (1L, 1R, 2L, ...) -> wheelset inputs (ws1_z, ws1_roll, ...)
    T = np.zeros((8, n_rails))
    for i in range(4):
        T[2 * i, 2 * i] = T[2 * i, 2 * i + 1] = 0.5
        T[2 * i + 1, 2 * i] = 1.0 / (2 * half_gauge_m)
        T[2 * i + 1, 2 * i + 1] = -1.0 / (2 * half_gauge_m)
    motion = tuple(T @ np.kron(np.eye(n_rails), rail.C[k][None, :]) for k in range(3))
    return _InputStates(
        A=np.kron(np.eye(n_rails), rail.A), B=np.kron(np.eye(n_rails), rail.B),
        intensity=(1.0,) * n_rails, motion=motion,
        state_names=tuple(f"rail_{w}_{s}" for w in WHEELS for s in rail.state_names),
        noise_names=tuple(f"w_rail_{w}" for w in WHEELS))


def _lateral_inputs(align: StateSpace, lateral_bias_rate: float) -> _InputStates:
    """The wheelsets' lateral displacements (alignment filters) and axlebox lateral biases.

    Each wheelset's lateral displacement is ``align`` driven by unit white noise; the
    non-compensated acceleration of the curves on its axlebox lateral channels is a random
    walk of intensity ``lateral_bias_rate**2``. The biases drive no body (zero motion columns).
    """
    n_a = 4 * align.n_states
    A = np.zeros((n_a + 4, n_a + 4))
    A[:n_a, :n_a] = np.kron(np.eye(4), align.A)
    B = np.zeros((n_a + 4, 8))
    B[:n_a, :4] = np.kron(np.eye(4), align.B)
    B[n_a:, 4:] = np.eye(4)
    motion = []
    for k in range(3):
        rows = np.zeros((4, n_a + 4))
        rows[:, :n_a] = np.kron(np.eye(4), align.C[k][None, :])
        motion.append(rows)
    return _InputStates(
        A=A, B=B, intensity=(1.0,) * 4 + (float(lateral_bias_rate) ** 2,) * 4,
        motion=tuple(motion),
        state_names=tuple([f"ws{i}_y_{s}" for i in range(1, 5) for s in align.state_names]
                          + [f"ws{i}_y_bias" for i in range(1, 5)]),
        noise_names=tuple([f"w_ws{i}_y" for i in range(1, 5)]
                          + [f"w_bias{i}" for i in range(1, 5)]),
        bias_states=tuple(range(n_a, n_a + 4)))


def _stack_inputs(first: _InputStates, second: _InputStates) -> _InputStates:
    """Two independent input blocks side by side (block-diagonal A and B)."""
    n1 = first.n_states
    motion = tuple(scipy.linalg.block_diag(a, b) for a, b in zip(first.motion, second.motion))
    return _InputStates(
        A=scipy.linalg.block_diag(first.A, second.A), B=scipy.linalg.block_diag(first.B, second.B),
        intensity=first.intensity + second.intensity, motion=motion,
        state_names=first.state_names + second.state_names,
        noise_names=first.noise_names + second.noise_names,
        bias_states=first.bias_states + tuple(n1 + s for s in second.bias_states))


def _measurement_block(model, dofs: tuple[str, ...], channels: tuple[str, ...],
                       body_acc: np.ndarray, inputs: _InputStates, lateral: bool,
                       ) -> np.ndarray:
    """C of the measured channels: the sensor maps of the simulator applied to the model.

    ``body_acc`` (nq, n) gives the body accelerations ``q''`` in the state; the wheelsets'
    accelerations come from the input states (``inputs.motion[2]``). An axlebox lateral channel
    also reads its wheelset's bias.
    """
    nq = len(dofs)
    idx = [DOF_NAMES.index(d) for d in dofs]
    Sq, Sr, _ = sensor_matrices(model)
    rows = [model.sensors.index(c) for c in channels]
    Sw = Sr[rows]  # per unit wheelset z/roll acceleration
    if lateral:
        Sw = np.hstack([Sw, Sq[np.ix_(rows, [DOF_NAMES.index(f"ws{i}_y") for i in range(1, 5)])]])
    U2 = inputs.motion[2]
    Cm = Sq[np.ix_(rows, idx)] @ body_acc + Sw @ np.hstack([np.zeros((U2.shape[0], 2 * nq)), U2])
    if lateral:  # axlebox lateral channels: + bias of their wheelset
        for r, row in enumerate(rows):
            sensor = model.sensors[row]
            if sensor.axis == "y":  # an axlebox (checked): its wheelset's bias
                wheelset = corner_wheelset(sensor.tags["corner"])
                Cm[r, 2 * nq + inputs.bias_states[wheelset - 1]] += 1.0
    return Cm


def coach_filter_model(coach, speed_kmh: float, damper_fractions: Any = None, *,
                       spectrum: GermanSpectrum, wavelength_min_m: float, lowpass_order: int,
                       lateral_lowpass_order: int,
                       model_error_acc: float, model_error_rot: float, sensor_noise_ms2: float,
                       lateral_bias_rate: float, dofs: Sequence[str] | None = None,
                       channels: Sequence[str] | None = None, lateral_acc_ms2: float = 0.0,
                       ) -> CoachFilterModel:
    """Coach model for one fault hypothesis: the bodies on wheelsets that follow shaped noise.

    The mass, damping and stiffness of the chosen body DOFs and the forces of the wheelsets on
    them come from the coach's own assembly (:meth:`damperml.sim.vehicle.CoachModel.linearised`,
    so the same damper scaling as the simulator). The wheelsets are not modelled as bodies
    but as inputs, so the nonlinear wheel-rail contact stays outside the model:

    * vertical: wheelset ``i`` follows its rails, ``z_i = (z_iL + z_iR) / 2``,
      ``roll_i = (z_iL - z_iR) / (2 b0)``, each rail a :func:`rail_shaping_filter` of the
      German vertical spectrum (formula 12); measured by the axlebox vertical channels;
    * lateral (when ``dofs`` holds a lateral body DOF): wheelset ``i``'s lateral displacement
      is a shaping filter of the alignment spectrum (formula 13; the wheelset follows the
      track alignment within its clearance); measured by the axlebox lateral channels, which
      also read the non-compensated acceleration of the curves, modelled as a random-walk
      bias per wheelset;
    * wheelset yaw and all DOFs not in ``dofs`` are held at zero.

    Channels are the simulator's sensor maps (:func:`damperml.sim.simulation.sensor_matrices`).
    The settings of the study's detector are ``coach_observer.bank.model_options`` in
    ``conf/coach_observer/default.yaml``.

    Parameters
    ----------
    coach : damperml.sim.vehicle.CoachModel
        The nominal coach (its own damper fractions are replaced by ``damper_fractions``).
    speed_kmh : float
        Speed [km/h], > 0.
    damper_fractions : None, sequence of 8 float or mapping
        The hypothesis (see :class:`damperml.scenarios.DamperFractions`).
    spectrum : GermanSpectrum
        Assumed track spectrum.
    wavelength_min_m, lowpass_order
        Shortest wavelength [m] and low-pass order of the rails' vertical shaping filters, see
        :func:`rail_shaping_filter`. The synthesis cuts the band sharply, and a high order
        follows it (the study's detector: 6).
    lateral_lowpass_order : int
        Low-pass order of the wheelsets' lateral shaping filters. A wheelset's lateral motion
        is not band-limited like the alignment it follows (its own dynamics, the creep
        forces add content above the cut), so a gentle cut (2) is the better prior: with 4 or
        6 the nominal vehicle at 160 km/h on the study's runs reads as Sc8.
    model_error_acc : float
        Intensity of white acceleration noise on each translational DOF, as a standard
        deviation per sqrt(Hz) [m/s^2/sqrt(Hz)], >= 0: what the linear model leaves out.
    model_error_rot : float
        The same for rotations [rad/s^2/sqrt(Hz)], >= 0.
    sensor_noise_ms2 : float
        Standard deviation of the measurement noise of every channel [m/s^2], > 0.
    lateral_bias_rate : float
        Intensity of the random walk of the axlebox lateral bias [m/s^2/sqrt(s)], >= 0.
    dofs : sequence of str, optional
        Body degrees of freedom kept (None: :data:`BODY_MODEL_DOFS`; :data:`VERTICAL_DOFS`
        for the vertical-plane model); no wheelset DOF.
    channels : sequence of str, optional
        Measured channels, sensor names of ``coach.sensors`` (None:
        :func:`model_channels` of the layout); lateral frame and carbody channels are not
        supported (they read the curves' non-compensated acceleration).
    lateral_acc_ms2 : float, optional
        Quasi-static non-compensated lateral acceleration of the curve [m/s^2] (0: straight
        track; the carbody's lateral accelerometers read it). The model is linearised about
        the quasi-static state it causes: a carbody pushed onto its lateral bump stops (beyond
        their 25 mm gap, e.g. 160 km/h in the R = 900 m curve) adds their tangent stiffness
        (:func:`quasi_static_bump_stops`).

    Returns
    -------
    CoachFilterModel
        States: body DOFs, their velocities, then the input states (rails, wheelset lateral
        filters, lateral biases); noise inputs: one per rail (and per wheelset lateral and
        bias), then one model-error acceleration per body DOF.

    Raises
    ------
    ValueError
        Unknown DOF or channel, a wheelset DOF, an unsupported channel, bad noise levels or
        fractions, a non-positive speed.
    TypeError
        ``spectrum`` is not a :class:`GermanSpectrum`.
    """
    if not isinstance(spectrum, GermanSpectrum):
        raise TypeError(f"spectrum must be a GermanSpectrum, got {spectrum!r}")
    dofs = BODY_MODEL_DOFS if dofs is None else tuple(dofs)
    channels = model_channels(coach.sensors) if channels is None else tuple(channels)
    lateral = _check_model_arguments(
        dofs, channels, coach.sensors, {"model_error_acc": model_error_acc, "model_error_rot": model_error_rot,
                         "lateral_bias_rate": lateral_bias_rate}, sensor_noise_ms2)
    model = coach.with_damper_fractions(damper_fractions)
    lin = model.linearised(float(speed_kmh))
    v = lin.speed_m_s
    M, C, K, Fu, Fud = _body_block(model, lin, dofs, lateral, lateral_acc_ms2)
    inputs = _rail_inputs(rail_shaping_filter(spectrum, v, wavelength_min_m, lowpass_order),
                          model.b0)
    if lateral:
        alignment = GermanSpectrum(a_vertical=spectrum.a_alignment, omega_c=spectrum.omega_c,
                                   omega_r=spectrum.omega_r)
        inputs = _stack_inputs(inputs, _lateral_inputs(
            rail_shaping_filter(alignment, v, wavelength_min_m, lateral_lowpass_order),
            lateral_bias_rate))

    # state (q, q', x_u): M q'' = -K q - C q' + F_u u + F_ud u' with u, u' read from x_u
    nq = len(dofs)
    n = 2 * nq + inputs.n_states
    minv = np.linalg.inv(M)
    A = np.zeros((n, n))
    A[:nq, nq:2 * nq] = np.eye(nq)
    A[nq:2 * nq, :nq] = -minv @ K
    A[nq:2 * nq, nq:2 * nq] = -minv @ C
    A[nq:2 * nq, 2 * nq:] = minv @ (Fu @ inputs.motion[0] + Fud @ inputs.motion[1])
    A[2 * nq:, 2 * nq:] = inputs.A
    # noise inputs: the input blocks' white noises, then one model-error acceleration per DOF
    n_w = inputs.B.shape[1]
    B = np.zeros((n, n_w + nq))
    B[2 * nq:, :n_w] = inputs.B
    B[nq:2 * nq, n_w:] = np.eye(nq)
    rot = np.array([d.split("_")[1] in ("roll", "pitch", "yaw") for d in dofs])
    q_model = np.where(rot, float(model_error_rot), float(model_error_acc)) ** 2
    Q = np.diag(np.concatenate([list(inputs.intensity), q_model]))

    Cm = _measurement_block(model, dofs, channels, A[nq:2 * nq], inputs, lateral)
    R = np.eye(len(channels)) * float(sensor_noise_ms2) ** 2
    state_names = [*dofs, *(f"d{d}" for d in dofs), *inputs.state_names]
    noise_names = [*inputs.noise_names, *(f"w_model_{d}" for d in dofs)]
    system = StateSpace(A, B, Cm, state_names=state_names, input_names=noise_names,
                        output_names=channels)
    return CoachFilterModel(system, Q, R, channels, model.damper_fractions.copy(),
                            float(speed_kmh),
                            tuple(model.sensors.index(c) for c in channels))


__all__ = [
    "BODY_MODEL_DOFS",
    "MODEL_CHANNELS",
    "VERTICAL_CHANNELS",
    "VERTICAL_DOFS",
    "CoachFilterModel",
    "check_positive",
    "coach_filter_model",
    "model_channels",
    "vertical_channels",
    "quasi_static_bump_stops",
    "rail_input_psd",
    "rail_shaping_filter",
]
