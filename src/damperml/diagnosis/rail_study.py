"""The observer study's rail model, its presets and figures (Arfa et al., Sections IV and VI).

The rail on its sleepers with one mode per direction (vertical ``q_z``, lateral ``q_y``,
torsion ``q_t``; eqs. 1-19) written as a 6-state linear model (Section VI.C):

* coefficients from rail and sleeper parameters (:func:`rail_coefficients`, eqs. 4-18), the
  study's N = 20 preset (:data:`STUDY_N20`), its printed gain and observer matrix
  (:data:`STUDY_GAIN`, :data:`STUDY_A_OB`) and the 6-state model (:func:`rail_state_space`);
* one-mode analysis (:class:`SecondOrderMotion`: damping ratio, natural frequency, regime,
  transfer function, free response; Section IV and VI.A-B);
* the study's case built from the ``observer`` group, ``conf/observer/default.yaml``
  (:func:`observer_from_config`, :func:`faults_from_config`, :func:`run_from_config`; the root
  config does not list the group: compose it with ``+observer=default``) and figures like
  Figs. 2 and 8-13.

Where the paper is inconsistent the resolution is stated in the docstring (see
``docs/observer.md``). The observer itself is :mod:`damperml.diagnosis.luenberger`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from damperml.config_keys import GROUP_KEYS, check_keys
from damperml.diagnosis.luenberger import (
    DetectionEvent,
    LuenbergerObserver,
    ObserverRun,
    ResidualThresholdDetector,
    SensorFault,
    block_observer_gain,
    detect_events,
    fault_signal,
    fault_signatures,
    observer_from_gain,
    place_observer_gain,
    simulate_observer,
)
from damperml.lti import StateSpace


@dataclass(frozen=True)
class RailParameters:
    """Rail and sleeper parameters of the one-mode rail model (eqs. 1-18).

    The paper gives the model but none of these values, so the N = 20 coefficients of
    Section VI.C cannot be recomputed from it; see :data:`STUDY_N20`.

    Parameters
    ----------
    length_m : float
        Rail length ``l`` [m] (pinned ends: mode shapes of eqs. 7-9).
    mass_per_length_kg_m : float
        Rail mass per unit length ``m_r`` [kg/m].
    bending_stiffness_vertical_Nm2, bending_stiffness_lateral_Nm2 : float
        ``E I_y`` and ``E I_z`` [N m^2].
    torsional_inertia_kgm : float
        ``rho I_0``, polar mass moment of inertia per unit length [kg m].
    torsional_stiffness_Nm2 : float
        ``G K`` [N m^2].
    lever_arm_m : float
        ``a``, arm of the sleeper rotation in the rail/sleeper force (eq. 4) [m].
    pad_stiffness_vertical_N_m, pad_damping_vertical_Ns_m : float
        ``K_pv`` [N/m], ``C_pv`` [N s/m].
    pad_stiffness_lateral_N_m, pad_damping_lateral_Ns_m : float
        ``K_ph`` [N/m], ``C_ph`` [N s/m].
    fastening_torsional_stiffness_Nm_rad : float
        ``K_psi`` of eq. 6 [N m/rad].
    support_positions_m : sequence of float
        ``x_i``, the N rail/sleeper points [m].
    sleeper_positions_m : sequence of float, optional
        ``x_si`` [m], same length; zeros (the paper's "no sleeper" case ``X_si = 0``, i.e. rigid
        sleepers) if omitted.

    Raises
    ------
    ValueError
        Non-positive length, mass or inertia, negative stiffness or damping, positions outside
        ``[0, l]`` or of different lengths.
    """

    length_m: float
    mass_per_length_kg_m: float
    bending_stiffness_vertical_Nm2: float
    bending_stiffness_lateral_Nm2: float
    torsional_inertia_kgm: float
    torsional_stiffness_Nm2: float
    lever_arm_m: float
    pad_stiffness_vertical_N_m: float
    pad_damping_vertical_Ns_m: float
    pad_stiffness_lateral_N_m: float
    pad_damping_lateral_Ns_m: float
    fastening_torsional_stiffness_Nm_rad: float
    support_positions_m: Sequence[float] = ()
    sleeper_positions_m: Sequence[float] | None = None

    def __post_init__(self) -> None:
        for name in ("length_m", "mass_per_length_kg_m", "torsional_inertia_kgm"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        for name in ("bending_stiffness_vertical_Nm2", "bending_stiffness_lateral_Nm2",
                     "torsional_stiffness_Nm2", "pad_stiffness_vertical_N_m",
                     "pad_damping_vertical_Ns_m", "pad_stiffness_lateral_N_m",
                     "pad_damping_lateral_Ns_m", "fastening_torsional_stiffness_Nm_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        x = np.asarray(self.support_positions_m, dtype=float).ravel()
        xs = np.zeros_like(x) if self.sleeper_positions_m is None else np.asarray(
            self.sleeper_positions_m, dtype=float).ravel()
        if xs.shape != x.shape:
            raise ValueError(f"sleeper_positions_m must have {x.size} entries, got {xs.size}")
        for name, pos in (("support_positions_m", x), ("sleeper_positions_m", xs)):
            if np.any(~np.isfinite(pos)) or np.any(pos < 0) or np.any(pos > self.length_m):
                raise ValueError(f"{name} must lie in [0, {self.length_m}], got {pos.tolist()}")
        object.__setattr__(self, "support_positions_m", x)
        object.__setattr__(self, "sleeper_positions_m", xs)


@dataclass(frozen=True)
class RailCoefficients:
    """Modal coefficients of the one-mode rail model, eq. 19 with M = I [1/s^2 and 1/s].

    ``K_z``, ``C_z``: vertical stiffness and damping; ``K_zy``, ``C_zy``: torsion-to-vertical
    coupling; ``K_y``, ``C_y``: lateral; ``K_t``, ``C_t``: torsion (``C_t = 0`` in the study:
    the fastening of eq. 6 has no damping).
    """

    Kz: float
    Cz: float
    Kzy: float
    Czy: float
    Ky: float
    Cy: float
    Kt: float
    Ct: float = 0.0

    def __post_init__(self) -> None:
        for name in ("Kz", "Cz", "Kzy", "Czy", "Ky", "Cy", "Kt", "Ct"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")


STUDY_N20 = RailCoefficients(Kz=0.4951, Cz=0.0297, Kzy=0.6940, Czy=0.0416, Ky=25.8164,
                             Cy=0.6454, Kt=173.7861, Ct=0.0)
"""The study's N = 20 coefficients as printed in Section VI.C (kept as data: the paper gives no
rail or sleeper parameters to recompute them from)."""


STUDY_GAIN = np.array([
    [11.6844, -1.4550, -1.0819],
    [19.7897, -4.1470, -9.1942],
    [-1.2283, 6.9358, -0.7012],
    [-2.4554, -22.2438, -2.7048],
    [-1.2962, -0.8920, 13.7047],
    [-9.2933, -4.3545, -130.8955],
])
"""The observer gain L printed in Section VI.C, shape (6, 3). It places eig(A - L C) at
{-1, -2, -5, -6, -9, -10}, not at the stated poles :data:`STUDY_STATED_POLES`."""
STUDY_GAIN.setflags(write=False)


STUDY_STATED_POLES = (-5.0, -9.0, -6.0, -5.0, -2.0, -10.0)
"""The observer poles the paper states (Section VI.C); one "-5" should read "-1"."""


STUDY_A_OB = np.array([
    [-11.6844, 1, 1.4550, 0, 1.0819, 0],
    [-20.2848, -0.0297, 4.1470, 0, 8.5002, -0.0416],
    [1.2283, 0, -6.9358, 1, 0.7012, 0],
    [2.4554, 0, -3.5725, -0.6454, 2.7048, 0],
    [1.2962, 0, 0.8920, 0, -13.7047, 1],
    [9.2933, 0, 4.3545, 0, -42.8907, 0],
])
"""The observer matrix A_ob = A - L C printed in Section VI.C (equal to it within 1e-4)."""
STUDY_A_OB.setflags(write=False)


def rail_mode_shape(x: float | np.ndarray, length_m: float,
                    inertia_per_length: float) -> np.ndarray:
    """First mode shape of a pinned rail, ``sqrt(2 / (mu l)) sin(pi x / l)`` (eqs. 7-9).

    Normalised so that ``int_0^l mu phi^2 dx = 1`` (modal mass 1, ``M = I`` in eq. 19).

    Parameters
    ----------
    x : float or ndarray
        Positions along the rail [m].
    length_m : float
        Rail length ``l`` [m].
    inertia_per_length : float
        ``m_r`` [kg/m] for the vertical and lateral shapes, ``rho I_0`` [kg m] for torsion.

    Returns
    -------
    ndarray
        Mode shape at ``x``.
    """
    return np.sqrt(2.0 / (inertia_per_length * length_m)) * np.sin(
        np.pi * np.asarray(x, dtype=float) / length_m)


def rail_coefficients(params: RailParameters) -> RailCoefficients:
    """Modal coefficients of eq. 19 from rail and sleeper parameters (eqs. 4-18, K = 1 mode).

    With ``Z_1 = Y_1 = sqrt(2/(m_r l)) sin(pi x/l)`` and ``phi_1 = sqrt(2/(rho I_0 l))
    sin(pi x/l)`` (eqs. 7-9) and the sums over the N rail/sleeper points of eqs. 16-18:

    * ``K_z = E I_y / m_r (pi/l)^4 + K_pv sum (Z_1(x_i) - Z_1(x_si)) Z_1(x_i)``,
      ``C_z = C_pv sum (Z_1(x_i) - Z_1(x_si)) Z_1(x_i)`` (eq. 16);
    * ``K_zy = -a K_pv sum phi_1(x_si) Z_1(x_i)``, ``C_zy = -a C_pv sum phi_1(x_si) Z_1(x_i)``.
      The paper prints ``q_t1(t)`` inside the ``K_zy`` sum; it belongs to the equation, not the
      coefficient (A of Section VI.C uses ``-K_zy q_t - C_zy q_t'``). Eq. 16 (and eq. 20)
      print ``C_zy q_t1''``; the damping term is ``C_zy q_t1'``;
    * ``K_y = E I_z / m_r (pi/l)^4 + K_ph sum (Y_1(x_i) - Y_1(x_si)) Y_1(x_i)``,
      ``C_y = C_ph sum (...)`` (eq. 17; its ``C_y q_y1''`` is read ``C_y q_y1'``);
    * ``K_t = G K / (rho I_0) (pi/l)^2 + K_psi sum phi_1(x_i)^2``, ``C_t = 0`` (eq. 18, whose
      coefficients the paper does not print, from eqs. 3, 6, 12 and 15). Eq. 15 prints
      ``(k pi/l)^4`` for the shaft; the torsion operator ``-GK d^2/dx^2`` of eq. 3 gives
      ``(k pi/l)^2``.

    Parameters
    ----------
    params : RailParameters

    Returns
    -------
    RailCoefficients
    """
    p = params
    x, xs, ell = p.support_positions_m, p.sleeper_positions_m, p.length_m
    z_x = rail_mode_shape(x, ell, p.mass_per_length_kg_m)
    z_xs = rail_mode_shape(xs, ell, p.mass_per_length_kg_m)
    phi_x = rail_mode_shape(x, ell, p.torsional_inertia_kgm)
    phi_xs = rail_mode_shape(xs, ell, p.torsional_inertia_kgm)
    pad_sum = float(np.sum((z_x - z_xs) * z_x))  # Y_1 = Z_1 (eq. 7), so one sum serves both
    coupling_sum = float(np.sum(phi_xs * z_x))
    bending = (np.pi / ell) ** 4 / p.mass_per_length_kg_m
    return RailCoefficients(
        Kz=p.bending_stiffness_vertical_Nm2 * bending + p.pad_stiffness_vertical_N_m * pad_sum,
        Cz=p.pad_damping_vertical_Ns_m * pad_sum,
        Kzy=-p.lever_arm_m * p.pad_stiffness_vertical_N_m * coupling_sum,
        Czy=-p.lever_arm_m * p.pad_damping_vertical_Ns_m * coupling_sum,
        Ky=p.bending_stiffness_lateral_Nm2 * bending + p.pad_stiffness_lateral_N_m * pad_sum,
        Cy=p.pad_damping_lateral_Ns_m * pad_sum,
        Kt=p.torsional_stiffness_Nm2 / p.torsional_inertia_kgm * (np.pi / ell) ** 2
        + p.fastening_torsional_stiffness_Nm_rad * float(np.sum(phi_x ** 2)),
        Ct=0.0,
    )


def rail_matrices(coeffs: RailCoefficients) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping and stiffness matrices of eq. 19, coordinates (q_z, q_y, q_t).

    Returns
    -------
    M, C, K : ndarray, shape (3, 3)
        ``M = I``; C and K hold the torsion-to-vertical coupling in entry (0, 2).
    """
    c = coeffs
    damping = np.array([[c.Cz, 0.0, c.Czy], [0.0, c.Cy, 0.0], [0.0, 0.0, c.Ct]])
    stiffness = np.array([[c.Kz, 0.0, c.Kzy], [0.0, c.Ky, 0.0], [0.0, 0.0, c.Kt]])
    return np.eye(3), damping, stiffness


def rail_state_space(coeffs: RailCoefficients = STUDY_N20) -> StateSpace:
    """The 6-state rail model of Section VI.C.

    ``x = (q_z, q_z', q_y, q_y', q_t, q_t')``; ``B`` injects ``u_1..u_3`` into ``x2, x4, x6``;
    ``C`` measures ``x1, x3, x5``. The sensor-fault matrix ``F_y`` of the study is the identity
    (pass ``fault_matrix`` to :func:`simulate_observer` for another).

    Parameters
    ----------
    coeffs : RailCoefficients, optional
        Defaults to the study's N = 20 preset :data:`STUDY_N20`.

    Returns
    -------
    StateSpace
    """
    mass, damping, stiffness = rail_matrices(coeffs)
    a = np.zeros((6, 6))
    pos, vel = [0, 2, 4], [1, 3, 5]
    a[np.ix_(pos, vel)] = np.eye(3)
    a[np.ix_(vel, pos)] = -np.linalg.solve(mass, stiffness)
    a[np.ix_(vel, vel)] = -np.linalg.solve(mass, damping)
    b = np.zeros((6, 3))
    b[vel, [0, 1, 2]] = 1.0
    c = np.zeros((3, 6))
    c[[0, 1, 2], pos] = 1.0
    return StateSpace(a, b, c, state_names=("q_z", "dq_z", "q_y", "dq_y", "q_t", "dq_t"),
                      input_names=("u_z", "u_y", "u_t"), output_names=("y_z", "y_y", "y_t"))


RAIL_BLOCKS = (([0, 1], [0]), ([2, 3], [1]), ([4, 5], [2]))
"""Vertical, lateral and torsion blocks (states, outputs) of :func:`rail_state_space`."""


@dataclass(frozen=True)
class SecondOrderMotion:
    """One mode ``m q'' + c q' + k q = P`` (eqs. 16-18, 20).

    Parameters
    ----------
    name : str
    stiffness : float
        ``k`` [1/s^2 for M = 1], > 0.
    damping : float
        ``c`` [1/s for M = 1], >= 0.
    mass : float, optional
        ``m`` (1 in the study).

    Raises
    ------
    ValueError
        Non-positive stiffness or mass, or negative damping.
    """

    name: str
    stiffness: float
    damping: float
    mass: float = 1.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.stiffness) or self.stiffness <= 0:
            raise ValueError(f"stiffness must be positive, got {self.stiffness!r}")
        if not np.isfinite(self.damping) or self.damping < 0:
            raise ValueError(f"damping must be >= 0, got {self.damping!r}")
        if not np.isfinite(self.mass) or self.mass <= 0:
            raise ValueError(f"mass must be positive, got {self.mass!r}")


def rail_motions(coeffs: RailCoefficients = STUDY_N20,
                 fold_coupling: bool = False) -> dict[str, SecondOrderMotion]:
    """The vertical, lateral and torsional motions of the rail model.

    Parameters
    ----------
    coeffs : RailCoefficients, optional
    fold_coupling : bool, optional
        If True the vertical motion uses ``K_z + K_zy`` and ``C_z + C_zy``, the values of
        Fig. 2 / Section VI.A (K = 1.1891, C = 0.0713 for N = 20), i.e. the coupling term taken
        with ``q_t = q_z``. If False (default) the coupling is dropped (``q_t = 0``, the first
        subsystem of eq. 20).

    Returns
    -------
    dict of str to SecondOrderMotion
        Keys ``"vertical"``, ``"lateral"``, ``"torsion"``.
    """
    c = coeffs
    kz, cz = (c.Kz + c.Kzy, c.Cz + c.Czy) if fold_coupling else (c.Kz, c.Cz)
    return {
        "vertical": SecondOrderMotion("vertical", kz, cz),
        "lateral": SecondOrderMotion("lateral", c.Ky, c.Cy),
        "torsion": SecondOrderMotion("torsion", c.Kt, c.Ct),
    }


def damping_ratio(motion: SecondOrderMotion) -> float:
    """Damping ratio ``epsilon = c / (2 sqrt(k m))`` (Section IV.A: ``2 eps w = C``)."""
    return float(motion.damping / (2.0 * np.sqrt(motion.stiffness * motion.mass)))


def natural_frequency(motion: SecondOrderMotion) -> float:
    """Undamped natural frequency ``W = sqrt(k / m)`` [rad/s] (Section IV.A: ``w^2 = K``)."""
    return float(np.sqrt(motion.stiffness / motion.mass))


def regime(motion: SecondOrderMotion, rtol: float = 1e-9) -> str:
    """Free-motion regime: ``"undamped"``, ``"underdamped"``, ``"critically damped"`` or
    ``"overdamped"``.

    epsilon = 0: undamped; 0 < epsilon < 1: underdamped (the paper's "pseudo periodic");
    epsilon = 1 (within ``rtol``): critically damped; epsilon > 1: overdamped (the paper's
    "aperiodic", printed "a periodic"). The paper's labels of Section IV.A and VI.B are garbled
    (it calls the undamped X = 0 case "critic").
    """
    eps = damping_ratio(motion)
    if eps == 0.0:
        return "undamped"
    if abs(eps - 1.0) <= rtol:
        return "critically damped"
    return "underdamped" if eps < 1.0 else "overdamped"


def motion_transfer_function(motion: SecondOrderMotion) -> scipy.signal.TransferFunction:
    """``H(p) = 1 / (m p^2 + c p + k)`` from the modal load to the displacement.

    This is the paper's ``H_a`` (eq. 23, printed ``1/(2 eps w p + w^2 p + p^2)``, with a stray
    ``p`` on ``w^2``) and ``H_y``, ``H_t``.
    """
    return scipy.signal.TransferFunction([1.0], [motion.mass, motion.damping, motion.stiffness])


def free_response(motion: SecondOrderMotion, t: np.ndarray, q0: float = 1.0,
                  v0: float = 0.0) -> np.ndarray:
    """Closed-form free response ``q(t)`` from ``q(0) = q0``, ``q'(0) = v0`` (Fig. 2).

    Parameters
    ----------
    motion : SecondOrderMotion
    t : ndarray
        Times [s], >= 0.
    q0, v0 : float, optional
        Initial displacement and velocity.

    Returns
    -------
    ndarray, shape of ``t``
    """
    t = np.asarray(t, dtype=float)
    wn, eps = natural_frequency(motion), damping_ratio(motion)
    kind = regime(motion)
    if kind == "critically damped":
        return np.exp(-wn * t) * (q0 + (v0 + wn * q0) * t)
    if kind in ("undamped", "underdamped"):
        wd = wn * np.sqrt(1.0 - eps ** 2)
        return np.exp(-eps * wn * t) * (
            q0 * np.cos(wd * t) + (v0 + eps * wn * q0) / wd * np.sin(wd * t))
    root = wn * np.sqrt(eps ** 2 - 1.0)
    s1, s2 = -eps * wn + root, -eps * wn - root
    a1 = (v0 - s2 * q0) / (s1 - s2)
    return a1 * np.exp(s1 * t) + (q0 - a1) * np.exp(s2 * t)


def observer_from_config(cfg: Mapping) -> LuenbergerObserver:
    """Build the rail model and its observer from the ``observer`` config group.

    ``cfg.plant.coefficients`` give :class:`RailCoefficients`; ``cfg.gain.kind`` is
    ``"study"`` (the printed L, checked against ``cfg.gain.poles``), ``"place"`` (scipy pole
    placement at ``cfg.gain.poles``) or ``"block"`` (:func:`block_observer_gain` with
    ``cfg.gain.block_poles`` for vertical, lateral, torsion).

    Raises
    ------
    ValueError
        Unknown gain kind.
    """
    coeffs = RailCoefficients(**{k: float(v) for k, v in cfg["plant"]["coefficients"].items()})
    plant = rail_state_space(coeffs)
    gain_cfg = cfg["gain"]
    kind = gain_cfg["kind"]
    if kind == "study":
        return observer_from_gain(plant, STUDY_GAIN, expected_poles=list(gain_cfg["poles"]))
    if kind == "place":
        return LuenbergerObserver(plant, place_observer_gain(plant, list(gain_cfg["poles"])))
    if kind == "block":
        bp = gain_cfg["block_poles"]
        gain = block_observer_gain(plant, RAIL_BLOCKS, [list(bp["vertical"]),
                                                        list(bp["lateral"]),
                                                        list(bp["torsion"])])
        return LuenbergerObserver(plant, gain)
    raise ValueError(f"gain.kind must be 'study', 'place' or 'block', got {kind!r}")


def faults_from_config(cfg: Mapping, shape: str | None = None) -> list[SensorFault]:
    """Sensor faults of the ``observer`` config group (``cfg.faults``).

    Parameters
    ----------
    cfg : mapping
        The ``observer`` group.
    shape : {"pulse", "step"}, optional
        Overrides ``cfg.faults.shape``; pulses last ``cfg.faults.pulse_width_s``; a step fault
        starts at the first of its onsets and stays on.

    Returns
    -------
    list of SensorFault, sorted by onset

    Raises
    ------
    ValueError
        Unknown shape.
    """
    fcfg = cfg["faults"]
    shape = fcfg["shape"] if shape is None else shape
    if shape not in ("pulse", "step"):
        raise ValueError(f"shape must be 'pulse' or 'step', got {shape!r}")
    out = []
    for item in fcfg["events"]:
        onsets = sorted(float(v) for v in item["onset_s"])
        if shape == "step":
            onsets = onsets[:1]
        width = float(fcfg["pulse_width_s"]) if shape == "pulse" else None
        out += [SensorFault(int(item["output"]), float(item["amplitude"]), on, width)
                for on in onsets]
    return sorted(out, key=lambda f: f.onset_s)


def run_from_config(cfg: Mapping, gain_kind: str | None = None, shape: str | None = None,
                    ) -> tuple[LuenbergerObserver, ObserverRun, list[DetectionEvent]]:
    """Simulate the configured study case and diagnose it (Section VI.C, Figs. 8-13).

    Builds the observer (:func:`observer_from_config`, ``gain_kind`` overriding
    ``cfg.gain.kind``), the faults (:func:`faults_from_config`), simulates plant and observer
    over ``cfg.simulation`` from ``cfg.plant.initial_state`` with ``x_hat = 0``, thresholds the
    residuals with ``cfg.detection.thresholds`` and isolates each event against the signatures
    that faults of the configured amplitudes and shape produce alone (:func:`fault_signatures`).

    Returns
    -------
    observer : LuenbergerObserver
    run : ObserverRun
    events : list of DetectionEvent
    """
    check_keys(cfg, GROUP_KEYS["observer"], "observer")  # unknown keys
    if gain_kind is not None:
        cfg = {**cfg, "gain": {**cfg["gain"], "kind": gain_kind}}
    observer = observer_from_config(cfg)
    faults = faults_from_config(cfg, shape=shape)
    sim, det = cfg["simulation"], cfg["detection"]
    dt = float(sim["dt_s"])
    t = np.arange(0.0, float(sim["duration_s"]) + dt / 2, dt)
    p = observer.plant.n_outputs
    run = simulate_observer(observer, t, fault=fault_signal(faults, t, p),
                            noise_std=list(sim["noise_std"]),
                            x0=list(cfg["plant"]["initial_state"]), seed=int(sim["seed"]))
    amplitudes = np.zeros(p)
    for fault in faults:
        amplitudes[fault.output] = fault.amplitude
    thresholds = list(det["thresholds"])
    incidence = fault_signatures(observer, amplitudes, thresholds,
                                 duration_s=faults[0].duration_s if faults else None,
                                 dt_s=dt)
    fires = ResidualThresholdDetector(thresholds=thresholds).fit(run.residual).fires(
        run.residual)
    events = detect_events(t, fires, window_s=float(det["window_s"]),
                           merge_gap_s=float(det["merge_gap_s"]),
                           start_s=float(det["start_s"]), incidence=incidence)
    return observer, run, events


def _stacked_panels(n: int):
    """A figure of ``n`` panels stacked over a shared time axis (the layout of Figs. 2, 8-13)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n), sharex=True, squeeze=False)
    return fig, list(axes[:, 0])


def plot_free_responses(motions: Mapping[str, SecondOrderMotion], t: np.ndarray,
                        q0: Mapping[str, float]):
    """Free responses of the motions, one panel each (Fig. 2).

    Parameters
    ----------
    motions : mapping of str to SecondOrderMotion
        E.g. ``rail_motions(STUDY_N20, fold_coupling=True)``.
    t : ndarray
        Times [s].
    q0 : mapping of str to float
        Initial displacement of each motion (Fig. 2: 0.12, 0.01, 0.1).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _stacked_panels(len(motions))
    for ax, (name, motion) in zip(axes, motions.items()):
        ax.plot(t, free_response(motion, t, q0[name]))
        ax.set_ylabel({"vertical": "q_z", "lateral": "q_y", "torsion": "q_t"}.get(name, name))
        ax.set_title(f"{name}: K = {motion.stiffness:.4f}, C = {motion.damping:.4f}, "
                     f"eps = {damping_ratio(motion):.4f} ({regime(motion)})", fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def plot_outputs(run: ObserverRun, outputs: Sequence[int] | None = None,
                 names: Sequence[str] | None = None):
    """Measured and estimated outputs, one panel per output (Figs. 8-10).

    Returns
    -------
    matplotlib.figure.Figure
    """
    outputs = list(range(run.y.shape[1])) if outputs is None else list(outputs)
    fig, axes = _stacked_panels(len(outputs))
    for ax, i in zip(axes, outputs):
        label = names[i] if names is not None else f"Y{i + 1}"
        ax.plot(run.t, run.y[:, i], label=f"{label}r (measured)")
        ax.plot(run.t, run.y_hat[:, i], "--", label=f"{label}es (estimated)")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def plot_residuals(run: ObserverRun, thresholds: Sequence[float] | None = None,
                   outputs: Sequence[int] | None = None):
    """Residuals with their thresholds and the injected faults, one panel each
    (Figs. 11-13).

    Returns
    -------
    matplotlib.figure.Figure
    """
    outputs = list(range(run.residual.shape[1])) if outputs is None else list(outputs)
    fig, axes = _stacked_panels(len(outputs))
    for ax, i in zip(axes, outputs):
        ax.plot(run.t, run.residual[:, i], label=f"r{i + 1}")
        ax.plot(run.t, run.fault[:, i], ":", label=f"f{i + 1}")
        if thresholds is not None:
            for sign in (1, -1):
                ax.axhline(sign * thresholds[i], color="r", lw=0.8, ls="--")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


__all__ = [
    "RAIL_BLOCKS",
    "STUDY_A_OB",
    "STUDY_GAIN",
    "STUDY_N20",
    "STUDY_STATED_POLES",
    "RailCoefficients",
    "RailParameters",
    "SecondOrderMotion",
    "damping_ratio",
    "faults_from_config",
    "free_response",
    "motion_transfer_function",
    "natural_frequency",
    "observer_from_config",
    "plot_free_responses",
    "plot_outputs",
    "plot_residuals",
    "rail_coefficients",
    "rail_matrices",
    "rail_mode_shape",
    "rail_motions",
    "rail_state_space",
    "regime",
    "run_from_config",
]
