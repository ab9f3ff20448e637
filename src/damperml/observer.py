"""Luenberger-observer residuals for sensor-fault detection, after the railway-system study.

The observer paper (``papers/railway-observer-arfa.md``) models the rail on its sleepers with one
mode per direction (vertical ``q_z``, lateral ``q_y``, torsion ``q_t``; eqs. 1-19), writes it as a
6-state linear model (Section VI.C), and detects additive sensor faults ``y = C x + F_y f`` with
the residual ``r = y - C x_hat`` of a Luenberger observer (eqs. 32-34). This module holds:

* a linear state-space value :class:`StateSpace` and plain functions of it (poles,
  observability, frequency response);
* the rail model: coefficients from rail and sleeper parameters (:func:`rail_coefficients`,
  eqs. 4-18), the study's N = 20 preset (:data:`STUDY_N20`) and the 6-state model
  (:func:`rail_state_space`);
* one-mode analysis (:class:`SecondOrderMotion`: damping ratio, natural frequency, regime,
  transfer function, free response; Section IV and VI.A-B);
* the observer (:class:`LuenbergerObserver`, gain by pole placement, block-structured or given),
  the plant + observer simulation with sensor faults (:func:`simulate_observer`), the residual
  transfer matrix, incidence matrices and fault isolation, and a residual detector reusable for
  any plant (:class:`ResidualThresholdDetector`);
* figures like Figs. 2 and 8-13.

Any plant plugs in: the observer, the simulation, the incidence logic and the detector only use
a :class:`StateSpace` (A, B, C) and a gain. Where the paper is inconsistent the resolution is
stated in the docstring (see ``docs/observer.md`` and ``reference/observer-paper-notes.md``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

__all__ = [
    "StateSpace",
    "poles",
    "observability_matrix",
    "is_observable",
    "frequency_response",
    "RailParameters",
    "RailCoefficients",
    "STUDY_N20",
    "STUDY_GAIN",
    "STUDY_STATED_POLES",
    "STUDY_A_OB",
    "rail_mode_shape",
    "rail_coefficients",
    "rail_matrices",
    "rail_state_space",
    "RAIL_BLOCKS",
    "SecondOrderMotion",
    "rail_motions",
    "damping_ratio",
    "natural_frequency",
    "regime",
    "motion_transfer_function",
    "free_response",
    "LuenbergerObserver",
    "place_observer_gain",
    "block_observer_gain",
    "observer_from_gain",
    "residual_transfer",
    "SensorFault",
    "fault_signal",
    "ObserverRun",
    "simulate_observer",
    "simulate_residual",
    "estimate",
    "structural_incidence",
    "fault_signatures",
    "isolate",
    "isolable",
    "DetectionEvent",
    "detect_events",
    "ResidualThresholdDetector",
    "observer_from_config",
    "faults_from_config",
    "run_from_config",
    "plot_free_responses",
    "plot_outputs",
    "plot_residuals",
]


# --------------------------------------------------------------------------------------------
# State-space value and analyses
# --------------------------------------------------------------------------------------------


def _names(names: Sequence[str] | None, n: int, prefix: str, arg: str) -> tuple[str, ...]:
    if names is None:
        return tuple(f"{prefix}{i + 1}" for i in range(n))
    names = tuple(str(s) for s in names)
    if len(names) != n:
        raise ValueError(f"{arg} must have {n} names, got {len(names)}: {names!r}")
    return names


@dataclass(frozen=True, eq=False)
class StateSpace:
    """A continuous-time linear model ``x' = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix [1/s].
    B : array_like, shape (n, m)
        Input matrix.
    C : array_like, shape (p, n)
        Output matrix.
    D : array_like, shape (p, m), optional
        Feedthrough; zeros if omitted.
    state_names, input_names, output_names : sequence of str, optional
        Names (``x1``..., ``u1``..., ``y1``... if omitted).

    Raises
    ------
    ValueError
        Non-finite entries or inconsistent shapes (the message names the matrix).

    Examples
    --------
    >>> sys = StateSpace([[0, 1], [-4, -0.4]], [[0], [1]], [[1, 0]])
    >>> sys.n_states, sys.n_inputs, sys.n_outputs
    (2, 1, 1)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray | None = None
    state_names: Sequence[str] | None = None
    input_names: Sequence[str] | None = None
    output_names: Sequence[str] | None = None

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        B = np.asarray(self.B, dtype=float)
        C = np.atleast_2d(np.asarray(self.C, dtype=float))
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"A must be square, got shape {A.shape}")
        n = A.shape[0]
        B = B.reshape(n, -1) if B.ndim < 2 else B
        if B.shape[0] != n:
            raise ValueError(f"B must have {n} rows, got shape {B.shape}")
        if C.shape[1] != n:
            raise ValueError(f"C must have {n} columns, got shape {C.shape}")
        D = np.zeros((C.shape[0], B.shape[1])) if self.D is None else np.atleast_2d(
            np.asarray(self.D, dtype=float))
        if D.shape != (C.shape[0], B.shape[1]):
            raise ValueError(f"D must have shape {(C.shape[0], B.shape[1])}, got {D.shape}")
        for name, mat in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(mat)):
                raise ValueError(f"{name} has non-finite entries")
            mat.setflags(write=False)
            object.__setattr__(self, name, mat)
        object.__setattr__(self, "state_names", _names(self.state_names, n, "x", "state_names"))
        object.__setattr__(self, "input_names",
                           _names(self.input_names, B.shape[1], "u", "input_names"))
        object.__setattr__(self, "output_names",
                           _names(self.output_names, C.shape[0], "y", "output_names"))

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs m."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs p."""
        return self.C.shape[0]


def poles(sys: StateSpace) -> np.ndarray:
    """Eigenvalues of ``A`` [1/s], sorted by real part then imaginary part.

    Parameters
    ----------
    sys : StateSpace

    Returns
    -------
    ndarray of complex, shape (n,)
    """
    ev = np.linalg.eigvals(sys.A)
    return ev[np.lexsort((ev.imag, ev.real))]


def observability_matrix(sys: StateSpace) -> np.ndarray:
    """Observability matrix ``[C; C A; ...; C A^(n-1)]``, shape (n p, n)."""
    blocks, row = [], sys.C
    for _ in range(sys.n_states):
        blocks.append(row)
        row = row @ sys.A
    return np.vstack(blocks)


def is_observable(sys: StateSpace) -> bool:
    """True if (A, C) is observable (the observability matrix has rank n)."""
    return bool(np.linalg.matrix_rank(observability_matrix(sys)) == sys.n_states)


def frequency_response(sys: StateSpace, s: complex | Sequence[complex]) -> np.ndarray:
    """Transfer matrix ``G(s) = C (s I - A)^-1 B + D`` at the Laplace points ``s``.

    Parameters
    ----------
    sys : StateSpace
    s : complex or sequence of complex
        Laplace variable [1/s]; ``1j * omega`` for the frequency response.

    Returns
    -------
    ndarray of complex, shape (len(s), p, m)
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    eye = np.eye(sys.n_states)
    return np.stack([sys.C @ np.linalg.solve(si * eye - sys.A, sys.B) + sys.D for si in s])


# --------------------------------------------------------------------------------------------
# Rail model of the study (eqs. 4-19, Section VI.C)
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# One-mode analysis (Section IV, VI.A-B)
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Luenberger observer (eqs. 32-34, Section VI.C)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LuenbergerObserver:
    """Observer ``x_hat' = A x_hat + B u + L (y - y_hat)``, ``y_hat = C x_hat + D u`` (eq. 33).

    Parameters
    ----------
    plant : StateSpace
        Any linear plant (A, B, C, D) with known input ``u``; a feedthrough ``D`` (e.g.
        accelerations as outputs) is subtracted with ``u``, so it cancels in the residual.
    gain : array_like, shape (n, p)
        Observer gain ``L``.

    Raises
    ------
    ValueError
        Wrong gain shape, or ``A - L C`` not Hurwitz (the estimation error would not
        converge).
    """

    plant: StateSpace
    gain: np.ndarray

    def __post_init__(self) -> None:
        gain = np.asarray(self.gain, dtype=float)
        n, p = self.plant.n_states, self.plant.n_outputs
        if gain.shape != (n, p):
            raise ValueError(f"gain must have shape {(n, p)}, got {gain.shape}")
        gain = gain.copy()
        gain.setflags(write=False)
        object.__setattr__(self, "gain", gain)
        if np.max(np.linalg.eigvals(self.error_matrix).real) >= 0:
            raise ValueError(f"gain gives unstable A - L C, poles {self.poles().tolist()}")

    @property
    def error_matrix(self) -> np.ndarray:
        """``A - L C``, the estimation-error dynamics (the paper's ``A_ob``)."""
        return self.plant.A - self.gain @ self.plant.C

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A - L C``, sorted by real part then imaginary part."""
        ev = np.linalg.eigvals(self.error_matrix)
        return ev[np.lexsort((ev.imag, ev.real))]

    def residuals(self, t: np.ndarray, y: np.ndarray, u: np.ndarray | None = None,
                  x_hat0: Sequence[float] | None = None) -> np.ndarray:
        """Residuals ``r = y - C x_hat - D u`` of measured data, shape (T, p).

        The residual-generator interface a detector consumes (:func:`estimate` does the
        work); any other generator (a Kalman filter, an observer bank) provides the same
        ``residuals(t, y, u)`` method.
        """
        return estimate(self, t, y, u=u, x_hat0=x_hat0)[1]


def _check_poles(poles_: Sequence[complex], n: int) -> np.ndarray:
    p = np.asarray(poles_, dtype=complex).ravel()
    if p.size != n:
        raise ValueError(f"poles must have {n} entries, got {p.size}: {p.tolist()}")
    if np.any(p.real >= 0):
        raise ValueError(f"poles must have negative real parts, got {p.tolist()}")
    return p


def place_observer_gain(plant: StateSpace, poles_: Sequence[complex]) -> np.ndarray:
    """Observer gain placing ``eig(A - L C)`` at ``poles_`` (``scipy.signal.place_poles`` on
    the dual pair ``(A^T, C^T)``).

    With several outputs L is not unique; this gives scipy's robust choice, not the study's L.

    Parameters
    ----------
    plant : StateSpace
    poles_ : sequence of complex, length n
        Desired poles [1/s], negative real parts; a pole may repeat at most p times.

    Returns
    -------
    ndarray, shape (n, p)

    Raises
    ------
    ValueError
        Wrong number of poles, poles not in the left half-plane, or (A, C) unobservable.
    """
    p = _check_poles(poles_, plant.n_states)
    if not is_observable(plant):
        raise ValueError("plant (A, C) is not observable")
    result = scipy.signal.place_poles(plant.A.T, plant.C.T, p)
    return np.real_if_close(result.gain_matrix.T)


def block_observer_gain(plant: StateSpace, blocks: Sequence[tuple[Sequence[int], Sequence[int]]],
                        poles_: Sequence[Sequence[complex]]) -> np.ndarray:
    """Block-structured gain: each block's outputs correct only that block's states.

    For the rail model, blocks ``([0, 1], [0])``, ``([2, 3], [1])``, ``([4, 5], [2])`` keep the
    vertical, lateral and torsional estimates separate. If the plant is block upper-triangular
    in that order (as the rail model is: torsion drives vertical through ``K_zy``, ``C_zy``),
    ``eig(A - L C)`` is the union of the block poles, which is checked.

    Parameters
    ----------
    plant : StateSpace
    blocks : sequence of (state indices, output indices)
    poles_ : sequence of sequences of complex
        Poles of each block, as many as its states.

    Returns
    -------
    ndarray, shape (n, p)

    Raises
    ------
    ValueError
        Blocks of wrong size or overlapping, or the assembled gain misses the requested poles
        (the plant is not block-triangular in the given order).
    """
    if len(blocks) != len(poles_):
        raise ValueError(f"poles_ must have one entry per block ({len(blocks)}), got "
                         f"{len(poles_)}")
    gain = np.zeros((plant.n_states, plant.n_outputs))
    seen_states: set[int] = set()
    for (states, outputs), block_poles in zip(blocks, poles_):
        states, outputs = list(states), list(outputs)
        if seen_states & set(states):
            raise ValueError(f"blocks overlap in states {sorted(seen_states & set(states))}")
        seen_states |= set(states)
        sub = StateSpace(plant.A[np.ix_(states, states)], np.zeros((len(states), 1)),
                         plant.C[np.ix_(outputs, states)])
        gain[np.ix_(states, outputs)] = place_observer_gain(sub, block_poles)
    wanted = np.sort_complex(np.concatenate([np.asarray(b, dtype=complex) for b in poles_]))
    got = np.sort_complex(np.linalg.eigvals(plant.A - gain @ plant.C))
    if wanted.size != plant.n_states or not np.allclose(got, wanted, atol=1e-6 * (
            1 + np.abs(wanted).max())):
        raise ValueError(f"block gain gives poles {got.tolist()}, not {wanted.tolist()}: the "
                         "blocks must cover all states of a block-triangular plant")
    return gain


def observer_from_gain(plant: StateSpace, gain: np.ndarray,
                       expected_poles: Sequence[complex] | None = None,
                       atol: float = 1e-3) -> LuenbergerObserver:
    """Observer with a given gain (e.g. :data:`STUDY_GAIN`), optionally checking its poles.

    Parameters
    ----------
    plant : StateSpace
    gain : array_like, shape (n, p)
    expected_poles : sequence of complex, optional
        If given, ``eig(A - L C)`` must match them (as multisets) within ``atol``.
    atol : float, optional

    Returns
    -------
    LuenbergerObserver

    Raises
    ------
    ValueError
        The gain does not place the expected poles (e.g. the study's L with its stated poles
        :data:`STUDY_STATED_POLES`).
    """
    obs = LuenbergerObserver(plant, gain)
    if expected_poles is not None:
        want = np.sort_complex(np.asarray(expected_poles, dtype=complex))
        got = np.sort_complex(np.linalg.eigvals(obs.error_matrix))
        if want.size != got.size or np.max(np.abs(want - got)) > atol:
            raise ValueError(f"expected_poles {want.real.tolist()} do not match "
                             f"eig(A - L C) = {np.round(got, 6).tolist()}")
    return obs


def residual_transfer(observer: LuenbergerObserver, s: complex | Sequence[complex],
                      fault_matrix: np.ndarray | None = None) -> np.ndarray:
    """Transfer matrix from sensor faults to residuals, ``G_r(s) = [I + C (sI - A)^-1 L]^-1 F_y``.

    From ``e' = (A - L C) e - L F_y f`` and ``r = C e + F_y f`` (eqs. 32-34 with ``F_x = 0``,
    ``d = 0``): ``G_r = F_y - C (sI - A + L C)^-1 L F_y``, which the matrix-inversion lemma
    turns into the form above. ``u`` cancels.

    Parameters
    ----------
    observer : LuenbergerObserver
    s : complex or sequence of complex
    fault_matrix : ndarray, shape (p, q), optional
        ``F_y``; identity if omitted.

    Returns
    -------
    ndarray of complex, shape (len(s), p, q)
    """
    plant = observer.plant
    fy = np.eye(plant.n_outputs) if fault_matrix is None else np.asarray(fault_matrix, float)
    open_loop = frequency_response(StateSpace(plant.A, observer.gain, plant.C), s)
    eye = np.eye(plant.n_outputs)
    return np.stack([np.linalg.solve(eye + g, fy) for g in open_loop])


# --------------------------------------------------------------------------------------------
# Faults and simulation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorFault:
    """An additive sensor fault on one output (Section VI.C).

    Parameters
    ----------
    output : int
        Index of the faulty output (0-based).
    amplitude : float
        Fault value added to the measurement.
    onset_s : float
        Start time [s].
    duration_s : float or None, optional
        Pulse length [s]; None for a step that stays on. The study prints faults "at t = 500 s"
        without a length; the default configuration uses 0.1 s pulses.

    Raises
    ------
    ValueError
        Negative output index or onset, non-positive duration.
    """

    output: int
    amplitude: float
    onset_s: float
    duration_s: float | None = None

    def __post_init__(self) -> None:
        if int(self.output) != self.output or self.output < 0:
            raise ValueError(f"output must be a non-negative integer, got {self.output!r}")
        if not np.isfinite(self.onset_s) or self.onset_s < 0:
            raise ValueError(f"onset_s must be >= 0, got {self.onset_s!r}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"duration_s must be positive or None, got {self.duration_s!r}")


def fault_signal(faults: Sequence[SensorFault], t: np.ndarray, n_outputs: int) -> np.ndarray:
    """Sampled fault vector ``f(t)``, shape (len(t), n_outputs); overlapping faults add.

    A fault is on for ``onset_s <= t < onset_s + duration_s`` (half a sample of tolerance, so
    grid-aligned pulses last exactly their duration).

    Raises
    ------
    ValueError
        A fault on an output index >= ``n_outputs``.
    """
    t = np.asarray(t, dtype=float)
    half = 0.5 * (t[1] - t[0]) if t.size > 1 else 0.0
    f = np.zeros((t.size, n_outputs))
    for fault in faults:
        if fault.output >= n_outputs:
            raise ValueError(f"fault output {fault.output} >= n_outputs {n_outputs}")
        on = t >= fault.onset_s - half
        if fault.duration_s is not None:
            on &= t < fault.onset_s + fault.duration_s - half
        f[on, fault.output] += fault.amplitude
    return f


@dataclass(frozen=True, eq=False)
class ObserverRun:
    """Result of :func:`simulate_observer`; arrays are indexed by time first.

    Attributes
    ----------
    t : ndarray, shape (T,)
    x, x_hat : ndarray, shape (T, n)
        Plant state and its estimate.
    y, y_hat : ndarray, shape (T, p)
        Measured output (with faults and noise) and estimated output ``C x_hat + D u``.
    residual : ndarray, shape (T, p)
        ``r = y - y_hat``.
    fault, noise : ndarray, shape (T, p)
        The additive sensor fault ``F_y f`` and the measurement noise.
    """

    t: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray
    y: np.ndarray
    y_hat: np.ndarray
    residual: np.ndarray
    fault: np.ndarray
    noise: np.ndarray


def _uniform_step(t: np.ndarray) -> float:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D array of at least 2 times, got shape {t.shape}")
    dt = np.diff(t)
    if np.any(dt <= 0) or np.ptp(dt) > 1e-9 * max(1.0, abs(t[-1])):
        raise ValueError("t must be uniformly spaced and increasing")
    return float(dt.mean())


def _zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


def _inputs(value: np.ndarray | None, t: np.ndarray, width: int, name: str) -> np.ndarray:
    if value is None:
        return np.zeros((t.size, width))
    value = np.asarray(value, dtype=float)
    if value.shape != (t.size, width):
        raise ValueError(f"{name} must have shape {(t.size, width)}, got {value.shape}")
    return value


def simulate_observer(observer: LuenbergerObserver, t: np.ndarray,
                      u: np.ndarray | None = None, fault: np.ndarray | None = None,
                      noise_std: float | Sequence[float] | None = None,
                      x0: Sequence[float] | None = None, x_hat0: Sequence[float] | None = None,
                      fault_matrix: np.ndarray | None = None,
                      seed: int | None = None) -> ObserverRun:
    """Simulate plant and observer with additive sensor faults (eq. 32 with ``F_x = 0``,
    ``d = 0``; eq. 33).

    ``x' = A x + B u``, ``y = C x + D u + F_y f + v``,
    ``x_hat' = A x_hat + B u + L (y - C x_hat - D u)``.
    Exact zero-order-hold discretisation of the joint (plant, observer) system: inputs, faults
    and noise are held constant over each step, so the result is exact for grid-aligned
    pulses and steps, whatever the step.

    Parameters
    ----------
    observer : LuenbergerObserver
    t : ndarray, shape (T,)
        Uniform time grid [s].
    u : ndarray, shape (T, m), optional
        Known input; zero if omitted.
    fault : ndarray, shape (T, q), optional
        Fault ``f(t)`` (e.g. from :func:`fault_signal`); zero if omitted.
    noise_std : float or sequence of p floats, optional
        Standard deviation of white measurement noise per output, held per sample.
    x0, x_hat0 : sequence of float, optional
        Initial plant state and estimate; zeros if omitted.
    fault_matrix : ndarray, shape (p, q), optional
        ``F_y``; identity if omitted.
    seed : int, optional
        Seed of the noise generator.

    Returns
    -------
    ObserverRun

    Raises
    ------
    ValueError
        Non-uniform ``t``, wrongly shaped inputs, negative ``noise_std``.
    """
    plant = observer.plant
    n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
    dt = _uniform_step(t)
    t = np.asarray(t, dtype=float)
    fy = np.eye(p) if fault_matrix is None else np.asarray(fault_matrix, dtype=float)
    if fy.ndim != 2 or fy.shape[0] != p:
        raise ValueError(f"fault_matrix must have {p} rows, got shape {fy.shape}")
    u = _inputs(u, t, m, "u")
    f = _inputs(fault, t, fy.shape[1], "fault")
    std = np.zeros(p) if noise_std is None else np.broadcast_to(
        np.asarray(noise_std, dtype=float), (p,))
    if np.any(std < 0) or np.any(~np.isfinite(std)):
        raise ValueError(f"noise_std must be >= 0, got {std.tolist()}")
    noise = np.random.default_rng(seed).standard_normal((t.size, p)) * std
    sensor = f @ fy.T + noise  # everything that enters y besides C x
    a, b, c, gain = plant.A, plant.B, plant.C, observer.gain
    a_joint = np.block([[a, np.zeros((n, n))], [gain @ c, a - gain @ c]])
    b_joint = np.block([[b, np.zeros((n, p))], [b, gain]])
    phi, gam = _zoh(a_joint, b_joint, dt)
    z = np.zeros((t.size, 2 * n))
    z[0, :n] = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    z[0, n:] = np.zeros(n) if x_hat0 is None else np.asarray(x_hat0, dtype=float)
    w = np.hstack([u, sensor])
    forced = w @ gam.T
    phi_t = phi.T
    for k in range(t.size - 1):
        z[k + 1] = z[k] @ phi_t + forced[k]
    x, x_hat = z[:, :n], z[:, n:]
    # D u enters y and y_hat alike, so the observer states above do not see it
    y = x @ c.T + u @ plant.D.T + sensor
    y_hat = x_hat @ c.T + u @ plant.D.T
    return ObserverRun(t=t, x=x, x_hat=x_hat, y=y, y_hat=y_hat, residual=y - y_hat,
                       fault=f @ fy.T, noise=noise)


def simulate_residual(observer: LuenbergerObserver, t: np.ndarray, fault: np.ndarray,
                      fault_matrix: np.ndarray | None = None,
                      e0: Sequence[float] | None = None) -> np.ndarray:
    """Residual alone from the error dynamics ``e' = (A - L C) e - L F_y f``,
    ``r = C e + F_y f`` (no plant needed: ``u`` and ``x`` cancel).

    Parameters
    ----------
    observer : LuenbergerObserver
    t : ndarray, shape (T,), uniform
    fault : ndarray, shape (T, q)
    fault_matrix : ndarray, shape (p, q), optional
    e0 : sequence of float, optional
        Initial estimation error ``x - x_hat``; zero if omitted.

    Returns
    -------
    ndarray, shape (T, p)
    """
    plant = observer.plant
    dt = _uniform_step(t)
    fy = np.eye(plant.n_outputs) if fault_matrix is None else np.asarray(fault_matrix, float)
    f = _inputs(fault, np.asarray(t), fy.shape[1], "fault")
    phi, gam = _zoh(observer.error_matrix, -observer.gain @ fy, dt)
    e = np.zeros((f.shape[0], plant.n_states))
    if e0 is not None:
        e[0] = np.asarray(e0, dtype=float)
    forced = f @ gam.T
    for k in range(f.shape[0] - 1):
        e[k + 1] = phi @ e[k] + forced[k]
    return e @ plant.C.T + f @ fy.T


def estimate(observer: LuenbergerObserver, t: np.ndarray, y: np.ndarray,
             u: np.ndarray | None = None, x_hat0: Sequence[float] | None = None,
             ) -> tuple[np.ndarray, np.ndarray]:
    """Run the observer on measured outputs only (eq. 33): state estimate and residual.

    ``y`` and ``u`` are held constant over each step (zero-order hold), the way sampled
    measurements arrive; only what is measured goes in, not the plant state or the faults.

    Parameters
    ----------
    observer : LuenbergerObserver
    t : ndarray, shape (T,), uniform [s]
    y : ndarray, shape (T, p)
        Measured outputs.
    u : ndarray, shape (T, m), optional
        Known inputs; zero if omitted.
    x_hat0 : sequence of float, optional
        Initial estimate; zero if omitted.

    Returns
    -------
    x_hat : ndarray, shape (T, n)
    residual : ndarray, shape (T, p)
        ``y - C x_hat - D u``.
    """
    plant = observer.plant
    dt = _uniform_step(t)
    t = np.asarray(t, dtype=float)
    y = _inputs(y, t, plant.n_outputs, "y")
    u = _inputs(u, t, plant.n_inputs, "u")
    phi, gam = _zoh(observer.error_matrix,
                    np.hstack([plant.B - observer.gain @ plant.D, observer.gain]), dt)
    x_hat = np.zeros((t.size, plant.n_states))
    if x_hat0 is not None:
        x_hat[0] = np.asarray(x_hat0, dtype=float)
    forced = np.hstack([u, y]) @ gam.T
    phi_t = phi.T
    for k in range(t.size - 1):
        x_hat[k + 1] = x_hat[k] @ phi_t + forced[k]
    return x_hat, y - x_hat @ plant.C.T - u @ plant.D.T


# --------------------------------------------------------------------------------------------
# Detection and isolation
# --------------------------------------------------------------------------------------------


def structural_incidence(observer: LuenbergerObserver, fault_matrix: np.ndarray | None = None,
                         rtol: float = 1e-9) -> np.ndarray:
    """Which residual can respond to which fault: entry (i, j) is 1 unless ``G_r[i, j](s)`` is
    identically zero.

    Uses the Markov parameters of the residual system, ``F_y`` and ``-C (A - L C)^k L F_y``
    for ``k = 0..n-1`` (a transfer function is zero iff its first n Markov parameters are).

    Parameters
    ----------
    observer : LuenbergerObserver
    fault_matrix : ndarray, shape (p, q), optional
    rtol : float, optional
        An entry of the k-th Markov parameter counts as zero below ``rtol`` times the bound
        ``||C|| ||A - L C||^k ||L F_y||`` on it (rounding noise, not structure).

    Returns
    -------
    ndarray of int, shape (p, q)
    """
    plant = observer.plant
    fy = np.eye(plant.n_outputs) if fault_matrix is None else np.asarray(fault_matrix, float)
    incidence = np.abs(fy) > rtol * max(np.abs(fy).max(), 1e-300)
    power = -observer.gain @ fy
    norm_c, norm_a = np.linalg.norm(plant.C, 2), np.linalg.norm(observer.error_matrix, 2)
    bound = norm_c * np.linalg.norm(power, 2)
    for _ in range(plant.n_states):
        incidence |= np.abs(plant.C @ power) > rtol * max(bound, 1e-300)
        power = observer.error_matrix @ power
        bound *= norm_a
    return incidence.astype(int)


def fault_signatures(observer: LuenbergerObserver, amplitudes: Sequence[float],
                     thresholds: Sequence[float], duration_s: float | None = None,
                     horizon_s: float = 20.0, dt_s: float = 0.01,
                     fault_matrix: np.ndarray | None = None) -> np.ndarray:
    """Which residuals cross their threshold when each fault acts alone.

    Column j is the signature of fault j: residual i fires if ``max |r_i| > thresholds[i]``
    within ``horizon_s`` of the onset of fault j with amplitude ``amplitudes[j]`` (a step if
    ``duration_s`` is None, else a pulse), from zero estimation error.

    Returns
    -------
    ndarray of int, shape (p, q)
    """
    plant = observer.plant
    fy = np.eye(plant.n_outputs) if fault_matrix is None else np.asarray(fault_matrix, float)
    thr = np.asarray(thresholds, dtype=float)
    amps = np.asarray(amplitudes, dtype=float)
    if thr.shape != (plant.n_outputs,):
        raise ValueError(f"thresholds must have {plant.n_outputs} entries, got {thr.shape}")
    if amps.shape != (fy.shape[1],):
        raise ValueError(f"amplitudes must have {fy.shape[1]} entries, got {amps.shape}")
    t = np.arange(0.0, horizon_s + dt_s / 2, dt_s)
    sig = np.zeros((plant.n_outputs, fy.shape[1]), dtype=int)
    for j, amp in enumerate(amps):
        f = fault_signal([SensorFault(j, amp, 0.0, duration_s)], t, fy.shape[1])
        r = simulate_residual(observer, t, f, fault_matrix=fy)
        sig[:, j] = np.max(np.abs(r), axis=0) > thr
    return sig


def isolate(signature: Sequence[int], incidence: np.ndarray) -> list[int]:
    """Faults whose incidence column equals the observed signature (incidence logic).

    Parameters
    ----------
    signature : sequence of int or bool, length p
        Which residuals fired.
    incidence : ndarray, shape (p, q)
        Expected signature of each fault (e.g. :func:`structural_incidence`).

    Returns
    -------
    list of int
        Candidate fault indices: one entry means the fault is isolated, none means the
        signature matches no single fault, several mean the faults cannot be told apart.
    """
    sig = np.asarray(signature, dtype=bool).ravel()
    inc = np.asarray(incidence, dtype=bool)
    if inc.ndim != 2 or inc.shape[0] != sig.size:
        raise ValueError(f"incidence must have {sig.size} rows, got shape {inc.shape}")
    return [j for j in range(inc.shape[1]) if np.array_equal(inc[:, j], sig)]


def isolable(incidence: np.ndarray) -> np.ndarray:
    """Which faults incidence logic can isolate: those whose column is non-zero and differs
    from every other column.

    Parameters
    ----------
    incidence : ndarray, shape (p, q)

    Returns
    -------
    ndarray of bool, shape (q,)
    """
    inc = np.asarray(incidence, dtype=bool)
    if inc.ndim != 2:
        raise ValueError(f"incidence must be 2-D, got shape {inc.shape}")
    return np.array([inc[:, j].any() and len(isolate(inc[:, j], inc)) == 1
                     for j in range(inc.shape[1])])


@dataclass(frozen=True)
class DetectionEvent:
    """A detected fault episode: onset [s], end [s] and which residuals fired (signature)
    in the isolation window after the onset; ``candidates`` from :func:`isolate` when an
    incidence matrix was given."""

    onset_s: float
    end_s: float
    signature: tuple[int, ...]
    candidates: tuple[int, ...] = field(default=())


def detect_events(t: np.ndarray, fires: np.ndarray, window_s: float | None = 1.0,
                  merge_gap_s: float = 1.0, start_s: float = 0.0,
                  incidence: np.ndarray | None = None) -> list[DetectionEvent]:
    """Group threshold crossings into episodes and record which residuals fired.

    An episode starts at the first firing sample after ``start_s`` and lasts while firing
    samples follow each other within ``merge_gap_s``; its signature is the set of residuals
    that fire within ``window_s`` of the onset.

    Parameters
    ----------
    t : ndarray, shape (T,)
    fires : ndarray of bool, shape (T, p)
        E.g. :meth:`ResidualThresholdDetector.fires`.
    window_s : float or None, optional
        Isolation window after the onset [s]; None for the whole episode. It must cover the
        slowest cross-coupling the incidence matrix expects (a step in f3 reaches r1 of the
        block-structured rail observer after 1.4 s).
    merge_gap_s, start_s : float, optional
        Largest gap inside an episode, and the time before which crossings are ignored
        (observer start-up transient) [s].
    incidence : ndarray, shape (p, q), optional
        If given, each event's candidates are ``isolate(signature, incidence)``.

    Returns
    -------
    list of DetectionEvent
    """
    t = np.asarray(t, dtype=float)
    fires = np.asarray(fires, dtype=bool)
    if fires.ndim != 2 or fires.shape[0] != t.size:
        raise ValueError(f"fires must have shape (len(t), p), got {fires.shape}")
    any_fire = fires.any(axis=1) & (t >= start_s)
    idx = np.flatnonzero(any_fire)
    events: list[DetectionEvent] = []
    if idx.size == 0:
        return events
    splits = np.flatnonzero(np.diff(t[idx]) > merge_gap_s) + 1
    for group in np.split(idx, splits):
        onset, end = t[group[0]], t[group[-1]]
        stop = end if window_s is None else onset + window_s
        in_window = (t >= onset) & (t <= stop)
        signature = tuple(int(v) for v in fires[in_window].any(axis=0))
        cands = tuple(isolate(signature, incidence)) if incidence is not None else ()
        events.append(DetectionEvent(float(onset), float(end), signature, cands))
    return events


class ResidualThresholdDetector:
    """Threshold detector on residuals of any model-based generator (observer, filter bank).

    ``fit`` learns one threshold per residual from nominal (fault-free) residuals as
    ``margin * quantile(|r|)``, unless fixed ``thresholds`` are given; ``score`` is
    ``|r| / threshold`` (> 1 fires).

    Parameters
    ----------
    thresholds : sequence of float, optional
        Fixed thresholds (then ``fit`` only checks the residual count).
    quantile : float, optional
        Quantile of ``|r|`` on nominal data, in (0, 1] (1 = maximum).
    margin : float, optional
        Factor >= 1 on that quantile.

    Attributes
    ----------
    thresholds_ : ndarray, shape (p,)
        After ``fit``.

    Examples
    --------
    >>> det = ResidualThresholdDetector(quantile=1.0, margin=2.0).fit(np.array([[0.1], [-0.2]]))
    >>> det.thresholds_.tolist()
    [0.4]
    """

    def __init__(self, thresholds: Sequence[float] | None = None, quantile: float = 1.0,
                 margin: float = 1.5) -> None:
        self.thresholds = thresholds
        self.quantile = quantile
        self.margin = margin

    def fit(self, residuals: np.ndarray) -> ResidualThresholdDetector:
        """Learn thresholds from nominal residuals, shape (T, p). Returns self.

        Raises
        ------
        ValueError
            Bad ``quantile`` or ``margin``, empty or non-finite residuals, thresholds of the
            wrong length or not positive.
        """
        r = np.asarray(residuals, dtype=float)
        if r.ndim != 2 or r.shape[0] == 0 or not np.all(np.isfinite(r)):
            raise ValueError(f"residuals must be a finite (T, p) array, got shape {r.shape}")
        if not 0 < self.quantile <= 1:
            raise ValueError(f"quantile must be in (0, 1], got {self.quantile!r}")
        if not self.margin >= 1:
            raise ValueError(f"margin must be >= 1, got {self.margin!r}")
        if self.thresholds is not None:
            thr = np.asarray(self.thresholds, dtype=float).ravel()
            if thr.shape != (r.shape[1],):
                raise ValueError(f"thresholds must have {r.shape[1]} entries, got {thr.size}")
        else:
            thr = self.margin * np.quantile(np.abs(r), self.quantile, axis=0)
        if np.any(~(thr > 0)):
            raise ValueError(f"thresholds must be positive, got {thr.tolist()}")
        self.thresholds_ = thr
        return self

    def score(self, residuals: np.ndarray) -> np.ndarray:
        """``|r| / thresholds_``, shape (T, p); > 1 means the residual fires."""
        if not hasattr(self, "thresholds_"):
            raise ValueError("detector is not fitted: call fit first")
        r = np.asarray(residuals, dtype=float)
        if r.ndim != 2 or r.shape[1] != self.thresholds_.size:
            raise ValueError(f"residuals must have shape (T, {self.thresholds_.size}), got "
                             f"{r.shape}")
        return np.abs(r) / self.thresholds_

    def fires(self, residuals: np.ndarray) -> np.ndarray:
        """Boolean (T, p): which residual exceeds its threshold at each sample."""
        return self.score(residuals) > 1.0


# --------------------------------------------------------------------------------------------
# Configuration (conf/observer/*.yaml)
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Figures (Figs. 2, 8-13)
# --------------------------------------------------------------------------------------------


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
