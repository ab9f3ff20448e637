"""Linear time-invariant systems: a state-space value and plain functions of it.

:class:`StateSpace` (A, B, C, D with named states, inputs and outputs) is the one form of every
linear model in damperml (the observer study's rail, the coach filter models); analyses are
functions of it: :func:`poles`, :func:`observability_matrix`, :func:`is_observable`,
:func:`frequency_response`. Modelled on python-control and ``scipy.signal``.

The exact discretisations of ``x' = A x + ...`` over a step are here too, each one block
matrix exponential (Van Loan 1978): :func:`zoh` (inputs held over the step: the observer
study), :func:`van_loan` (white process noise: the Kalman-filter bank's ``Qd``) and
:func:`hold_integrals` (inputs polynomial over the step: the coach simulator's first-order
hold and its exponential time-differencing schemes).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import math

import numpy as np
import scipy.linalg

__all__ = [
    "StateSpace",
    "poles",
    "observability_matrix",
    "is_observable",
    "frequency_response",
    "hold_integrals",
    "van_loan",
    "zoh",
]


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


# -- discretisation ------------------------------------------------------------------------
#
# Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC 23 (1978): the
# integrals of e^{A t} against polynomials or against e^{A' t} are blocks of the exponential of
# one block-triangular matrix, so each discretisation below is a single scipy.linalg.expm.


def _step(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt_s = {dt!r} must be a finite step > 0 [s]")
    return dt


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``x' = A x + B u`` (u constant over the step).

    ``x(t + dt) = Phi x(t) + Gamma u(t)`` with ``Phi = e^{A dt}`` and
    ``Gamma = int_0^dt e^{A s} ds B``, the blocks of
    ``expm([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]]``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix [1/s].
    B : ndarray, shape (n, m)
        Input matrix.
    dt : float
        Step [s], > 0.

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, m)

    Examples
    --------
    >>> phi, gamma = zoh([[-2.0]], [[1.0]], 0.5)       # e^{-1}, (1 - e^{-1}) / 2
    >>> round(float(phi[0, 0]), 6), round(float(gamma[0, 0]), 6)
    (0.367879, 0.31606)
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = scipy.linalg.expm(block * _step(dt))
    return e[:n, :n], e[:n, n:]


def van_loan(A: np.ndarray, BQB: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of ``x' = A x + w``, white noise ``E[w(t) w(s)'] = BQB delta(t - s)``.

    ``x_{k+1} = Phi x_k + w_k`` with ``Phi = e^{A dt}`` and ``E[w_k w_k'] = Qd =
    int_0^dt e^{A s} BQB e^{A' s} ds``. Van Loan (1978): ``expm([[-A, BQB], [0, A']] dt) =
    [[F11, F12], [0, F22]]`` has ``F22 = Phi'`` and ``F12 = Phi^-1 Qd``, so ``Qd = F22' F12``
    (symmetrised against rounding). ``Qd`` is linear in ``BQB``: noise sources may be
    discretised one by one and scaled afterwards.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix [1/s].
    BQB : ndarray, shape (n, n)
        Noise intensity in state coordinates ``B Q B'`` [state^2 / s].
    dt : float
        Sampling interval [s], > 0.

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Qd : ndarray, shape (n, n)
        Symmetric [state^2].

    Examples
    --------
    >>> phi, qd = van_loan([[-1.0]], [[2.0]], 0.5)      # Qd = 1 - e^{-1}
    >>> round(float(phi[0, 0]), 6), round(float(qd[0, 0]), 6)
    (0.606531, 0.632121)
    """
    A, BQB = np.asarray(A, dtype=float), np.asarray(BQB, dtype=float)
    dt = _step(dt)
    n = A.shape[0]
    blk = np.zeros((2 * n, 2 * n))
    blk[:n, :n] = -A * dt
    blk[:n, n:] = BQB * dt
    blk[n:, n:] = A.T * dt
    E = scipy.linalg.expm(blk)
    phi = E[n:, n:].T
    qd = phi @ E[:n, n:]
    return phi, 0.5 * (qd + qd.T)


def hold_integrals(A: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                     np.ndarray]:
    """Exact step of ``x' = A x + w(t)`` for a forcing ``w`` polynomial of degree <= 2 over it.

    For ``w(t) = w0 + w1 t / h + w2 (t / h)^2`` on ``0 <= t <= h``::

        x(h) = Phi x(0) + P0 w0 + P1 w1 + P2 w2,   Phi = e^{A h},
        Pk = int_0^h e^{A (h - t)} (t / h)^k dt    (k = 0, 1, 2).

    ``P0`` is the zero-order hold, ``P0 - P1`` and ``P1`` the first-order hold's weights of
    the step's two end values, and ``P0``, ``P1``, ``P2`` the coefficients of exponential
    time differencing (Cox & Matthews 2002) of any order up to 3. Van Loan (1978): the
    exponential of the block matrix ``E`` with ``A h`` in block (0, 0), ``I h`` in (0, 1) and
    ``I`` in (1, 2) and (2, 3) has in block (0, j), j >= 1,
    ``int_0^1 e^{A h (1 - s)} h s^(j-1) / (j-1)! ds``: ``P0``, ``P1`` and ``P2 / 2``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix [1/s].
    h : float
        Step [s], > 0.

    Returns
    -------
    Phi, P0, P1, P2 : ndarray, shape (n, n)
        ``Phi`` [-], ``Pk`` [s].

    Examples
    --------
    >>> phi, p0, p1, p2 = hold_integrals(np.zeros((1, 1)), 2.0)  # A = 0: h, h / 2, h / 3
    >>> [round(float(p[0, 0]), 12) for p in (phi, p0, p1, p2)]
    [1.0, 2.0, 1.0, 0.666666666667]
    """
    A = np.asarray(A, dtype=float)
    h = _step(h)
    n = A.shape[0]
    E = np.zeros((4 * n, 4 * n))
    E[:n, :n] = A * h
    E[:n, n:2 * n] = np.eye(n) * h
    E[n:2 * n, 2 * n:3 * n] = np.eye(n)
    E[2 * n:3 * n, 3 * n:] = np.eye(n)
    F = scipy.linalg.expm(E)
    return F[:n, :n], F[:n, n:2 * n], F[:n, 2 * n:3 * n], 2.0 * F[:n, 3 * n:]
