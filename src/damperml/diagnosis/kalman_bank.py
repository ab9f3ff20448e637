"""Model-based damper fault detection: a bank of Kalman filters, one per fault hypothesis.

The damper study's literature review (section 2 of Melnik et al.) names Kalman filters, and the
multiple-model approach of Tsunashima et al. [9], as the main model-based alternative to its
neural networks. One steady-state discrete Kalman filter (:class:`KalmanFilter`: gain from the
discrete algebraic Riccati equation, Van Loan discretisation of the process noise) per fault
hypothesis (a :class:`~damperml.scenarios.Scenario`) on the model of
:mod:`damperml.diagnosis.coach_filter_model`; each filter's innovations give a Gaussian
log-likelihood of the record, and the hypothesis with the highest one wins
(:class:`KalmanFilterBank`); its condition category (Tab. 6) is the assessment.

What the bank cannot know it estimates from each record (``docs/coach_observer.md``):
the sensor noise of every channel from the PSD floor above the excitation band
(:func:`estimate_sensor_noise`), and the nuisance parameters - the model-error level, the
payload and any vehicle parameter given a range - by maximum likelihood under the reference
hypothesis. The shaping filters follow the record's excitation band, the model is linearised
about the curve's quasi-static state, and the log-likelihoods of 100 m windows are combined
robustly (trimmed), so that local events cannot outvote a section. The bank only sees measured
accelerations, the speed, the nominal vehicle and the track class.

Its settings are the ``bank`` node of ``conf/coach_observer/default.yaml``; the bank is built
from it with ``hydra.utils.instantiate(cfg.coach_observer.bank, coach, scenarios)``. The coach
and the scenarios are runtime objects, passed positionally: Hydra passes positional arguments
through unchanged, whereas it turns dataclass keyword arguments (a Scenario) into dicts.

Longer than 1000 lines: one concept, the bank. Its filter, the nuisance estimation per record,
the decision over hypotheses and the assessment of run files share the bank's private filter
cache and record context; apart, each would have to expose them.
"""

from __future__ import annotations

import copy
import inspect
import logging
import math
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal
import scipy.stats
from numba import njit
from threadpoolctl import threadpool_limits

from damperml.channels import channel_difference
from damperml.diagnosis.coach_filter_model import (
    model_channels,
    check_positive,
    coach_filter_model,
)
from damperml.lti import StateSpace, van_loan
from damperml.runs import read_run
from damperml.scenarios import CATEGORY_LABELS, DAMPERS, DamperFractions, Scenario
from damperml.sim.vehicle import CoachModel

log = logging.getLogger(__name__)


def solve_filter_riccati(Phi: np.ndarray, H: np.ndarray, Qd: np.ndarray, R: np.ndarray,
                         tol: float = 1e-12, max_iter: int = 60) -> np.ndarray:
    """A-priori error covariance of the steady-state Kalman filter (discrete Riccati equation).

    Solves ``P = Phi P Phi' - Phi P H' (H P H' + R)^-1 H P Phi' + Qd`` by the structure-
    preserving doubling algorithm (Chu, Fan and Lin 2005, the control-form iteration with
    ``A_0 = Phi'``, ``G_0 = H' R^-1 H``, ``H_0 = Qd``). It converges quadratically: about 15
    steps of a few n x n products for the bank's slowest filter pole (0.999 per sample),
    against a QZ decomposition of a 2n pencil for :func:`scipy.linalg.solve_discrete_are`
    (3 to 4 times slower on the bank's models, whose reordering also fails on some 1 m-band
    models). Falls back to scipy when the doubling does not converge.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
        State transition over one sample.
    H : ndarray, shape (p, n)
        Measurement matrix.
    Qd : ndarray, shape (n, n)
        Process noise covariance per sample (symmetric, >= 0).
    R : ndarray, shape (p, p)
        Measurement noise covariance (symmetric, > 0).
    tol : float
        Convergence: largest change of an entry relative to the largest entry.
    max_iter : int
        Doubling steps before the fallback.

    Returns
    -------
    ndarray, shape (n, n)
        The stabilising solution P (symmetric).

    Raises
    ------
    numpy.linalg.LinAlgError, ValueError
        Neither method finds a solution (from :func:`scipy.linalg.solve_discrete_are`).
    """
    Phi = np.asarray(Phi, dtype=float)
    a = Phi.T.copy()
    g = H.T @ np.linalg.solve(R, H)
    h = np.asarray(Qd, dtype=float).copy()
    n = a.shape[0]
    eye = np.eye(n)
    for _ in range(int(max_iter)):
        w = eye + g @ h
        wag = np.linalg.solve(w, np.hstack([a, g]))   # W^-1 A and W^-1 G, one factorisation
        wa, wg = wag[:, :n], wag[:, n:]
        h_next = h + a.T @ h @ wa
        g = g + a @ wg @ a.T
        a = a @ wa
        g = 0.5 * (g + g.T)
        h_next = 0.5 * (h_next + h_next.T)
        scale = np.abs(h_next).max()
        if not np.isfinite(scale):
            break
        change = np.abs(h_next - h).max()
        h = h_next
        if change <= tol * scale:
            return h
    log.debug("doubling did not converge; solving the Riccati equation by QZ")
    P = scipy.linalg.solve_discrete_are(Phi.T, H.T, Qd, R)
    return 0.5 * (P + P.T)


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def _modal_recursion(lam_re, lam_im, g, z0_re, z0_im, out):
    """``z_{k+1} = lambda z_k + g_k`` per complex mode; ``out[k] = (Re z_k, Im z_k)``.

    ``g`` and ``out`` are (T, 2r): real parts in the first r columns, imaginary in the last r.
    """
    r = lam_re.shape[0]
    zr = z0_re.copy()
    zi = z0_im.copy()
    for k in range(g.shape[0]):
        for i in range(r):
            out[k, i] = zr[i]
            out[k, r + i] = zi[i]
            re = lam_re[i] * zr[i] - lam_im[i] * zi[i] + g[k, i]
            zi[i] = lam_re[i] * zi[i] + lam_im[i] * zr[i] + g[k, r + i]
            zr[i] = re


MODAL_CONDITION_MAX = 1e8
"""Largest 1-norm condition number of the (balanced) eigenvector matrix of ``Af`` for which
:meth:`KalmanFilter.innovations` runs in modal coordinates; above it, the state-space loop."""


@dataclass(frozen=True)
class _ModalForm:
    """The predictor ``x_{k+1} = Af x_k + Bf y_k`` in modal coordinates ``z`` (``Af = T V
    diag(lam) V^-1 T^-1``, T the balancing scaling), one mode per conjugate pair.

    ``g_in`` (2r, p) maps ``y_k`` to the modal inputs (real parts, then imaginary parts),
    ``h_out`` (p, 2r) the stacked (Re z, Im z) to the predicted measurement ``H x``; ``w_in``
    (r, n) maps a state to its modal coordinates.
    """

    lam: np.ndarray
    w_in: np.ndarray
    g_in: np.ndarray
    h_out: np.ndarray


def _modal_form(af: np.ndarray, bf: np.ndarray, h: np.ndarray) -> _ModalForm | None:
    """The modal form of a predictor, or None when its eigenvectors are ill-conditioned."""
    ab, (scaling, _) = scipy.linalg.matrix_balance(af, permute=False, separate=True)
    lam, v = np.linalg.eig(ab)
    if not np.all(np.isfinite(lam)):
        return None
    try:
        v_inv = np.linalg.inv(v)
    except np.linalg.LinAlgError:
        return None
    if np.linalg.norm(v, 1) * np.linalg.norm(v_inv, 1) > MODAL_CONDITION_MAX:
        return None
    keep = lam.imag >= 0
    # a complex mode and its conjugate are one real motion: keep one, count it twice
    weight = np.where(lam.imag > 0, 2.0, 1.0)[keep]
    w_in = (v_inv / scaling[None, :])[keep]
    hv = ((h * scaling[None, :]) @ v)[:, keep] * weight[None, :]
    gi = w_in @ bf
    # Re(hv z) = Re(hv) Re(z) - Im(hv) Im(z)
    return _ModalForm(lam[keep], w_in, np.vstack([gi.real, gi.imag]),
                      np.hstack([hv.real, -hv.imag]))


class KalmanFilter:
    """Steady-state discrete Kalman filter of a sampled continuous model.

    The continuous model ``x' = A x + B w`` (``E[w w'] = Q delta``) is discretised exactly at
    ``dt`` (``Phi = e^{A dt}``, process noise covariance by Van Loan's method,
    :func:`damperml.lti.van_loan`); the measurements ``y_k = C x(k dt) + v_k``
    (``E[v v'] = R``). The a-priori error covariance P solves the discrete algebraic Riccati
    equation (:func:`solve_filter_riccati`); ``S = C P C' + R`` is the innovation covariance and
    ``K = P C' S^-1`` the gain. For a record generated by the model itself the innovations
    ``nu_k = y_k - C x_k|k-1`` are white with covariance S, so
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
    discretised : tuple of ndarray, optional
        ``(Phi, Qd)`` of ``system`` and ``Q`` at ``dt_s`` when already known (the bank caches
        them: only R changes from record to record); None: computed here.

    Attributes
    ----------
    Phi, Qd, P, S, gain : ndarray
    """

    def __init__(self, system: StateSpace, Q: np.ndarray, R: np.ndarray, dt_s: float,
                 discretised: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.system = system
        self.dt_s = check_positive("dt_s", dt_s)
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        R = np.atleast_2d(np.asarray(R, dtype=float))
        if Q.shape != (system.n_inputs, system.n_inputs):
            raise ValueError(f"Q must have shape {(system.n_inputs,) * 2}, got {Q.shape}")
        if R.shape != (system.n_outputs, system.n_outputs):
            raise ValueError(f"R must have shape {(system.n_outputs,) * 2}, got {R.shape}")
        if np.any(np.linalg.eigvalsh(0.5 * (R + R.T)) <= 0):
            raise ValueError("R must be positive definite")
        A, B, H = system.A, system.B, system.C
        if discretised is None:
            self.Phi, self.Qd = van_loan(A, B @ Q @ B.T, self.dt_s)
        else:
            self.Phi, self.Qd = (np.asarray(m, dtype=float) for m in discretised)
        self.H = H
        self.R = R
        self.P = solve_filter_riccati(self.Phi, H, self.Qd, R)
        S = H @ self.P @ H.T + R
        self.S = 0.5 * (S + S.T)
        self.gain = self.P @ H.T @ np.linalg.inv(self.S)
        self._chol = np.linalg.cholesky(self.S)
        self.logdet_S = 2.0 * float(np.sum(np.log(np.diag(self._chol))))
        # predictor form: x_{k+1|k} = Phi (I - K H) x_{k|k-1} + Phi K y_k
        self.Af = self.Phi @ (np.eye(A.shape[0]) - self.gain @ H)
        self.Bf = self.Phi @ self.gain
        self._modal: _ModalForm | None | bool = False  # False: not computed yet

    @property
    def n_outputs(self) -> int:
        """Number of measured channels p."""
        return self.H.shape[0]

    def _checked(self, y: np.ndarray, x0: np.ndarray | None, method: str,
                 ) -> tuple[np.ndarray, np.ndarray]:
        y = np.ascontiguousarray(np.asarray(y, dtype=float))
        if y.ndim != 2 or y.shape[1] != self.n_outputs:
            raise ValueError(f"y must have shape (T, {self.n_outputs}), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise ValueError("y holds non-finite values")
        if method not in ("modal", "loop"):
            raise ValueError(f"method must be 'modal' or 'loop', got {method!r}")
        n = self.Af.shape[0]
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
        if x0.shape != (n,):
            raise ValueError(f"x0 must have shape ({n},), got {x0.shape}")
        return y, x0

    def _modal_states(self, y: np.ndarray, x0: np.ndarray) -> np.ndarray | None:
        """Stacked (Re z_k, Im z_k) of the modal predictor over a record, (T, 2r); None
        when the modal form is ill-conditioned."""
        if self._modal is False:
            self._modal = _modal_form(self.Af, self.Bf, self.H)
        mf = self._modal
        if mf is None:
            return None
        g = y @ mf.g_in.T
        z0 = mf.w_in @ x0
        z = np.empty_like(g)
        _modal_recursion(np.ascontiguousarray(mf.lam.real), np.ascontiguousarray(mf.lam.imag),
                         g, np.ascontiguousarray(z0.real), np.ascontiguousarray(z0.imag), z)
        return z

    def innovations(self, y: np.ndarray, x0: np.ndarray | None = None,
                    method: str = "modal") -> np.ndarray:
        """Innovations ``nu_k = y_k - C x_k|k-1`` of a record, shape (T, p).

        Parameters
        ----------
        y : ndarray, shape (T, p)
            Measurements (columns in the order of the model's channels).
        x0 : ndarray, shape (n,), optional
            Initial prediction (zeros: start from rest; the transient decays with the
            filter's poles, eigenvalues of ``Af``).
        method : {"modal", "loop"}
            ``modal``: the predictor in the eigenvector coordinates of ``Af`` (after a
            diagonal balancing), one complex first-order recursion per mode and two matrix
            products for the input and output maps, 4-7 times faster than ``loop``, the
            state-space recursion sample by sample (the reference, and what runs when the
            eigenvectors are ill-conditioned, :data:`MODAL_CONDITION_MAX`). Both agree to
            rounding (relative 1e-12 on the bank's filters).

        Returns
        -------
        ndarray, shape (T, p)
        """
        y, x0 = self._checked(y, x0, method)
        z = self._modal_states(y, x0) if method == "modal" else None
        if z is not None:
            return y - z @ self._modal.h_out.T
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

    def record_terms(self, y: np.ndarray, scored: np.ndarray | slice | None = None,
                     method: str = "modal") -> tuple[np.ndarray, np.ndarray]:
        """Per-sample log-likelihood and squared whitened innovation of a record's scored
        samples (what the bank needs, without forming the innovations of the other samples).

        Parameters
        ----------
        y : ndarray, shape (T, p)
            The record; the filter runs over all of it from ``x0 = 0``.
        scored : ndarray of bool, shape (T,), or slice, optional
            Samples returned (None: all).
        method : {"modal", "loop"}
            See :meth:`innovations`.

        Returns
        -------
        log_likelihood : ndarray, shape (n_scored,)
            ``-1/2 (nu' S^-1 nu + log det S + p log 2 pi)``.
        nis : ndarray, shape (n_scored,)
            ``nu' S^-1 nu``.
        """
        y, x0 = self._checked(y, None, method)
        if scored is None:
            rows: np.ndarray | slice = slice(None)
        elif isinstance(scored, slice):
            rows = scored
        else:
            rows = np.asarray(scored, dtype=bool)
        z = self._modal_states(y, x0) if method == "modal" else None
        if z is None:
            e = self.normalised_innovations(self.innovations(y, method="loop")[rows])
        else:
            # whitening folded into the output map: e = L^-1 y - (L^-1 H_out) z
            linv = scipy.linalg.solve_triangular(self._chol, np.eye(self.n_outputs), lower=True)
            e = y[rows] @ linv.T - z[rows] @ (linv @ self._modal.h_out).T
        nis = np.sum(e * e, axis=1)
        return -0.5 * (nis + self.logdet_S + self.n_outputs * math.log(2 * math.pi)), nis


def estimate_sensor_noise(y: np.ndarray, fs_hz: float, band_hz: tuple[float, float],
                          segment_samples: int) -> np.ndarray:
    """Standard deviation of white sensor noise per channel, from the PSD floor in a band.

    White noise of standard deviation ``sigma`` sampled at ``fs`` has the flat one-sided PSD
    ``2 sigma^2 / fs``. Above the band the excitation reaches (``V / wavelength_min``, the
    shortest synthesised irregularity wavelength) the coach's linear response has no content,
    so the PSD there is the sensor noise plus what the nonlinear contact adds (which the
    linear model cannot explain either, so it belongs in R). Welch's estimate with the median
    over the segments (robust to a burst in a few of them), then the median over the band's
    frequency bins (robust to narrow harmonics), gives ``sigma^2 = median PSD * fs / 2``.

    Parameters
    ----------
    y : ndarray, shape (T, p)
        Accelerations [m/s^2].
    fs_hz : float
        Sampling rate [Hz].
    band_hz : (float, float)
        Band of the floor [Hz], ``0 <= lo < hi <= fs / 2``.
    segment_samples : int
        Welch segment length (Hann window, half overlap), at most T.

    Returns
    -------
    ndarray, shape (p,)
        Noise standard deviation per channel [m/s^2].

    Raises
    ------
    ValueError
        Bad shapes, a band outside ``[0, fs/2]`` or one holding fewer than 3 frequency bins.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> sigma = estimate_sensor_noise(rng.normal(0.0, 0.05, (20000, 2)), 200.0, (30.0, 90.0), 512)
    >>> bool(np.all(np.abs(sigma / 0.05 - 1) < 0.03))
    True
    """
    y = np.asarray(y, dtype=float)
    fs = check_positive("fs_hz", fs_hz)
    if y.ndim != 2 or y.shape[0] < 8:
        raise ValueError(f"y must have shape (T, p) with T >= 8, got {y.shape}")
    lo, hi = (float(f) for f in band_hz)
    if not 0 <= lo < hi <= fs / 2:
        raise ValueError(f"band_hz must satisfy 0 <= lo < hi <= fs/2 = {fs / 2}, got {band_hz!r}")
    nper = int(min(int(segment_samples), y.shape[0]))
    # the median over the segments (scipy corrects its bias): a burst in a few segments (an
    # impact, a switch) does not raise the floor
    freq, psd = scipy.signal.welch(y, fs=fs, nperseg=nper, axis=0, average="median")
    inband = (freq >= lo) & (freq <= hi)
    if inband.sum() < 3:
        raise ValueError(f"band_hz {band_hz!r} holds {int(inband.sum())} frequency bins of "
                         f"{fs / nper:.3g} Hz; widen it or lengthen segment_samples")
    return np.sqrt(np.median(psd[inband], axis=0) * fs / 2.0)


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
        Innovation log-likelihood of the record under each hypothesis (the window
        log-likelihoods combined by the bank's ``aggregate``, see :class:`KalmanFilterBank`).
    nis : dict of str to float
        Mean normalised innovation squared per channel, ``mean(nu' S^-1 nu) / p`` (1 when the
        hypothesis' model is exactly right).
    n_samples : int
        Samples scored.
    extra : dict
        What the bank estimated on the record: ``sensor_noise_ms2`` (per channel),
        ``nuisance`` (name -> value: ``noise_scale``, ``payload_kg``, vehicle parameter
        factors), ``nuisance_log_likelihood`` (name -> {candidate: log-likelihood}),
        ``lateral_acc_ms2``, ``wavelength_min_m``, ``n_windows``.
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

    def location_proba(self, hypotheses: Sequence[Scenario]) -> np.ndarray:
        """Posterior probability that each damper is degraded, shape (8,), DAMPERS order.

        The posterior mass of every hypothesis in which that damper is below c_nom
        (the bank's localisation; with the study's eight hypotheses it
        can only say "wheelset 1" or "all", with scenarios=fleet every corner).
        """
        post = self.posterior()
        out = np.zeros(len(DAMPERS))
        for h in hypotheses:
            out += post.get(h.name, 0.0) * (np.asarray(h.fractions()) < 1.0 - 1e-9)
        return out

    def category_proba(self, categories: Mapping[str, int], n_categories: int | None = None,
                       ) -> np.ndarray:
        """Posterior probability of each condition category, shape (n_categories,)."""
        n = len(CATEGORY_LABELS) if n_categories is None else int(n_categories)
        out = np.zeros(n)
        for name, p in self.posterior().items():
            out[categories[name]] += p
        return out


def _window_groups(n_scored: int, window: int) -> np.ndarray:
    """Window number of each scored sample; a last window shorter than half joins the one
    before."""
    groups = np.arange(n_scored) // window
    if groups[-1] > 0 and np.sum(groups == groups[-1]) < window / 2:
        groups[groups == groups[-1]] -= 1
    return groups


def _aggregate_windows(per_window: np.ndarray, kind: str, trim: float) -> float:
    """One hypothesis' record log-likelihood from its window log-likelihoods.

    ``sum``: the exact log-likelihood; ``median`` and ``trimmed`` (the mean after cutting the
    ``trim`` share of windows at each end): the robust statistic times the number of windows,
    so that a local event the linear model cannot explain cannot outvote the section.
    """
    n_windows = per_window.size
    if kind == "median":
        return float(np.median(per_window) * n_windows)
    if kind == "trimmed":
        return float(scipy.stats.trim_mean(per_window, trim) * n_windows)
    return float(per_window.sum())


def _combine_hypotheses(per_window: Mapping[str, np.ndarray], kind: str, trim: float,
                        ) -> dict[str, float]:
    """Every hypothesis' record log-likelihood from the window log-likelihoods (name ->
    (n_windows,)).

    ``paired``: the windows' mean over the hypotheses (how loud the track is there, common to
    all) is taken out before trimming: ``n (trim_mean(common) + trim_mean(ll_h - common))``.
    Trimming then removes the windows where one hypothesis does unusually well or badly (a
    local event), not the loud windows, which carry most of the difference between the
    hypotheses. The other kinds aggregate each hypothesis alone (:func:`_aggregate_windows`).
    """
    if kind != "paired":
        return {k: _aggregate_windows(v, kind, trim) for k, v in per_window.items()}
    names = list(per_window)
    stacked = np.stack([per_window[k] for k in names])
    common = stacked.mean(axis=0)
    n_windows = common.size
    base = float(scipy.stats.trim_mean(common, trim) * n_windows)
    return {k: base + float(scipy.stats.trim_mean(stacked[i] - common, trim) * n_windows)
            for i, k in enumerate(names)}


def _hill_climb(n_candidates: int, start: int,
                evaluate: Callable[[list[int]], list[float]]) -> dict[int, float]:
    """Scores of the candidates a grid hill climb visits: the start and its neighbours, then
    the neighbour beyond the best until the best has both neighbours scored (or is at an end).

    The log-likelihood of a nuisance parameter is unimodal over its grid, so this finds the
    grid maximum in 3-4 evaluations instead of one per candidate.
    """
    scores: dict[int, float] = {}

    def visit(indices: Iterable[int]) -> None:
        new = [i for i in indices if 0 <= i < n_candidates and i not in scores]
        scores.update(zip(new, evaluate(new)))

    visit((start - 1, start, start + 1))
    while True:
        best = max(scores, key=scores.get)
        todo = [i for i in (best - 1, best + 1) if 0 <= i < n_candidates and i not in scores]
        if not todo:
            return scores
        visit(todo)


def _refined_candidate(candidates: Sequence[float], scores: Mapping[int, float],
                       log_scale: bool) -> float:
    """The maximum of the parabola through the best scored candidate and its two neighbours.

    In ``log`` coordinates for a scale factor. The best candidate at an end of the grid is
    kept (no extrapolation). The vertex is rounded to 1/8 of the local candidate spacing (a
    readable value; finer would not change the filter noticeably).
    """
    b = max(scores, key=scores.get)
    if b - 1 not in scores or b + 1 not in scores:
        return float(candidates[b])
    x = np.log(candidates) if log_scale else np.asarray(candidates, dtype=float)
    x0, x1, x2 = x[b - 1: b + 2]
    f0, f1, f2 = scores[b - 1], scores[b], scores[b + 1]
    den = (x1 - x0) * (f1 - f2) - (x1 - x2) * (f1 - f0)
    if den == 0:
        return float(candidates[b])
    vertex = x1 - 0.5 * ((x1 - x0) ** 2 * (f1 - f2) - (x1 - x2) ** 2 * (f1 - f0)) / den
    step = min(x1 - x0, x2 - x1) / 8.0
    vertex = float(np.clip(step * round(vertex / step), x0, x2))
    return float(np.exp(vertex)) if log_scale else vertex


@dataclass(frozen=True)
class SensorNoiseSettings:
    """How the bank estimates each record's sensor noise (``bank.sensor_noise``).

    Attributes
    ----------
    method : {"psd_floor", "fixed"}
        ``psd_floor``: :func:`estimate_sensor_noise` per channel, in the band from
        ``band_start_factor * V / wavelength_min_m`` to ``band_end_fraction * fs / 2``, added
        in quadrature to ``model_options["sensor_noise_ms2"]`` (a floor that regularises the
        filter on noise-free data); ``fixed``: that floor alone, for every record.
    band_start_factor : float
        Start of the floor band over the excitation's highest frequency ``V / wavelength_min``
        (> 1: the response to the band's edge leaks a little beyond it).
    band_end_fraction : float
        End of the band as a fraction of the Nyquist frequency (below 1: Welch's window
        leaks at the Nyquist frequency).
    min_band_hz : float
        A band narrower than this [Hz] (a short wavelength at a high speed: at 0.5 m and 120
        km/h the excitation reaches 67 Hz) leaves no floor to read; then ``no_band`` decides.
    segment_s : float
        Welch segment length [s].
    no_band : {"likelihood", "floor"}
        Without a band: ``likelihood`` estimates one noise level for every channel by
        maximum likelihood under the reference hypothesis, over ``levels_ms2`` (refined in
        log scale, as the model-error factor); ``floor`` uses the floor alone (with a
        warning), which makes the filters trust noisy measurements.
    levels_ms2 : tuple of float
        Candidate noise standard deviations [m/s^2] for ``no_band: likelihood``.
    """

    method: str
    band_start_factor: float
    band_end_fraction: float
    min_band_hz: float
    segment_s: float
    no_band: str = "likelihood"
    levels_ms2: tuple[float, ...] = (0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32)

    METHODS = ("psd_floor", "fixed")
    NO_BAND = ("likelihood", "floor")

    @classmethod
    def from_mapping(cls, settings: Mapping[str, Any]) -> SensorNoiseSettings:
        """Checked settings from the config node (every key required).

        Raises
        ------
        ValueError
            A missing or unknown key, an unknown method or a value out of range.
        """
        settings = dict(settings)
        keys = ("method", "band_start_factor", "band_end_fraction", "min_band_hz", "segment_s",
                "no_band", "levels_ms2")
        missing = sorted(set(keys) - set(settings))
        unknown = sorted(set(settings) - set(keys))
        if missing or unknown:
            raise ValueError(f"sensor_noise: missing keys {missing}, unknown keys {unknown}")
        if settings["method"] not in cls.METHODS:
            raise ValueError(f"sensor_noise.method must be one of {cls.METHODS}, got "
                             f"{settings['method']!r}")
        if settings["no_band"] not in cls.NO_BAND:
            raise ValueError(f"sensor_noise.no_band must be one of {cls.NO_BAND}, got "
                             f"{settings['no_band']!r}")
        levels = tuple(sorted(float(v) for v in settings["levels_ms2"]))
        if len(levels) < 3 or len(set(levels)) != len(levels) or not all(
                np.isfinite(v) and v > 0 for v in levels):
            raise ValueError(f"sensor_noise.levels_ms2 must be >= 3 distinct positive numbers "
                             f"[m/s^2], got {settings['levels_ms2']!r}")
        out = cls(str(settings["method"]),
                  check_positive("sensor_noise.band_start_factor", settings["band_start_factor"]),
                  check_positive("sensor_noise.band_end_fraction", settings["band_end_fraction"]),
                  check_positive("sensor_noise.min_band_hz", settings["min_band_hz"]),
                  check_positive("sensor_noise.segment_s", settings["segment_s"]),
                  str(settings["no_band"]), levels)
        if out.band_end_fraction > 1:
            raise ValueError(f"sensor_noise.band_end_fraction must be <= 1, got "
                             f"{out.band_end_fraction!r}")
        return out


NO_BAND_LIKELIHOOD = "likelihood (no band)"
"""``Assessment.extra["sensor_noise_method"]`` when the noise level came from the likelihood."""

_BANK_SET_KEYWORDS = ("coach", "speed_kmh", "damper_fractions", "lateral_acc_ms2")
"""Arguments of :func:`coach_filter_model` the bank sets itself (not ``model_options``)."""

_MODEL_ERROR_PREFIX = "w_model_"
"""Noise inputs of :func:`coach_filter_model` that are model error (scaled by the noise
factor)."""


@dataclass(frozen=True)
class _RecordContext:
    """What the filters of one record share: the samples run, those scored, their windows."""

    y: np.ndarray            # (T_run, p): measurements from the lead's start to the last scored
    scored: np.ndarray | slice  # the scored rows of y (a slice when contiguous)
    groups: np.ndarray       # (n_scored,) window number of each scored sample
    speed_kmh: float
    fs_hz: float
    wavelength_min_m: float
    lateral_acc_ms2: float
    R: np.ndarray            # (p, p) measurement noise covariance of the record
    cache_filters: bool = False  # keep the filters (R pooled, the same for a batch's records)


class KalmanFilterBank:
    """Multiple-model detector: one Kalman filter per fault hypothesis on the coach.

    Every setting is required: the study's are the ``bank`` node of
    ``conf/coach_observer/default.yaml``, from which ``hydra.utils.instantiate(node, coach,
    scenarios)`` builds the bank.

    Per record (:meth:`assess`): the sensor noise of every channel is estimated from the PSD
    floor above the excitation band (``sensor_noise``); the nuisance parameters
    (``payload_kg``, ``parameter_factors``, then ``noise_scales``) are estimated one after
    the other by maximum likelihood under the ``reference`` hypothesis, each over
    its candidates and (``refine``) the vertex of the parabola through the best one and its
    neighbours; then every hypothesis' filter runs at those values, and the window
    log-likelihoods are combined (``aggregate``).

    Parameters
    ----------
    coach : damperml.sim.vehicle.CoachModel
        The nominal vehicle.
    hypotheses : mapping of str to Scenario, or iterable of Scenario
        The fault hypotheses (e.g. :func:`damperml.scenarios.scenarios_from_config` of the
        ``scenarios`` group): each scenario's damper fractions and its Tab. 6 category.
    model_options : mapping
        Keyword arguments of :func:`coach_filter_model` (spectrum, shaping filter, noise
        levels, DOFs, channels); the coach, speed, fractions and curving acceleration are set
        by the bank. ``wavelength_min_m`` None: the record's excitation band (the
        ``wavelength_min_m`` argument of :meth:`assess`, from the run's metadata).
        ``sensor_noise_ms2`` is the floor of the estimated sensor noise.
    burn_in_s : float
        Time at the start of a record left out of the likelihood (filter start transient) [s].
    lead_s : float or None
        The filters start this long before the first scored sample (or at the record start,
        if later) [s]; None: at the record start. The slowest filter pole decays in about
        5 s, so 20 s leave no trace of the start and save filtering the rest of the record.
    decision : {"log_likelihood", "nis"}
        Highest log-likelihood, or smallest mean normalised innovation squared.
    noise_scales : sequence of float
        Candidate factors on the model-error intensities (``model_error_acc``,
        ``model_error_rot``). How much the linear model misses grows with speed (the
        contact's nonlinearity), so the factor is a nuisance parameter estimated per record.
        One factor: no estimate.
    payload_kg : sequence of float
        Candidate extra carbody masses (passengers, luggage) [kg] on the nominal vehicle, as
        the simulator's ``payload_kg``; one value: known.
    parameter_factors : mapping of str to sequence of float, or None
        Further uncertain vehicle parameters: a dotted key of the ``vehicle`` config (e.g.
        ``primary.k_vertical_N_m``) to candidate factors on its nominal value; None or
        empty: none.
    refine : bool
        Refine the noise factor by the parabola (in log scale) through the best candidate
        and its neighbours. The vehicle nuisances stay on their grids: every new value costs
        a discretisation of every hypothesis' model, while a noise factor costs none (the
        process noise is linear in its square). Each estimate is a hill climb over the
        candidates from the noise factor nearest 1, the middle payload and the factors
        nearest 1 (:func:`_hill_climb`).
    nuisance_share : float
        Share of the scored windows (the central ones) the nuisances are estimated on, in
        (0, 1]: each is one number, well determined by part of a section, and the filters
        run over a shorter stretch.
    reference : str or None
        Hypothesis under which the nuisance parameters are estimated (None: the first one,
        normally the nominal vehicle Sc1). The estimates use the median of the window
        log-likelihoods unless ``aggregate="sum"``: local events the model cannot explain
        would inflate the model error.
    sensor_noise : mapping
        :class:`SensorNoiseSettings` (``method``, ``band_start_factor``,
        ``band_end_fraction``, ``min_band_hz``, ``segment_s``).
    curving : bool
        Linearise about the record's quasi-static curving state: the non-compensated lateral
        acceleration is read from the carbody's lateral accelerometers (median over the
        scored samples, rounded to ``curving_step_ms2``) and passed to
        :func:`coach_filter_model` as ``lateral_acc_ms2`` (bump stops).
    curving_step_ms2 : float
        Rounding of that estimate [m/s^2] (filters are cached per value).
    window_m : float or None
        Length of the windows the scored samples are split into [m] (None: one window).
    aggregate : {"paired", "trimmed", "median", "sum"}
        How window log-likelihoods combine into a record's: ``sum`` is the exact likelihood
        of the record; ``trimmed`` (each hypothesis' window log-likelihoods' mean after
        dropping the ``trim`` share of lowest and highest windows, times their number) and
        ``median`` are robust to local events the linear model cannot explain (a flange
        contact, a bump-stop impact, a switch), which otherwise outvote the rest of the
        section; ``paired`` trims the windows' differences from their mean over the
        hypotheses instead, so the loud windows that tell the hypotheses apart are not the
        ones cut (:func:`_combine_hypotheses`).
    trim : float
        Share of windows cut at each end by ``trimmed`` and ``paired``, in [0, 0.5).
    innovations : {"modal", "loop"}
        How the filters run (:meth:`KalmanFilter.innovations`; ``loop`` is the reference).

    Raises
    ------
    ValueError
        No or duplicate hypotheses, an unknown or missing model option, or a setting out of
        range (the message names it).
    TypeError
        A hypothesis that is not a :class:`~damperml.scenarios.Scenario`.

    Examples
    --------
    ``bank.assess(acc, speed_kmh=100, fs_hz=200, wavelength_min_m=5.0)`` with ``acc``
    (T, n_sensors), one column per sensor of the coach's layout (``coach.sensors``).
    """

    DECISIONS = ("log_likelihood", "nis")
    AGGREGATES = ("paired", "trimmed", "median", "sum")
    INNOVATIONS = ("modal", "loop")
    CACHE_SIZE = 96
    """Discretised models kept (per hypothesis, speed, band, curving state and vehicle), and
    as many filters of the nuisance estimates."""

    def __init__(self, coach, hypotheses: Mapping[str, Scenario] | Iterable[Scenario], *,
                 model_options: Mapping[str, Any], burn_in_s: float, lead_s: float | None,
                 decision: str, noise_scales: Sequence[float], payload_kg: Sequence[float],
                 parameter_factors: Mapping[str, Sequence[float]] | None, refine: bool,
                 nuisance_share: float, reference: str | None, sensor_noise: Mapping[str, Any], curving: bool,
                 curving_step_ms2: float, window_m: float | None, aggregate: str,
                 trim: float, innovations: str) -> None:
        hypotheses = list(hypotheses.values() if isinstance(hypotheses, Mapping) else hypotheses)
        if not hypotheses:
            raise ValueError("hypotheses is empty")
        not_scenarios = [h for h in hypotheses if not isinstance(h, Scenario)]
        if not_scenarios:
            raise TypeError(f"hypotheses must be damperml.scenarios.Scenario objects, got "
                             f"{not_scenarios[0]!r} (with hydra.utils.instantiate pass them "
                             "positionally: Hydra turns dataclass keyword arguments into dicts)")
        names = [h.name for h in hypotheses]
        if len(set(names)) != len(names):
            raise ValueError(f"hypothesis names must be unique, got {names}")
        if decision not in self.DECISIONS:
            raise ValueError(f"decision must be one of {self.DECISIONS}, got {decision!r}")
        if not (np.isfinite(burn_in_s) and burn_in_s >= 0):
            raise ValueError(f"burn_in_s must be >= 0, got {burn_in_s!r}")
        if lead_s is not None and not (np.isfinite(lead_s) and lead_s >= 0):
            raise ValueError(f"lead_s must be >= 0 or None, got {lead_s!r}")
        if reference is not None and reference not in names:
            raise ValueError(f"reference {reference!r} is not a hypothesis ({names})")
        if aggregate not in self.AGGREGATES:
            raise ValueError(f"aggregate must be one of {self.AGGREGATES}, got {aggregate!r}")
        if not 0 <= trim < 0.5:
            raise ValueError(f"trim must be in [0, 0.5), got {trim!r}")
        if window_m is not None:
            check_positive("window_m", window_m)
        if innovations not in self.INNOVATIONS:
            raise ValueError(f"innovations must be one of {self.INNOVATIONS}, got "
                             f"{innovations!r}")
        self.model_options = self._checked_model_options(model_options)
        self.nuisance = self._checked_nuisance(coach, noise_scales, payload_kg,
                                               parameter_factors)
        self.noise_scales = self.nuisance["noise_scale"]
        self.refine = bool(refine)
        if not 0 < nuisance_share <= 1:
            raise ValueError(f"nuisance_share must be in (0, 1], got {nuisance_share!r}")
        self.nuisance_share = float(nuisance_share)
        self.sensor_noise = SensorNoiseSettings.from_mapping(sensor_noise)
        self.trim = float(trim)
        self.window_m = None if window_m is None else float(window_m)
        self.aggregate = aggregate
        self.curving = bool(curving)
        self.curving_step_ms2 = check_positive("curving_step_ms2", curving_step_ms2)
        self.reference = names[0] if reference is None else str(reference)
        self.coach = coach
        self.hypotheses = hypotheses
        self.burn_in_s = float(burn_in_s)
        self.lead_s = None if lead_s is None else float(lead_s)
        self.decision = decision
        self.innovations = innovations
        self._models: OrderedDict[tuple, tuple] = OrderedDict()
        self._filters: OrderedDict[tuple, tuple] = OrderedDict()
        self._coaches: dict[tuple, CoachModel] = {}

    @staticmethod
    def _checked_model_options(model_options: Mapping[str, Any]) -> dict[str, Any]:
        """``model_options`` as a dict, checked against :func:`coach_filter_model`'s keywords."""
        options = dict(model_options)
        params = inspect.signature(coach_filter_model).parameters
        unknown = sorted((set(options) - set(params)) | (set(options) & set(_BANK_SET_KEYWORDS)))
        if unknown:
            raise ValueError(f"model_options: unknown or bank-set keys {unknown}; the keyword "
                             "arguments of coach_filter_model are expected")
        missing = sorted(k for k, p in params.items() if p.default is inspect.Parameter.empty
                         and k not in _BANK_SET_KEYWORDS and k not in options)
        if missing:
            raise ValueError(f"model_options: missing {missing} (coach_filter_model needs them)")
        wavelength = options["wavelength_min_m"]
        if wavelength is not None:
            options["wavelength_min_m"] = check_positive("model_options.wavelength_min_m",
                                                         wavelength)
        return options

    @staticmethod
    def _checked_nuisance(coach, noise_scales: Sequence[float], payload_kg: Sequence[float],
                          parameter_factors: Mapping[str, Sequence[float]] | None,
                          ) -> dict[str, tuple[float, ...]]:
        """The nuisance candidates by name in the order they are estimated: ``payload_kg``,
        the vehicle keys of ``parameter_factors``, ``noise_scale``; each sorted and checked."""
        def candidates(name: str, values: Sequence[float], positive: bool) -> tuple[float, ...]:
            vals = tuple(sorted(float(v) for v in values))
            ok = all(np.isfinite(v) and (v > 0 if positive else v >= 0) for v in vals)
            if not vals or not ok or len(set(vals)) != len(vals):
                raise ValueError(f"{name} must be distinct {'positive' if positive else '>= 0'} "
                                 f"numbers, got {values!r}")
            return vals

        out = {"payload_kg": candidates("payload_kg", payload_kg, False)}
        for key, values in dict(parameter_factors or {}).items():
            node = coach.params
            for part in str(key).split("."):
                if not isinstance(node, Mapping) or part not in node:
                    raise ValueError(f"parameter_factors: {key!r} is not a key of the vehicle "
                                     "config")
                node = node[part]
            if not isinstance(node, int | float) or isinstance(node, bool):
                raise TypeError(f"parameter_factors: {key!r} is not a number ({node!r})")
            out[str(key)] = candidates(f"parameter_factors[{key!r}]", values, True)
        # the model-error factor last: a too large factor absorbs a mass or stiffness error
        # (a ridge of the likelihood), a physical parameter is sharp at the nominal factor
        out["noise_scale"] = candidates("noise_scales", noise_scales, True)
        return out

    @property
    def categories(self) -> dict[str, int]:
        """Hypothesis name -> condition category."""
        return {h.name: h.category for h in self.hypotheses}

    def channel_index(self) -> np.ndarray:
        """Columns of the coach's acceleration array the filters read
        (``model_options["channels"]``, sensor names of ``coach.sensors``; None:
        :func:`~damperml.diagnosis.coach_filter_model.model_channels` of the layout)."""
        channels = self.model_options.get("channels")
        layout = self.coach.sensors
        channels = model_channels(layout) if channels is None else channels
        return np.array([layout.index(c) for c in channels])

    # -- filters ---------------------------------------------------------------------------

    def _vehicle(self, nuisance: Mapping[str, float]) -> CoachModel:
        """The nominal coach with a payload and parameter factors (cached)."""
        factors = tuple((k, float(nuisance[k])) for k in self.nuisance
                        if k not in ("noise_scale", "payload_kg"))
        key = (float(nuisance.get("payload_kg", 0.0)), factors)
        if key == (0.0, tuple((k, 1.0) for k, _ in factors)):
            return self.coach
        if key not in self._coaches:
            params = copy.deepcopy(self.coach.params)
            params["mass"]["carbody_kg"] = float(params["mass"]["carbody_kg"]) + key[0]
            for name, factor in factors:
                *path, leaf = name.split(".")
                node = params
                for part in path:
                    node = node[part]
                node[leaf] = float(node[leaf]) * factor
            self._coaches[key] = CoachModel(params, checked=True)  # positive factors of checked values
        return self._coaches[key]

    def _discretised_model(self, hypothesis: Scenario, speed_kmh: float, fs_hz: float,
                           wavelength_min_m: float, lateral_acc_ms2: float,
                           nuisance: Mapping[str, float]) -> tuple:
        """``(model, Phi, Qd_inputs, Qd_model_error)`` of one hypothesis (LRU cache).

        The model error's process noise is discretised on its own, so that any noise factor
        ``s`` gives ``Qd = Qd_inputs + s^2 Qd_model_error`` without a new exponential.
        """
        vehicle = {k: float(v) for k, v in nuisance.items() if k != "noise_scale"}
        key = (hypothesis.fractions(), round(float(speed_kmh), 6), round(float(fs_hz), 6),
               round(float(wavelength_min_m), 9), round(float(lateral_acc_ms2), 6),
               tuple(sorted(vehicle.items())))
        if key in self._models:
            self._models.move_to_end(key)
            return self._models[key]
        opts = dict(self.model_options)
        opts.update(lateral_acc_ms2=float(lateral_acc_ms2),
                    wavelength_min_m=float(wavelength_min_m))
        model = coach_filter_model(self._vehicle(vehicle), speed_kmh, hypothesis.fractions(),
                                   **opts)
        A, B = model.system.A, model.system.B
        is_error = np.array([n.startswith(_MODEL_ERROR_PREFIX)
                             for n in model.system.input_names])
        q = np.diag(model.Q)
        dt = 1.0 / float(fs_hz)
        phi, qd_in = van_loan(A, (B * np.where(is_error, 0.0, q)) @ B.T, dt)
        _, qd_me = van_loan(A, (B * np.where(is_error, q, 0.0)) @ B.T, dt)
        entry = (model, phi, qd_in, qd_me)
        self._models[key] = entry
        while len(self._models) > self.CACHE_SIZE:
            self._models.popitem(last=False)
        return entry

    def filter(self, hypothesis: Scenario, speed_kmh: float, fs_hz: float,
               noise_scale: float = 1.0, lateral_acc_ms2: float = 0.0, *,
               wavelength_min_m: float | None = None, payload_kg: float = 0.0,
               parameter_factors: Mapping[str, float] | None = None,
               sensor_noise_ms2: Sequence[float] | float | None = None) -> KalmanFilter:
        """The filter of one hypothesis under given conditions.

        Parameters
        ----------
        hypothesis : Scenario
        speed_kmh : float
            Speed [km/h].
        fs_hz : float
            Sampling rate [Hz].
        noise_scale : float, optional
            Factor on ``model_error_acc`` and ``model_error_rot`` (1: as configured).
        lateral_acc_ms2 : float, optional
            Quasi-static non-compensated lateral acceleration [m/s^2] (0: straight track).
        wavelength_min_m : float, optional
            The excitation band's shortest wavelength [m]; required when
            ``model_options["wavelength_min_m"]`` is None, ignored otherwise.
        payload_kg : float, optional
            Extra carbody mass [kg].
        parameter_factors : mapping of str to float, optional
            Factors on vehicle parameters (keys of ``parameter_factors``; missing: 1).
        sensor_noise_ms2 : float or sequence of float, optional
            Sensor noise std per channel [m/s^2], added in quadrature to the configured floor
            ``model_options["sensor_noise_ms2"]`` (None: the floor alone).

        Returns
        -------
        KalmanFilter

        Raises
        ------
        ValueError
            No wavelength known, or a parameter factor the bank does not estimate.
        """
        unknown = sorted(set(parameter_factors or {}) - set(self.nuisance))
        if unknown:
            raise ValueError(f"parameter_factors: {unknown} are not in the bank's "
                             f"parameter_factors ({list(self.nuisance)[1:-1]})")
        nuisance = {k: 1.0 for k in self.nuisance}
        nuisance.update(noise_scale=float(noise_scale), payload_kg=float(payload_kg),
                        **{k: float(v) for k, v in (parameter_factors or {}).items()})
        wavelength = self._wavelength(wavelength_min_m)
        n_channels = len(self.channel_index())
        sigma = np.zeros(n_channels) if sensor_noise_ms2 is None else np.broadcast_to(
            np.asarray(sensor_noise_ms2, dtype=float), (n_channels,))
        ctx = _RecordContext(np.zeros((0, n_channels)), slice(0, 0), np.zeros(0, dtype=int), float(speed_kmh), float(fs_hz), wavelength,
                             float(lateral_acc_ms2), self._measurement_covariance(sigma))
        return self._filter(hypothesis, ctx, nuisance)

    def _filter(self, hypothesis: Scenario, ctx: _RecordContext,
                nuisance: Mapping[str, float]) -> KalmanFilter:
        model, phi, qd_in, qd_me = self._discretised_model(
            hypothesis, ctx.speed_kmh, ctx.fs_hz, ctx.wavelength_min_m, ctx.lateral_acc_ms2,
            nuisance)
        s = float(nuisance["noise_scale"])
        key = None
        if ctx.cache_filters:
            key = (id(model), s, ctx.R.diagonal().tobytes())
            if key in self._filters:
                self._filters.move_to_end(key)
                return self._filters[key][1]
        kf = KalmanFilter(model.system, model.Q, ctx.R, 1.0 / ctx.fs_hz,
                          discretised=(phi, qd_in + s * s * qd_me))
        if key is not None:
            self._filters[key] = (model, kf)   # the model kept alive: its id stays unique
            while len(self._filters) > self.CACHE_SIZE:
                self._filters.popitem(last=False)
        return kf

    def _pooled_covariance(self, sigma_ms2: np.ndarray) -> np.ndarray:
        """R for the nuisance estimates: each sensor kind's median noise (axlebox vertical,
        frame vertical, carbody vertical, axlebox lateral), rounded to a factor 2^(1/8) (at most 4.4 %).

        The estimates need R only roughly; pooled and rounded it is the same for the records
        of one batch (one speed, one noise level), whose nuisance filters are then built
        once (the bank's own filters use the record's own R per channel).
        """
        layout = self.coach.sensors
        kinds = [(layout[i].tags.get("kind", ""), layout[i].axis) for i in self.channel_index()]
        sigma = np.asarray(sigma_ms2, dtype=float)
        pooled = np.zeros_like(sigma)
        for kind in set(kinds):
            sel = np.array([k == kind for k in kinds])
            med = float(np.median(sigma[sel]))
            pooled[sel] = 0.0 if med <= 0 else 2.0 ** (round(8.0 * math.log2(med)) / 8.0)
        return self._measurement_covariance(pooled)

    def _measurement_covariance(self, sigma_ms2: np.ndarray) -> np.ndarray:
        floor = float(self.model_options["sensor_noise_ms2"])
        return np.diag(np.asarray(sigma_ms2, dtype=float) ** 2 + floor**2)

    def _wavelength(self, wavelength_min_m: float | None) -> float:
        configured = self.model_options["wavelength_min_m"]
        if configured is not None:
            return float(configured)
        if wavelength_min_m is None:
            raise ValueError("wavelength_min_m: model_options['wavelength_min_m'] is None (the "
                             "bank follows the record's excitation band) and the record gives "
                             "none; pass wavelength_min_m or configure it")
        return check_positive("wavelength_min_m", wavelength_min_m)

    def _window_log_likelihood(self, hypothesis: Scenario, ctx: _RecordContext,
                               nuisance: Mapping[str, float]) -> tuple[np.ndarray, float]:
        """Window log-likelihoods (n_windows,) and mean NIS per channel of one hypothesis."""
        kf = self._filter(hypothesis, ctx, nuisance)
        terms, nis = kf.record_terms(ctx.y, ctx.scored, method=self.innovations)
        per_window = np.bincount(ctx.groups, terms, minlength=int(ctx.groups[-1]) + 1)
        return per_window, float(np.mean(nis) / kf.n_outputs)

    # -- assessment ------------------------------------------------------------------------

    def assess(self, acc: np.ndarray, speed_kmh: float, fs_hz: float,
               score_mask: np.ndarray | None = None, wavelength_min_m: float | None = None,
               ) -> Assessment:
        """Estimate the record's nuisances, run every filter over it, pick the most likely
        hypothesis.

        Parameters
        ----------
        acc : ndarray, shape (T, 36)
            Accelerations [m/s^2], one column per sensor of ``coach.sensors`` (only the
            model's channels are read).
        speed_kmh : float
            The run's speed [km/h].
        fs_hz : float
            Sampling rate [Hz].
        score_mask : ndarray of bool, shape (T,), optional
            Samples that count (e.g. one track section); the filters start ``lead_s``
            before the first of them, so a section is scored without a start transient.
            Samples within ``burn_in_s`` of the record start never count.
        wavelength_min_m : float, optional
            The shortest irregularity wavelength of the record's excitation [m] (the run's
            metadata); used when ``model_options["wavelength_min_m"]`` is None.

        Returns
        -------
        Assessment

        Raises
        ------
        ValueError
            Bad shapes, speed or sampling rate, no wavelength known, or no sample left to
            score.
        """
        acc = np.asarray(acc, dtype=float)
        mask = self._scored_samples(acc, speed_kmh, fs_hz, score_mask)
        wavelength = self._wavelength(wavelength_min_m)
        y = acc[:, self.channel_index()]
        sigma, noise_method = self._sensor_noise(y[mask], speed_kmh, fs_hz, wavelength)
        scored_at = np.flatnonzero(mask)
        window = scored_at.size
        if self.window_m is not None:
            window = max(1, round(self.window_m / (float(speed_kmh) / 3.6) * fs_hz))
        groups = _window_groups(scored_at.size, window)
        common = {"speed_kmh": float(speed_kmh), "fs_hz": float(fs_hz),
                  "wavelength_min_m": wavelength,
                  "lateral_acc_ms2": self._curving_acceleration(acc, mask),
                  "R": self._measurement_covariance(sigma)}
        ctx = self._context(y, scored_at, groups, fs_hz, common)
        # the nuisances from the central windows only: a scalar each, well determined by less
        n_windows = int(groups[-1]) + 1
        n_sub = max(1, math.ceil(self.nuisance_share * n_windows))
        first = (n_windows - n_sub) // 2
        sub = (groups >= first) & (groups < first + n_sub)
        ctx_nuisance = self._context(y, scored_at[sub], groups[sub] - first, fs_hz,
                                     {**common, "R": self._pooled_covariance(sigma)},
                                     cache_filters=True)
        with threadpool_limits(limits=1, user_api="blas"):
            if noise_method == NO_BAND_LIKELIHOOD:
                sigma = np.full(y.shape[1], self._likelihood_sensor_noise(ctx_nuisance))
                common["R"] = self._measurement_covariance(sigma)
                ctx = replace(ctx, R=common["R"])
                ctx_nuisance = replace(ctx_nuisance, R=self._pooled_covariance(sigma))
            nuisance, nuisance_ll = self._estimate_nuisance(ctx_nuisance)
            scores = [self._window_log_likelihood(h, ctx, nuisance) for h in self.hypotheses]
        names = [h.name for h in self.hypotheses]
        lls = _combine_hypotheses({k: s[0] for k, s in zip(names, scores)}, self.aggregate,
                                  self.trim)
        nis = {k: s[1] for k, s in zip(names, scores)}
        if self.decision == "log_likelihood":
            best = max(lls, key=lls.get)
        else:
            best = min(nis, key=nis.get)
        return Assessment(best, self.categories[best], lls, nis, int(scored_at.size), extra={
            "noise_scale": nuisance["noise_scale"], "nuisance": nuisance,
            "nuisance_log_likelihood": nuisance_ll, "sensor_noise_ms2": sigma,
            "sensor_noise_method": noise_method, "n_windows": int(ctx.groups[-1]) + 1,
            "lateral_acc_ms2": ctx.lateral_acc_ms2, "wavelength_min_m": wavelength})

    def _context(self, y: np.ndarray, scored_at: np.ndarray, groups: np.ndarray,
                 fs_hz: float, common: Mapping[str, Any], cache_filters: bool = False,
                 ) -> _RecordContext:
        """The samples the filters run over (``lead_s`` before the first scored one to the
        last) and the scored rows among them."""
        lead = scored_at[0] if self.lead_s is None else round(self.lead_s * fs_hz)
        start = max(0, int(scored_at[0]) - lead)
        stop = int(scored_at[-1]) + 1
        if scored_at.size == stop - int(scored_at[0]):   # contiguous: a slice, no copies
            scored: np.ndarray | slice = slice(int(scored_at[0]) - start, stop - start)
        else:
            scored = np.zeros(stop - start, dtype=bool)
            scored[scored_at - start] = True
        return _RecordContext(y[start:stop], scored, groups, **common,
                              cache_filters=cache_filters)

    def _scored_samples(self, acc: np.ndarray, speed_kmh: float, fs_hz: float,
                        score_mask: np.ndarray | None) -> np.ndarray:
        """Check a record's arguments; the mask of the samples scored (burn-in removed)."""
        n_sensors = len(self.coach.sensors)
        if acc.ndim != 2 or acc.shape[1] != n_sensors:
            raise ValueError(f"acc must have shape (T, {n_sensors}), one column per sensor of "
                             f"the coach's layout, got {acc.shape}")
        check_positive("speed_kmh", speed_kmh)
        check_positive("fs_hz", fs_hz)
        mask = np.ones(acc.shape[0], dtype=bool) if score_mask is None else np.asarray(
            score_mask, dtype=bool)
        if mask.shape != (acc.shape[0],):
            raise ValueError(f"score_mask must have shape ({acc.shape[0]},), got {mask.shape}")
        mask = mask.copy()
        mask[: round(self.burn_in_s * fs_hz)] = False
        if not mask.any():
            raise ValueError("no sample left to score (record shorter than burn_in_s, or an "
                             "empty score_mask)")
        return mask

    def _sensor_noise(self, y_scored: np.ndarray, speed_kmh: float, fs_hz: float,
                      wavelength_min_m: float) -> tuple[np.ndarray, str]:
        """Estimated sensor noise std per channel [m/s^2] (zeros: the floor alone) and the
        method used."""
        settings = self.sensor_noise
        zeros = np.zeros(y_scored.shape[1])
        if settings.method == "fixed":
            return zeros, "fixed"
        lo = settings.band_start_factor * float(speed_kmh) / 3.6 / wavelength_min_m
        hi = settings.band_end_fraction * float(fs_hz) / 2.0
        if hi - lo < settings.min_band_hz:
            if settings.no_band == "likelihood":
                log.info("no sensor-noise band above the excitation (%.1f-%.1f Hz, narrower "
                         "than %.1f Hz): the noise level by likelihood", lo, hi,
                         settings.min_band_hz)
                return zeros, NO_BAND_LIKELIHOOD
            log.warning("no sensor-noise band above the excitation (%.1f-%.1f Hz, narrower than "
                        "%.1f Hz): the noise floor %.3g m/s^2 alone", lo, hi,
                        settings.min_band_hz, self.model_options["sensor_noise_ms2"])
            return zeros, "fixed (no band)"
        segment = max(8, round(settings.segment_s * fs_hz))
        return estimate_sensor_noise(y_scored, fs_hz, (lo, hi), segment), "psd_floor"

    def _curving_acceleration(self, acc: np.ndarray, mask: np.ndarray) -> float:
        """The record's quasi-static lateral acceleration [m/s^2], rounded (0 unless curving)."""
        if not self.curving:
            return 0.0
        body_y = list(self.coach.sensors.select(kind="carbody", axis="y"))
        anc = float(np.median(acc[mask][:, body_y].mean(axis=1)))
        return self.curving_step_ms2 * round(anc / self.curving_step_ms2)

    def _likelihood_sensor_noise(self, ctx: _RecordContext) -> float:
        """One sensor-noise level for every channel [m/s^2] by maximum likelihood under the
        reference hypothesis, the other nuisances at their start values: a hill climb over
        ``sensor_noise.levels_ms2``, then the parabola's vertex in log scale.

        Used where the excitation leaves no band to read the noise floor from. Sensor noise
        and model error both widen the innovations, but white noise on the measurements
        and noise through the vehicle's dynamics have different spectra: the likelihood
        separates them.
        """
        levels = self.sensor_noise.levels_ms2
        start = self._start_nuisance()
        p = ctx.y.shape[1]

        def evaluate(indices: list[int]) -> list[float]:
            return [self._reference_log_likelihood(
                replace(ctx, R=self._measurement_covariance(np.full(p, levels[i]))), start)
                for i in indices]

        # the climb starts at the level nearest the campaigns' 0.05 m/s^2 (fewest steps there)
        middle = min(range(len(levels)), key=lambda i: abs(math.log(levels[i] / 0.05)))
        scores = _hill_climb(len(levels), middle, evaluate)
        return _refined_candidate(levels, scores, log_scale=True)

    def _reference_log_likelihood(self, ctx: _RecordContext,
                                  nuisance: Mapping[str, float]) -> float:
        """The record's log-likelihood under the reference hypothesis, what every nuisance
        estimate maximises: the window log-likelihoods' median (robust to local events,
        which would inflate the model error) times their number, or their sum with
        ``aggregate="sum"``."""
        ref = next(h for h in self.hypotheses if h.name == self.reference)
        per_window, _ = self._window_log_likelihood(ref, ctx, nuisance)
        return _aggregate_windows(per_window, "sum" if self.aggregate == "sum" else "median",
                                  self.trim)

    def _start_nuisance(self) -> dict[str, float]:
        """Values before the estimate: the noise factor and parameter factors nearest 1, the
        middle payload candidate."""
        start = {}
        for name, cands in self.nuisance.items():
            if name == "payload_kg":
                start[name] = cands[(len(cands) - 1) // 2]
            else:
                start[name] = min(cands, key=lambda c: abs(math.log(c)))
        return start

    def _estimate_nuisance(self, ctx: _RecordContext,
                           ) -> tuple[dict[str, float], dict[str, dict[float, float]]]:
        """Each nuisance parameter in turn by maximum likelihood under the reference.

        A hill climb over the candidates (:func:`_hill_climb`) from the start value
        (:meth:`_start_nuisance`), then (``refine``) the parabola's vertex. Returns the
        values and, per estimated parameter, the log-likelihood of each candidate visited.
        """
        values = self._start_nuisance()
        table: dict[str, dict[float, float]] = {}
        for name, cands in self.nuisance.items():
            if len(cands) == 1:
                continue

            def evaluate(indices: list[int], name: str = name,
                         cands: tuple[float, ...] = cands) -> list[float]:
                return [self._reference_log_likelihood(ctx, {**values, name: cands[i]})
                        for i in indices]

            scores = _hill_climb(len(cands), cands.index(values[name]), evaluate)
            table[name] = {cands[i]: scores[i] for i in sorted(scores)}
            if self.refine and name == "noise_scale":
                values[name] = _refined_candidate(cands, scores, log_scale=True)
            else:
                values[name] = cands[max(scores, key=scores.get)]
        return values, table


def assess_record(bank: KalmanFilterBank, record, sections: Sequence[int] | None = None,
                  ) -> list[dict[str, Any]]:
    """Assess one run (:class:`damperml.runs.RunRecord`) on each of its track sections.

    Parameters
    ----------
    bank : KalmanFilterBank
    record : RunRecord
        ``acc``, ``distance_m`` and ``meta`` (``speed_kmh``, ``fs_hz``, ``sections``,
        ``scenario``, ``category``, ``run_id``, ``seed``, and ``wavelength_min_m``, the
        excitation band the bank follows).
    sections : sequence of int, optional
        Section numbers to assess (default: all of the run's sections).

    Returns
    -------
    list of dict
        One row per section: ``run_id``, ``scenario``, ``category`` (true), ``speed_kmh``,
        ``seed``, ``section``, ``predicted`` (category), ``hypothesis``, ``n_samples``, the
        estimates ``noise_scale``, ``payload_kg_estimated``, ``factor_<key>`` and
        ``sensor_noise_ms2`` (median over the channels), ``lateral_acc_ms2``, ``proba``
        (5 category probabilities), ``ll_<name>`` and ``nis_<name>`` per hypothesis.

    Raises
    ------
    ValueError
        A requested section the run does not have.
    """
    meta = record.meta
    if record.channels != bank.coach.sensors.names:
        differ = channel_difference(record.channels, bank.coach.sensors.names)
        raise ValueError(f"run {record.run_id}: its sensors differ from the layout of the coach "
                         f"the bank observes ({differ}); build the bank on that vehicle's config")
    secs = record.sections
    known = {n for n, _, _ in secs}
    wanted = sorted(known) if sections is None else [int(s) for s in sections]
    missing = [s for s in wanted if s not in known]
    if missing:
        raise ValueError(f"run {record.run_id}: no section(s) {missing}; has {sorted(known)}")
    wavelength = meta.get("wavelength_min_m")
    truth = DamperFractions(meta.get("damper_fractions"),
                            owner=f"run {record.run_id!r}").as_dict()
    rows = []
    for number, lo, hi in secs:
        if number not in wanted:
            continue
        mask = (record.distance_m >= lo) & (record.distance_m < hi)
        a = bank.assess(record.acc, float(meta["speed_kmh"]), record.fs_hz, score_mask=mask,
                        wavelength_min_m=None if wavelength is None else float(wavelength))
        nuisance = a.extra["nuisance"]
        row = {"run_id": record.run_id, "scenario": str(meta["scenario"]),
               "category": int(meta["category"]), "speed_kmh": float(meta["speed_kmh"]),
               "seed": int(meta.get("seed", 0)), "section": int(number),
               "predicted": a.category, "hypothesis": a.hypothesis, "n_samples": a.n_samples,
               "noise_scale": nuisance["noise_scale"],
               "payload_kg_estimated": nuisance["payload_kg"],
               **{f"factor_{k}": v for k, v in nuisance.items()
                  if k not in ("noise_scale", "payload_kg")},
               "sensor_noise_ms2": float(np.median(a.extra["sensor_noise_ms2"])),
               "lateral_acc_ms2": a.extra["lateral_acc_ms2"],
               "proba": a.category_proba(bank.categories)}
        # where: the truth and the bank's posterior per damper (score_localisation's columns)
        row.update({f"fault_{d}": f for d, f in truth.items()})
        row.update({f"location_{d}": p for d, p in
                    zip(DAMPERS, a.location_proba(bank.hypotheses), strict=True)})
        row.update({f"ll_{k}": v for k, v in a.log_likelihood.items()})
        row.update({f"nis_{k}": v for k, v in a.nis.items()})
        rows.append(row)
    return rows


def assess_records(bank: KalmanFilterBank, paths: Iterable[str | Path],
                   sections: Sequence[int] | None = None) -> pd.DataFrame:
    """Assess run files (:func:`damperml.runs.read_run`); one row per run and section.

    Returns
    -------
    pandas.DataFrame
        Rows of :func:`assess_record`, ``proba`` as columns ``proba_0 .. proba_4``.
    """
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


__all__ = [
    "MODAL_CONDITION_MAX",
    "Assessment",
    "KalmanFilter",
    "KalmanFilterBank",
    "SensorNoiseSettings",
    "assess_record",
    "assess_records",
    "estimate_sensor_noise",
    "simulate_linear",
    "solve_filter_riccati",
]
