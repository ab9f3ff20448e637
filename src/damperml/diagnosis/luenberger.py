"""Luenberger-observer residuals for sensor-fault detection (eqs. 32-34 of the observer study).

For any plant given as a :class:`~damperml.lti.StateSpace` (A, B, C): the observer
(:class:`LuenbergerObserver`, gain by pole placement, block-structured or given), the plant +
observer simulation with additive sensor faults ``y = C x + F_y f`` (:func:`simulate_observer`),
the residual ``r = y - C x_hat`` and its transfer matrix (:func:`residual_transfer`), incidence
matrices and fault isolation (:func:`structural_incidence`, :func:`isolate`), and a residual
threshold detector that follows scikit-learn's estimator rules
(:class:`ResidualThresholdDetector`). The observer study's own rail model and presets are in
:mod:`damperml.diagnosis.rail_study`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from damperml.lti import StateSpace, frequency_response, is_observable, zoh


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
    phi, gam = zoh(a_joint, b_joint, dt)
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
    phi, gam = zoh(observer.error_matrix, -observer.gain @ fy, dt)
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
    phi, gam = zoh(observer.error_matrix,
                    np.hstack([plant.B - observer.gain @ plant.D, observer.gain]), dt)
    x_hat = np.zeros((t.size, plant.n_states))
    if x_hat0 is not None:
        x_hat[0] = np.asarray(x_hat0, dtype=float)
    forced = np.hstack([u, y]) @ gam.T
    phi_t = phi.T
    for k in range(t.size - 1):
        x_hat[k + 1] = x_hat[k] @ phi_t + forced[k]
    return x_hat, y - x_hat @ plant.C.T - u @ plant.D.T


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


__all__ = [
    "DetectionEvent",
    "LuenbergerObserver",
    "ObserverRun",
    "ResidualThresholdDetector",
    "SensorFault",
    "block_observer_gain",
    "detect_events",
    "estimate",
    "fault_signal",
    "fault_signatures",
    "isolable",
    "isolate",
    "observer_from_gain",
    "place_observer_gain",
    "residual_transfer",
    "simulate_observer",
    "simulate_residual",
    "structural_incidence",
]
