"""Wheel-rail contact of the coach model: linear Kalker creep, saturation, flange contact.

The study's MSC.Adams/VI-Rail model computes creep forces with Kalker's FASTSIM on the real
S1002/UIC60 profiles (section 4 of Melnik et al.). This module replaces it with the classical
linearised wheelset model (Wickens; Garg & Dukkipati) plus two nonlinearities:

* linear creep coefficients ``f11 = G a b C11``, ``f22 = G a b C22``, ``f23 = G (a b)^1.5 C23``
  (Kalker) from the Hertz semi-axes at the static wheel load,
* equivalent conicity ``lambda`` and gravitational stiffness ``K_gy = W lambda / b0``,
  ``K_gpsi = -W lambda b0`` (W the axle load),
* creep force saturation at ``mu Q`` (Shen-Hedrick-Elkins),
* flange contact beyond the flangeway clearance as a stiff dead-band spring.

Sign conventions (project-wide): x forward, y left, z up; yaw positive turning left; wheel
``L`` at ``y = +b0``. Creepages per wheel, with ``y_r`` the wheelset's lateral displacement
relative to the rails' mean alignment and ``kappa`` the track curvature::

    xi_x(L) = -(lambda y_r / r0 + b0 (psi_dot / V + kappa)),   xi_x(R) = -xi_x(L)
    xi_y    = y_r_dot / V - psi                                 (both wheels)

and the creep force on the wheel is ``F = -f xi``. Spin creep (``f23``) is computed and
reported but left out of the forces (standard for the simplified linear model; docs/vehicle.md).

The second half of the module is the real-profile contact (``contact.model: profile``,
``conf/vehicle/manchester_coach_profile.yaml``): per wheel the rail's lateral deflection from a
precomputed map (:func:`rail_deflection_map`), both patches of the S1002/UIC60 contact table
(:mod:`damperml.sim.contact_geometry`) interpolated at the deflected shift, the vertical wheel
load shared between them by their Hertz approach, and each patch's creep forces from FASTSIM
tabulated over normalised creepages (:func:`normalised_creep_table`), spin included
(:func:`profile_wheelset_contact`; docs/vehicle.md, "Contact from real profiles").

Longer than 1000 lines: one concept, the wheel-rail contact forces the simulator evaluates. The
linear and the real-profile law are compiled into the same step loop and share its kernel-facing
functions (the contact laws as values, creep saturation, the flange); the profile geometry,
Hertz and FASTSIM live in their own modules.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit  # compiles the per-step contact law used by the integrator

from damperml.schema import CONTACT, PROFILE_CONTACT_KEYS, validate
from damperml.sim.fastsim import fastsim_kernel
from damperml.sim.fastsim import kalker_coefficients as kalker_table_coefficients

__all__ = [
    "CANDIDATE_EXTENSION_GAP_M",
    "CONTACT_MODELS",
    "PROFILE_KEYS",
    "PROFILE_PARAMS",
    "KERNEL_FIELDS",
    "ContactParameters",
    "LinearContactLaw",
    "ProfileContactLaw",
    "ProfileContact",
    "contact_input_digest",
    "creep_table_lookup",
    "extend_candidates",
    "kernel_rows",
    "linearised_profile_contact",
    "load_profile_contact",
    "normalised_creep_table",
    "profile_params",
    "profile_wheelset_contact",
    "rail_deflection_map",
    "gravitational_stiffness",
    "kalker_coefficients",
    "shen_hedrick_elkins",
    "wheelset_contact",
]


@dataclass(frozen=True)
class ContactParameters:
    """Wheel-rail contact parameters (``contact`` block of ``conf/vehicle/*.yaml``).

    Parameters
    ----------
    conicity : float
        Equivalent conicity lambda [-].
    friction_coefficient : float
        mu [-].
    flangeway_clearance_m : float
        Lateral free play [m] before flange contact.
    flange_stiffness_N_m : float
        Stiffness [N/m] of the dead-band flange spring.
    shear_modulus_Pa : float
        G [Pa].
    semi_axis_a_ref_m, semi_axis_b_ref_m : float
        Hertz semi-axes [m] at ``reference_load_N`` (a along x).
    reference_load_N : float
        Wheel load [N] of the reference semi-axes.
    kalker_c11, kalker_c22, kalker_c23 : float
        Kalker's coefficients [-] for the ellipse's a/b.
    flange_damping_Ns_m : float
        Damping [N s/m] acting with the flange spring while in contact.
    flange_blend_m : float
        Half-width [m] of the smooth (C1) onset of flange contact around the clearance.
    """

    conicity: float = 0.2
    friction_coefficient: float = 0.3
    flangeway_clearance_m: float = 0.008
    flange_stiffness_N_m: float = 18.23e6
    shear_modulus_Pa: float = 82.0e9
    semi_axis_a_ref_m: float = 5.9e-3
    semi_axis_b_ref_m: float = 4.4e-3
    reference_load_N: float = 54.5e3
    kalker_c11: float = 4.55
    kalker_c22: float = 4.14
    kalker_c23: float = 1.86
    flange_damping_Ns_m: float = 0.0
    flange_blend_m: float = 1.0e-3

    def __post_init__(self) -> None:
        # the constraints of vehicle.contact (damperml.schema.CONTACT), for a direct call too
        CONTACT.check_values(self.__dict__, "contact")

    @classmethod
    def from_config(cls, cfg: Mapping) -> ContactParameters:
        """Build from the ``contact`` mapping, checked against :data:`damperml.schema.CONTACT`.

        ``model`` (:data:`CONTACT_MODELS`, absent: ``linear``) and, for ``model: profile``,
        the keys of :data:`PROFILE_KEYS` are read by :class:`damperml.sim.vehicle.CoachModel`.

        Raises
        ------
        damperml.schema.ConfigError
            A ValueError naming an unknown or missing key, or a bad value, with its path
            (``contact.conicity = -0.2: must be > 0 [-]``).
        """
        validate(cfg, CONTACT, "contact")
        return cls(**{k: float(cfg[k]) for k in cls.__dataclass_fields__})


def kalker_coefficients(params: ContactParameters, wheel_load_N: float) -> tuple[float, float, float]:
    """Kalker's linear creep coefficients at a wheel load.

    Hertz: for fixed profile curvatures both semi-axes scale with ``Q**(1/3)``, so
    ``a b`` scales with ``Q**(2/3)``.

    Parameters
    ----------
    params : ContactParameters
    wheel_load_N : float
        Normal load Q [N] of one wheel (> 0).

    Returns
    -------
    f11, f22 : float
        Longitudinal and lateral creep coefficients [N].
    f23 : float
        Lateral/spin coefficient [N m].

    Raises
    ------
    ValueError
        Non-positive or non-finite load.

    Examples
    --------
    >>> f11, f22, f23 = kalker_coefficients(ContactParameters(), 54.5e3)
    >>> round(f11 / 1e6, 1), round(f22 / 1e6, 1)
    (9.7, 8.8)
    """
    if not (np.isfinite(wheel_load_N) and wheel_load_N > 0):
        raise ValueError(f"wheel_load_N = {wheel_load_N!r} must be > 0")
    scale = (wheel_load_N / params.reference_load_N) ** (1.0 / 3.0)
    a = params.semi_axis_a_ref_m * scale
    b = params.semi_axis_b_ref_m * scale
    g = params.shear_modulus_Pa
    return (g * a * b * params.kalker_c11, g * a * b * params.kalker_c22,
            g * (a * b) ** 1.5 * params.kalker_c23)


def gravitational_stiffness(axle_load_N: float, conicity: float, b0_m: float) -> tuple[float, float]:
    """Gravitational stiffness of a wheelset (reference note, linear theory).

    Returns
    -------
    K_gy : float
        Lateral [N/m], ``W lambda / b0`` (restoring).
    K_gpsi : float
        Yaw [N m/rad], ``-W lambda b0`` (destabilising).
    """
    return axle_load_N * conicity / b0_m, -axle_load_N * conicity * b0_m


def shen_hedrick_elkins(beta: Any) -> np.ndarray:
    """Shen-Hedrick-Elkins saturation: saturated / linear creep force ratio.

    Parameters
    ----------
    beta : array_like
        Linear total creep force over ``mu Q`` [-], >= 0.

    Returns
    -------
    ndarray
        ``(beta - beta^2/3 + beta^3/27) / beta`` for ``beta < 3``, ``1 / beta`` above
        (so the saturated force is ``mu Q``); 1 at ``beta = 0``.
    """
    beta = np.asarray(beta, dtype=float)
    out = np.where(beta < 3.0, 1.0 - beta / 3.0 + beta**2 / 27.0, 1.0 / np.maximum(beta, 3.0))
    return out


class LinearContactLaw(NamedTuple):
    """The constants of the linear contact law (:func:`wheelset_contact`) at one speed.

    A value the compiled step loop takes as it is (numba types a NamedTuple of floats by
    field), built by ``damperml.sim.simulation._contact_law``.

    Attributes
    ----------
    speed_m_s : float
        Vehicle speed V [m/s].
    f11, f22 : float
        Linear creep coefficients [N] (static load).
    conicity, r0, b0 : float
        Equivalent conicity lambda [-], rolling radius [m], contact half-distance [m].
    mu : float
        Friction coefficient [-].
    clearance_m, k_flange_N_m, c_flange_Ns_m : float
        Flangeway clearance [m], flange stiffness [N/m] and damping [N s/m].
    blend_m : float
        Half-width w [m] of the C1 onset of flange contact around the clearance (> 0).
    """

    speed_m_s: float
    f11: float
    f22: float
    conicity: float
    r0: float
    b0: float
    mu: float
    clearance_m: float
    k_flange_N_m: float
    c_flange_Ns_m: float
    blend_m: float


@njit(cache=True)
def wheelset_contact(y_r, vy_r, psi, dpsi, kappa, q_left, q_right, law):
    """Creepages and creep/flange forces of one wheelset (scalar, numba-compiled).

    Parameters
    ----------
    y_r, vy_r : float
        Lateral displacement [m] and velocity [m/s] of the wheelset relative to the rails.
    psi, dpsi : float
        Yaw [rad] relative to the local track tangent and yaw rate [rad/s].
    kappa : float
        Track curvature [1/m] at the wheelset.
    q_left, q_right : float
        Normal wheel loads [N] used for the friction limit.
    law : LinearContactLaw
        Speed, creep coefficients, geometry, friction and flange constants.

    Returns
    -------
    tuple
        ``(xi_xL, xi_xR, xi_y, FxL, FxR, FyL, FyR, FxL_lin, FyL_lin, flange_L, flange_R)``:
        creepages [-], saturated creep forces on the wheels [N], the linear longitudinal and
        lateral force of the left wheel [N] (the right wheel's linear forces are
        ``-FxL_lin`` and ``FyL_lin``) and the lateral flange force on each wheel [N].
    """
    speed_m_s, f11, f22, lam, r0, b0 = (law.speed_m_s, law.f11, law.f22, law.conicity, law.r0,
                                        law.b0)
    mu, clearance, k_flange, c_flange = (law.mu, law.clearance_m, law.k_flange_N_m,
                                         law.c_flange_Ns_m)
    xi_xl = -(lam * y_r / r0 + b0 * (dpsi / speed_m_s + kappa))
    xi_xr = -xi_xl
    xi_y = vy_r / speed_m_s - psi
    fxl_lin = -f11 * xi_xl
    fy_lin = -f22 * xi_y
    # Shen-Hedrick-Elkins, per wheel, on the resultant creep force
    t = np.sqrt(fxl_lin * fxl_lin + fy_lin * fy_lin)
    ratio_l = 1.0
    ratio_r = 1.0
    if t > 0.0:
        ql = max(q_left, 1.0)
        qr = max(q_right, 1.0)
        bl = t / (mu * ql)
        br = t / (mu * qr)
        ratio_l = 1.0 - bl / 3.0 + bl * bl / 27.0 if bl < 3.0 else 1.0 / bl
        ratio_r = 1.0 - br / 3.0 + br * br / 27.0 if br < 3.0 else 1.0 / br
    # a wheel that lifts off carries no creep force
    if q_left <= 0.0:
        ratio_l = 0.0
    if q_right <= 0.0:
        ratio_r = 0.0
    flange_l = 0.0
    flange_r = 0.0
    # dead band with a C1 blend over clearance +- w (the flange root's rising contact angle):
    # zero below clearance - w, k (e + w)^2 / 4w inside, k e beyond
    e = abs(y_r) - clearance
    w = law.blend_m
    if e > -w:
        push = k_flange * (e + w) * (e + w) / (4.0 * w) if e < w else k_flange * e
        if y_r > 0.0:  # wheelset moved left: left flange against the left rail
            flange_l = min(-push - c_flange * vy_r, 0.0)
        else:
            flange_r = max(push - c_flange * vy_r, 0.0)
    return (xi_xl, xi_xr, xi_y, ratio_l * fxl_lin, -ratio_r * fxl_lin, ratio_l * fy_lin,
            ratio_r * fy_lin, fxl_lin, fy_lin, flange_l, flange_r)


# -- real-profile contact (``contact.model: profile``) ------------------------------------------
#
# The coach's contact from the S1002/UIC60 tables of damperml.sim.contact_geometry (docs/vehicle.md,
# "Contact from real profiles"). Per wheel and evaluation: the rail's lateral deflection from a
# precomputed map, the table's two patches interpolated at the deflected shift, the wheel load
# shared between them by their Hertz approach, and the creep forces of each patch from a table of
# FASTSIM normalised by mu N (creepages scaled by Kalker's coefficients, a/b).

CONTACT_MODELS = ("linear", "profile")
"""``contact.model``: the linear law above (default) or the real-profile contact."""

PROFILE_KEYS = PROFILE_CONTACT_KEYS
"""Keys of ``contact`` read in profile mode (``conf/vehicle/manchester_coach_profile.yaml``)."""

CREEP_TABLE_T_MAX = 0.99
"""Largest node of the creep table's compressed axes ``s = t / (1 - t^2)`` (|s| = 49.7 mu N
linear-force units); larger normalised creepages are clamped (the patch slides fully). The
map's slope is 1 with zero curvature at 0, so the interpolated force keeps Kalker's linear
slope (0.4 % at 33 nodes)."""

CREEP_TABLE_AB = tuple(float(v) for v in np.geomspace(0.2, 5.0, 9))
"""Semi-axis ratios a/b of the creep table's nodes (interpolated in log a/b, clamped)."""

LOAD_NODES_N = tuple(float(v) for v in np.arange(0.0, 160.0e3 + 1.0, 10.0e3))
"""Wheel loads [N] of the rail-deflection map's nodes (interpolated, clamped)."""

class ProfileContactLaw(NamedTuple):
    """The real-profile contact (:func:`profile_wheelset_contact`) at one speed: scalars and
    tables, built by :func:`profile_params` (a value the compiled step loop takes as it is).

    Attributes
    ----------
    speed_m_s : float
        Vehicle speed V [m/s].
    f11, f22, conicity, K_gy : float
        The linear part about the centred wheelset the LinearSystem holds
        (:class:`ProfileContact`): creep coefficients [N], conicity [-], gravitational
        stiffness [N/m].
    r0, b0 : float
        Nominal rolling radius [m], contact half-distance [m].
    mu, shear_modulus_Pa : float
        Friction coefficient [-], shear modulus G [Pa].
    y0_m, step_m : float
        First shift and step [m] of the contact table's rows.
    q_step_N : float
        Wheel-load step [N] of the rail-deflection map's nodes (:data:`LOAD_NODES_N`).
    log_ab0, dlog_ab : float
        First node and step of the creep table's ``log(a/b)`` axis.
    t_max : float
        Largest node of the creep table's compressed creepage axes.
    map_y0_m : float
        First shift [m] of the rail-deflection map.
    patches, rail_shift, creep : ndarray
        :class:`ProfileContact`'s tables.
    """

    speed_m_s: float
    f11: float
    f22: float
    conicity: float
    r0: float
    b0: float
    mu: float
    shear_modulus_Pa: float
    K_gy: float
    y0_m: float
    step_m: float
    q_step_N: float
    log_ab0: float
    dlog_ab: float
    t_max: float
    map_y0_m: float
    patches: np.ndarray
    rail_shift: np.ndarray
    creep: np.ndarray


PROFILE_PARAMS = ProfileContactLaw._fields[:16]
"""Scalars of :class:`ProfileContactLaw`, in order (then its three tables)."""


@dataclass(frozen=True, eq=False)
class ProfileContact:
    """Everything the compiled loop needs for the real-profile contact of one profile pair.

    Attributes
    ----------
    table : damperml.sim.contact_geometry.ContactTable
    patches : ndarray (n, 2, 2, 12)
        The table's patch rows, continued where a region has no candidate
        (:func:`extend_candidates`), as :data:`KERNEL_FIELDS` (:func:`kernel_rows`).
    rail_shift : ndarray (2, n_map, n_q)
        Per side, node of the wheelset's shift y_r (+-30 mm at the table's step) and wheel-load
        node: the change of the shift relative to that side's rail by the rail's lateral
        deflection [m], added to y_r before the table lookup (:func:`rail_deflection_map`).
    creep : ndarray (n_ab, n_t, n_t, n_t, 2)
        FASTSIM forces over mu N (:func:`normalised_creep_table`).
    t_max, ab_nodes : float, tuple
        The creep table's axes.
    conicity, f11, f22, K_gy : float
        The linear part about the centred wheelset (:func:`linearised_profile_contact`).
    digest : str
        sha256 of the profile files' bytes and every input (:func:`contact_input_digest`).
    """

    table: Any
    patches: np.ndarray
    rail_shift: np.ndarray
    creep: np.ndarray
    t_max: float
    ab_nodes: tuple
    conicity: float
    f11: float
    f22: float
    K_gy: float
    digest: str


def contact_input_digest(vehicle_cfg: Mapping) -> str | None:
    """sha256 of what a profile contact is computed from; None for the linear contact.

    Covers the bytes of the wheel and rail profile files (not only their names: an edited
    profile file changes the hash), the profile pair's config entry and the ``contact`` block,
    so a run's input hash (``damperml-simulate``) changes with any of them.

    Parameters
    ----------
    vehicle_cfg : mapping
        A ``vehicle`` config.

    Returns
    -------
    str or None
    """
    from damperml.io import PROJECT_ROOT, canonical_json, to_plain

    contact_cfg = dict(to_plain(vehicle_cfg).get("contact", {}))
    if contact_cfg.get("model", "linear") == "linear":
        return None
    pair_cfg = _profile_pair_config(contact_cfg)
    h = hashlib.sha256(canonical_json({"contact": contact_cfg, "pair": pair_cfg}).encode())
    for key in ("wheel_file", "rail_file"):
        path = Path(str(pair_cfg[key]))
        path = path if path.is_absolute() else PROJECT_ROOT / path
        if not path.is_file():
            raise ValueError(f"profiles.{key} = {pair_cfg[key]!r}: no file {path}")
        h.update(path.read_bytes())
    return h.hexdigest()


def _profile_pair_config(contact_cfg: Mapping) -> dict:
    from damperml.io import load_config_group, to_plain

    node = contact_cfg.get("profiles")
    if node is None:
        raise ValueError("contact.model = 'profile' needs contact.profiles (a conf/profiles name)")
    if isinstance(node, str):
        return dict(load_config_group("profiles", node), name=node)
    return dict(to_plain(node))


@njit(cache=True)
def _creep_table_fill(t_nodes, ab_nodes, nu_c, nx, ny, out):  # pragma: no cover - compiled
    n = t_nodes.shape[0]
    for m in range(ab_nodes.shape[0]):
        a = ab_nodes[m]
        c11 = nu_c[m, 0]
        c22 = nu_c[m, 1]
        c23 = nu_c[m, 2]
        for i in range(n):
            sx = t_nodes[i] / (1.0 - t_nodes[i] * t_nodes[i])
            for j in range(n):
                sy = t_nodes[j] / (1.0 - t_nodes[j] * t_nodes[j])
                for k in range(n):
                    sp = t_nodes[k] / (1.0 - t_nodes[k] * t_nodes[k])
                    # G = mu = N = b = 1, a = a/b: normalised creepage s = G ab C xi / (mu N)
                    fx, fy, _ = fastsim_kernel(sx / (a * c11), sy / (a * c22),
                                               sp / (a ** 1.5 * c23), a, 1.0, 1.0, 1.0, 1.0,
                                               c11, c22, c23, nx, ny, True)
                    out[m, i, j, k, 0] = fx
                    out[m, i, j, k, 1] = fy


_CREEP_TABLES: dict[tuple, np.ndarray] = {}


def normalised_creep_table(n_nodes: int = 33, poisson_ratio: float = 0.28,
                           grid: tuple[int, int] = (20, 20)) -> np.ndarray:
    """FASTSIM's tangential forces over mu N on normalised creepages (memoised per process).

    FASTSIM's force over ``mu N`` depends only on a/b and the normalised creepages
    ``s_x = G a b C11 xi / (mu N)``, ``s_y = G a b C22 eta / (mu N)``,
    ``s_phi = G (a b)^1.5 C23 phi / (mu N)`` (its flexibilities and traction bound scale so;
    ``s`` is the linear theory's force in units of mu N). Nodes: ``s = t / (1 - t^2)``, t uniform
    in ``[-t_max, t_max]`` (odd count: ``t = 0`` is a node, so no creepage gives exactly no
    force), a/b at :data:`CREEP_TABLE_AB`.

    Parameters
    ----------
    n_nodes : int
        Nodes per creepage axis (odd, >= 5).
    poisson_ratio : float
    grid : (int, int)
        FASTSIM elements per strip and strips.

    Returns
    -------
    ndarray (len(CREEP_TABLE_AB), n_nodes, n_nodes, n_nodes, 2)
        ``(F_x, F_y) / (mu N)`` on the wheel. Cached in
        ``data/cache/contact_geometry/creep_<input hash>.npy`` (5 s to compute).
    """
    if int(n_nodes) != n_nodes or n_nodes < 5 or n_nodes % 2 == 0:
        raise ValueError(f"creep_table_nodes = {n_nodes!r} must be an odd integer >= 5")
    key = (int(n_nodes), float(poisson_ratio), tuple(int(g) for g in grid))
    if key in _CREEP_TABLES:
        return _CREEP_TABLES[key]
    from damperml.io import atomic_write, canonical_json
    from damperml.sim.contact_geometry import DEFAULT_CACHE_DIR

    inputs = {"kind": "normalised_creep_table", "format": 2, "n_nodes": key[0],
              "poisson_ratio": key[1], "grid": list(key[2]), "t_max": CREEP_TABLE_T_MAX,
              "ab": list(CREEP_TABLE_AB)}
    digest = hashlib.sha256(canonical_json(inputs).encode()).hexdigest()
    path = Path(DEFAULT_CACHE_DIR) / f"creep_{digest}.npy"
    out = None
    if path.is_file():
        try:
            out = np.load(path, allow_pickle=False)
        except (OSError, ValueError):
            out = None  # unreadable: recomputed and replaced
    shape = (len(CREEP_TABLE_AB), key[0], key[0], key[0], 2)
    if out is None or out.shape != shape:
        t_nodes = np.linspace(-CREEP_TABLE_T_MAX, CREEP_TABLE_T_MAX, key[0])
        ab = np.array(CREEP_TABLE_AB)
        nu_c = np.array([kalker_table_coefficients(float(r), poisson_ratio) for r in ab])
        out = np.zeros(shape)
        _creep_table_fill(t_nodes, ab, nu_c, key[2][0], key[2][1], out)

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.save(fh, out)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, write)
    _CREEP_TABLES[key] = out
    return out


@njit(cache=True, inline="always")
def creep_table_lookup(sx, sy, sp, log_ab, creep, t_max, ab0, dab):  # pragma: no cover
    """``(F_x, F_y) / (mu N)`` at normalised creepages and ``log(a/b)``: multilinear
    interpolation of :func:`normalised_creep_table` in ``t`` (``s = t / (1 - t^2)``) and
    ``log(a/b)`` (``ab0``, ``dab``: its first node and spacing)."""
    n = creep.shape[1]
    scale = (n - 1) / (2.0 * t_max)
    i0, w0_ = _node(sx, t_max, scale, n)
    i1, w1_ = _node(sy, t_max, scale, n)
    i2, w2_ = _node(sp, t_max, scale, n)
    m, wm = _cell((log_ab - ab0) / dab, creep.shape[0])
    fx = 0.0
    fy = 0.0
    for cm in range(2):
        w0 = wm if cm else 1.0 - wm
        for ci in range(2):
            w1 = w0 * (w0_ if ci else 1.0 - w0_)
            for cj in range(2):
                w2 = w1 * (w1_ if cj else 1.0 - w1_)
                for ck in range(2):
                    w3 = w2 * (w2_ if ck else 1.0 - w2_)
                    fx += w3 * creep[m + cm, i0 + ci, i1 + cj, i2 + ck, 0]
                    fy += w3 * creep[m + cm, i0 + ci, i1 + cj, i2 + ck, 1]
    return fx, fy


@njit(cache=True, inline="always")
def _cell(u, n):  # pragma: no cover - compiled
    """Cell index and weight of position u on a uniform grid of n nodes, clamped to its ends."""
    if u < 0.0:
        u = 0.0
    elif u > n - 1:
        u = n - 1.0
    i = int(u)
    if i > n - 2:
        i = n - 2
    return i, u - i


@njit(cache=True, inline="always")
def _node(s, t_max, scale, n):  # pragma: no cover - compiled
    """Cell index and weight of a normalised creepage on the compressed axis."""
    t = 2.0 * s / (1.0 + math.sqrt(1.0 + 4.0 * s * s))   # inverse of s = t / (1 - t^2)
    if t > t_max:
        t = t_max
    elif t < -t_max:
        t = -t_max
    return _cell((t + t_max) * scale, n)


# the kernel's patch rows (kernel_rows): derived columns so that the loop needs no trig or log
KERNEL_FIELDS = ("gap_m", "cos_delta", "sin_delta", "rolling_radius_m", "arm_y_m",
                 "hertz_a_unit", "hertz_b_unit", "hertz_approach_unit", "kalker_c11",
                 "kalker_c22", "kalker_c23", "log_a_over_b")
"""Columns of :attr:`ProfileContact.patches` (last axis)."""
_GAP, _COS, _SIN, _RADIUS, _ARM_Y, _A1, _B1, _D1, _C11, _C22, _C23, _LOG_AB = range(12)
_NF = len(KERNEL_FIELDS)


def kernel_rows(patches: np.ndarray) -> np.ndarray:
    """The kernel's patch rows (:data:`KERNEL_FIELDS`) from contact-table patch rows
    (:data:`damperml.sim.contact_geometry.PATCH_FIELDS`): cos and sin of the contact angle and
    log(a/b) precomputed (interpolated linearly between rows like every other field)."""
    from damperml.sim.contact_geometry import PATCH_FIELDS

    f = {name: patches[..., PATCH_FIELDS.index(name)] for name in PATCH_FIELDS}
    cols = [f["gap_m"], np.cos(f["contact_angle_rad"]), np.sin(f["contact_angle_rad"]),
            f["rolling_radius_m"], f["arm_y_m"], f["hertz_a_unit"], f["hertz_b_unit"],
            f["hertz_approach_unit"], f["kalker_c11"], f["kalker_c22"], f["kalker_c23"],
            np.log(f["hertz_a_unit"] / f["hertz_b_unit"])]
    return np.ascontiguousarray(np.stack(cols, axis=-1))


@njit(cache=True, inline="always")
def _patch_rows(patches, side, y, y0, step, out, o):  # pragma: no cover - compiled
    """Interpolate both patches of one side at shift y (uniform grid, clamped) into
    ``out[o]`` (2, 12) (an index rather than a view: fewer reference-count updates in the
    step loop)."""
    i, w = _cell((y - y0) / step, patches.shape[0])
    for p in range(2):
        for f in range(_NF):
            out[o, p, f] = patches[i, side, p, f] * (1.0 - w) + patches[i + 1, side, p, f] * w


@njit(cache=True, inline="always")
def _share_load(rows, o, q, normal):  # pragma: no cover - compiled
    """Normal force of each patch [N] (``normal[o, :2]``) carrying the vertical wheel load
    q [N], for the patch rows ``rows[o]`` (2, 12), and its cube root (``normal[o, 2:]``,
    Hertz's semi-axes scale with it: here it comes without another root).

    Vertical penetration d of the wheel below the table's rigid pose: each patch with
    ``d > gap`` carries ``N = ((d - gap) cos(delta) / d1)^1.5`` (Hertz), and
    ``sum N cos(delta) = q`` fixes d (Newton from above on a convex increasing function)."""
    for p in range(4):
        normal[o, p] = 0.0
    if q <= 0.0:
        return
    # the patch with the smaller gap touches first; it bears alone if the other's gap exceeds
    # its single-patch approach (one cube root, shared with the normal force's)
    which = 0 if rows[o, 0, _GAP] <= rows[o, 1, _GAP] else 1
    other = 1 - which
    c = rows[o, which, _COS]
    t = np.cbrt(q / c)
    best = rows[o, which, _GAP] + rows[o, which, _D1] * t * t / c
    if rows[o, other, _GAP] >= best:  # one patch bears alone
        normal[o, which] = q / c
        normal[o, 2 + which] = t
        return
    d = best
    for _ in range(30):
        f = -q
        df = 0.0
        for p in range(2):
            e = d - rows[o, p, _GAP]
            if e > 0.0:
                c = rows[o, p, _COS]
                k = c / rows[o, p, _D1]
                base = k * e
                root = math.sqrt(base)
                f += base * root * c
                df += 1.5 * root * k * c
        step = f / df
        d -= step
        if abs(step) < 1e-12:
            break
    for p in range(2):
        e = d - rows[o, p, _GAP]
        if e > 0.0:
            base = rows[o, p, _COS] / rows[o, p, _D1] * e
            root = math.sqrt(base)
            normal[o, p] = base * root
            normal[o, 2 + p] = root  # (base^1.5)^(1/3)


@njit(cache=True, inline="always")
def profile_wheelset_contact(y_r, vy_r, psi, dpsi, kappa, q_left, q_right, law, out, wi, rows,
                             normal):  # pragma: no cover - compiled
    """Real-profile contact of one wheelset (numba): forces and per-wheel details.

    Parameters
    ----------
    y_r, vy_r, psi, dpsi, kappa, q_left, q_right : float
        As :func:`wheelset_contact` (q: vertical wheel loads [N]).
    law : ProfileContactLaw
        Scalars and tables (:func:`profile_params`).
    out : ndarray (n, 2, 8)
        ``out[wi]``, per wheel: ``F_x`` creep [N], ``F_y`` creep (lateral, track plane) [N],
        lateral normal force of the tread patch [N], of the flange patch [N], creepages
        ``xi``, ``eta`` of the more loaded patch [-], T-gamma (sum over patches) [N], normal
        force of the flange patch [N].
    wi : int
        The wheelset's row of ``out`` (an index rather than a view, as every array argument
        of the step loop's functions).
    rows, normal : ndarray (2, 2, 12), (2, 4)
        Scratch space (interpolated patch rows; per side the patches' normal forces [N] and
        their cube roots, :func:`_share_load`).

    Returns
    -------
    fy, mz : float
        Total lateral force [N] and yaw moment [N m] of the contact on the wheelset.
    """
    v = law.speed_m_s
    r0 = law.r0
    mu = law.mu
    g_mod = law.shear_modulus_Pa
    y0 = law.y0_m
    step = law.step_m
    q_step = law.q_step_N
    ab0 = law.log_ab0
    dab = law.dlog_ab
    t_max = law.t_max
    map_y0 = law.map_y0_m
    patches = law.patches
    rail_shift = law.rail_shift
    creep = law.creep
    n_y = rail_shift.shape[1]
    n_q = rail_shift.shape[2]
    for side in range(2):
        q = q_left if side == 0 else q_right
        # shift relative to the deflected rail: bilinear in (y_r, q) on the map's nodes
        i, w = _cell((y_r - map_y0) / step, n_y)
        j, wq = _cell(q / q_step, n_q)
        y_c = y_r + ((rail_shift[side, i, j] * (1.0 - w) + rail_shift[side, i + 1, j] * w)
                     * (1.0 - wq) + (rail_shift[side, i, j + 1] * (1.0 - w)
                                     + rail_shift[side, i + 1, j + 1] * w) * wq)
        _patch_rows(patches, side, y_c, y0, step, rows, side)
        _share_load(rows, side, q, normal)
    # wheelset rotation from the mean rolling radius of the loaded patches
    r_sum = 0.0
    for side in range(2):
        n_tot = normal[side, 0] + normal[side, 1]
        if n_tot > 0.0:
            r_sum += (normal[side, 0] * rows[side, 0, _RADIUS]
                      + normal[side, 1] * rows[side, 1, _RADIUS]) / n_tot
        else:
            r_sum += rows[side, 0, _RADIUS]
    r_m = 0.5 * r_sum
    yaw_rate = dpsi / v + kappa
    fy_total = 0.0
    mz_total = 0.0
    for side in range(2):
        s = 1.0 if side == 0 else -1.0
        for f in range(8):
            out[wi, side, f] = 0.0
        n_max = -1.0
        for p in range(2):
            nn = normal[side, p]
            sd = rows[side, p, _SIN]
            cd = rows[side, p, _COS]
            arm = rows[side, p, _ARM_Y]
            xi = -(rows[side, p, _RADIUS] - r_m) / r0 - arm * yaw_rate
            eta = (vy_r / v - psi) * cd
            phi = -s * sd / r_m + yaw_rate * cd
            fx = 0.0
            fs = 0.0
            if nn > 0.0:
                n13 = normal[side, 2 + p]
                a = rows[side, p, _A1] * n13
                b = rows[side, p, _B1] * n13
                ab = a * b
                scale = g_mod * ab / (mu * nn)
                nx_, ny_ = creep_table_lookup(
                    scale * rows[side, p, _C11] * xi, scale * rows[side, p, _C22] * eta,
                    scale * math.sqrt(ab) * rows[side, p, _C23] * phi, rows[side, p, _LOG_AB],
                    creep, t_max, ab0, dab)
                fx = mu * nn * nx_
                fs = mu * nn * ny_
            lat_n = -s * nn * sd
            fy_creep = fs * cd
            out[wi, side, 0] += fx
            out[wi, side, 1] += fy_creep
            out[wi, side, 2 + p] = lat_n
            out[wi, side, 6] += abs(fx * xi) + abs(fs * eta)
            if nn > n_max:
                n_max = nn
                out[wi, side, 4] = xi
                out[wi, side, 5] = eta / cd
            fy_total += fy_creep + lat_n
            mz_total += -arm * fx
        out[wi, side, 7] = normal[side, 1]
    return fy_total, mz_total


@njit(cache=True)
def _flange_push(patches, side, y_fine, q, y0, step, out):  # pragma: no cover - compiled
    """Lateral force [N] of the flange patch's normal force on its rail (outwards, >= 0) at
    the shifts y_fine and wheel load q."""
    rows = np.empty((1, 2, _NF))
    nrm = np.empty((1, 4))
    for k in range(y_fine.shape[0]):
        _patch_rows(patches, side, y_fine[k], y0, step, rows, 0)
        _share_load(rows, 0, q, nrm)
        out[k] = nrm[0, 1] * rows[0, 1, _SIN]


@njit(cache=True)
def _stable_roots(y_rows, y_fine, push, k, sign, out):  # pragma: no cover - compiled
    """Per y_r in y_rows: the shift y_c against the deflected rail (see rail_deflection_map)."""
    nf = y_fine.shape[0]
    for i in range(y_rows.shape[0]):
        y_r = y_rows[i]
        prev_h = 1.0
        prev_y = 0.0
        found = False
        for jj in range(nf):
            # towards the flange: ascending y for the left wheel, descending for the right
            j = jj if sign > 0 else nf - 1 - jj
            y_c = y_fine[j]
            if sign * (y_c - y_r) > 0.0:
                # passed y_r (h(y_r) = -F(y_r) <= 0): the root lies in the last interval
                h_r = -push[j]
                if h_r >= 0.0 or prev_h <= 0.0:
                    out[i] = 0.0
                else:
                    frac = prev_h / (prev_h - h_r)
                    out[i] = min(0.0, sign * (prev_y + frac * (y_r - prev_y) - y_r)) * sign
                found = True
                break
            h = k * sign * (y_r - y_c) - push[j]
            if h <= 0.0:
                if jj == 0 or prev_h == h:
                    out[i] = y_c - y_r
                else:
                    frac = prev_h / (prev_h - h)
                    out[i] = prev_y + frac * (y_c - prev_y) - y_r
                found = True
                break
            prev_h = h
            prev_y = y_c
        if not found:  # the rail yields beyond the table: the wheel at the table's end
            out[i] = (y_fine[nf - 1] if sign > 0 else y_fine[0]) - y_r


def rail_deflection_map(table: Any, rail_lateral_stiffness_N_m: float,
                        load_nodes_N: Sequence[float] = LOAD_NODES_N, y_max_m: float = 0.03,
                        substeps: int = 20, patches: np.ndarray | None = None) -> np.ndarray:
    """Shift change by the rail's lateral deflection under the flange patch's normal force.

    The table's contact is rigid; against a flange a rigid rail would be a wall (the flange
    patch's lateral force rises from 0 to ``Q tan(delta)`` within a tenth of a millimetre).
    The rail (with its fastenings) gives way laterally with stiffness ``k`` under the lateral
    component of the flange patch's normal force, ``F(y_c) = N_f sin(delta_f)``, so the
    wheelset at ``y_r`` touches the deflected rail as the table's wheelset at ``y_c`` does:
    left ``y_c = y_r - u`` with ``k u = F_left(y_c)`` (right: ``y_c = y_r + u``). Of several
    roots the stable one on the rising flank of F (the first met coming from the centre); once
    the lateral demand exceeds the flank's largest ``Q tan(delta)``, the next one, on the
    falling branch towards the flange tip: the wheel climbs. The tread's normal force and the
    creep forces do not deflect the rail (the tread's geometry, and the equivalent conicity,
    stay the table's).

    Parameters
    ----------
    table : ContactTable
    rail_lateral_stiffness_N_m : float
        k [N/m] of one rail, > 0.
    load_nodes_N : sequence of float
        Wheel loads of the map's second axis [N], uniform from 0.
    y_max_m : float
        The map's y_r axis: ``-y_max_m ... y_max_m`` at the table's step (beyond the table:
        the rail's deflection reaches ``Q tan(delta) / k``, 7-20 mm).
    substeps : int
        Evaluation points of F per table row.
    patches : ndarray, optional
        Kernel rows (:func:`kernel_rows`) to use instead of the table's.

    Returns
    -------
    ndarray (2, n_map, len(load_nodes_N))
        ``y_c - y_r`` [m] per side, y_r node and load.
    """
    k = float(rail_lateral_stiffness_N_m)
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"contact.rail_lateral_stiffness_N_m = {rail_lateral_stiffness_N_m!r} "
                         "must be a finite number > 0")
    patches = kernel_rows(table.patches) if patches is None else np.ascontiguousarray(patches)
    y_rows = table.y_m
    n = y_rows.size
    half = round(y_max_m / table.step_m)
    y_map = table.step_m * np.arange(-half, half + 1)
    y_fine = np.linspace(y_rows[0], y_rows[-1], (n - 1) * substeps + 1)
    out = np.zeros((2, y_map.size, len(load_nodes_N)))
    push = np.empty(y_fine.size)
    col = np.empty(y_map.size)
    for side, sign in ((0, 1.0), (1, -1.0)):
        for jq, q in enumerate(load_nodes_N):
            if q <= 0.0:
                continue
            _flange_push(patches, side, y_fine, float(q), float(table.y0_m),
                         float(table.step_m), push)
            _stable_roots(y_map, y_fine, push, k, sign, col)
            out[side, :, jq] = col
    return out


def _describing_gain(y_grid: np.ndarray, values: np.ndarray, amplitude_m: float,
                     n_samples: int = 720) -> float:
    """Slope of the least-squares line through ``values(A sin t)`` over a period (EN 15302's
    regression, as :func:`damperml.sim.contact_geometry.equivalent_conicity`)."""
    t = 2.0 * math.pi * (np.arange(n_samples) + 0.5) / n_samples
    y = amplitude_m * np.sin(t)
    v = np.interp(y, y_grid, values)
    yc, vc = y - y.mean(), v - v.mean()
    return float(yc @ vc) / float(yc @ yc)


def linearised_profile_contact(table: Any, static_wheel_load_N: float, amplitude_m: float,
                               shear_modulus_Pa: float) -> tuple[float, float, float, float]:
    """The linear contact of a profile pair about the centred wheelset (quasi-linearised).

    The rolling-radius difference of S1002/UIC60 1:40 has a kink at the centre (the tread's
    contact point jumps on the rail head: 0.6 at 0.5 mm, 0.37 at 1 mm), so its derivative at 0
    is no linearisation; as EN 15302 does, the conicity is the regression slope over a
    sinusoid of ``amplitude_m`` (:func:`damperml.sim.contact_geometry.equivalent_conicity`),
    and the gravitational stiffness the same regression of the lateral normal force
    ``-sum_s Q tan(delta_s)`` at the static load. The creep coefficients are Kalker's of the
    centred tread patch at the static load (Hertz from the table).

    Returns
    -------
    conicity : float
        lambda_e [-].
    f11, f22 : float
        [N].
    K_gy : float
        Lateral gravitational stiffness of the wheelset [N/m] (restoring > 0).
    """
    from damperml.sim.contact_geometry import equivalent_conicity

    lam = float(equivalent_conicity(table, [amplitude_m])[0])
    angles = table.field("contact_angle_rad")
    pick = np.argmin(table.field("gap_m"), axis=2)
    bearing = np.take_along_axis(angles, pick[..., None], axis=2)[..., 0]
    lateral = -static_wheel_load_N * (np.tan(bearing[:, 0]) - np.tan(bearing[:, 1]))
    k_gy = -_describing_gain(table.y_m, lateral, amplitude_m)
    i0 = int(np.argmin(np.abs(table.y_m)))
    row = table.patches[i0, 0, 0]
    names = ("contact_angle_rad", "hertz_a_unit", "hertz_b_unit", "kalker_c11", "kalker_c22")
    from damperml.sim.contact_geometry import PATCH_FIELDS

    delta, a1, b1, c11, c22 = (float(row[PATCH_FIELDS.index(k)]) for k in names)
    n13 = (static_wheel_load_N / math.cos(delta)) ** (1.0 / 3.0)
    ab = a1 * b1 * n13 * n13
    return lam, shear_modulus_Pa * ab * c11, shear_modulus_Pa * ab * c22, k_gy


CANDIDATE_EXTENSION_GAP_M = 3.0e-3
"""A patch is continued into the rows where its region has no candidate until its gap
reaches this [m], beyond any wheel's vertical penetration (1.2 mm for 160 kN on the flange
flank) (:func:`extend_candidates`)."""


def extend_candidates(patches: np.ndarray, step_m: float,
                      far_gap_m: float = CANDIDATE_EXTENSION_GAP_M,
                      min_slope: float = 0.2) -> np.ndarray:
    """Continue each patch for some rows into the table rows where it has no candidate.

    The rigid table stores a region without a local gap minimum as out of contact
    (:data:`damperml.sim.contact_geometry.NO_CANDIDATE_GAP_M`). Where such a candidate appears
    (S1002: the flange root at 4.5 mm, the tread's end at 5.0 mm) its gap is already below the
    other patch's Hertz approach (0.06 against 0.074 mm at the static load), so with elastic
    load sharing the patch would take about 2 kN within a micrometre: a jump of the contact
    force. Here the patch is continued from its last real row: the gap linearly extrapolated,
    growing away from it (at least ``min_slope`` m/m, the difference of the tread's and the
    flange root's slopes), the other fields copied, until the gap reaches ``far_gap_m``; the
    onset and the end of two-point contact become continuous.

    Parameters
    ----------
    patches : ndarray (n, 2, 2, F)
        :attr:`ContactTable.patches` (not modified).
    step_m : float
        The table's row spacing [m].
    far_gap_m : float
    min_slope : float

    Returns
    -------
    ndarray
        A copy with the continued rows.
    """
    from damperml.sim.contact_geometry import NO_CANDIDATE_GAP_M

    out = np.array(patches, dtype=float, copy=True)
    n = out.shape[0]
    for side in range(out.shape[1]):
        for p in range(out.shape[2]):
            gap = patches[:, side, p, _GAP]
            valid = gap < 0.5 * NO_CANDIDATE_GAP_M
            for i in range(n):
                if not valid[i]:
                    continue
                for direction in (-1, 1):
                    j = i + direction
                    if not (0 <= j < n) or valid[j]:
                        continue  # not a border row in this direction
                    k = i - direction
                    slope = abs(gap[i] - gap[k]) if 0 <= k < n and valid[k] else 0.0
                    slope = max(slope, min_slope * step_m)  # per row
                    m = 0
                    while True:
                        m += 1
                        j = i + direction * m
                        g = gap[i] + slope * m
                        if not (0 <= j < n) or valid[j] or g > far_gap_m:
                            break
                        if g < out[j, side, p, _GAP]:
                            out[j, side, p] = patches[i, side, p]
                            out[j, side, p, _GAP] = g
    return out


_PROFILE_TABLES: dict[str, tuple] = {}


def load_profile_contact(contact_cfg: Mapping, static_wheel_load_N: float) -> ProfileContact:
    """Build the :class:`ProfileContact` of a ``contact`` config at a static wheel load.

    The contact table comes from :func:`damperml.sim.contact_geometry.contact_table` (cached
    on disk by its input hash), the creep table from :func:`normalised_creep_table`; both and
    the rail-deflection map are kept per process (keyed by the config), the linearisation is
    recomputed per static load (payload).
    """
    from damperml.io import canonical_json, to_plain
    from damperml.sim.contact_geometry import contact_table
    from damperml.sim.profiles import ProfilePair

    cfg = dict(to_plain(contact_cfg))
    pair_cfg = _profile_pair_config(cfg)
    key = hashlib.sha256(canonical_json({"contact": cfg, "pair": pair_cfg}).encode()).hexdigest()
    g_mod = float(cfg.get("shear_modulus_Pa", 82.0e9))
    nu = float(cfg.get("poisson_ratio", 0.28))
    if key not in _PROFILE_TABLES:
        pair = ProfilePair.from_config(pair_cfg, str(pair_cfg.get("name", "")))
        table = contact_table(pair, float(cfg["table_y_max_m"]), float(cfg["table_step_m"]),
                              shear_modulus_Pa=g_mod, poisson_ratio=nu)
        patches = kernel_rows(extend_candidates(table.patches, table.step_m))
        grid = tuple(int(v) for v in cfg["fastsim_grid"])
        creep = normalised_creep_table(int(cfg["creep_table_nodes"]), nu, grid)
        shift = rail_deflection_map(table, float(cfg["rail_lateral_stiffness_N_m"]),
                                    patches=patches)
        _PROFILE_TABLES[key] = (table, patches, creep, shift,
                                str(contact_input_digest({"contact": cfg})))
    table, patches, creep, shift, digest = _PROFILE_TABLES[key]
    lam, f11, f22, k_gy = linearised_profile_contact(
        table, static_wheel_load_N, float(cfg["linearisation_amplitude_m"]), g_mod)
    return ProfileContact(table=table, patches=patches,
                          rail_shift=np.ascontiguousarray(shift), creep=creep,
                          t_max=CREEP_TABLE_T_MAX, ab_nodes=CREEP_TABLE_AB, conicity=lam,
                          f11=f11, f22=f22, K_gy=k_gy, digest=digest)


def profile_params(pc: ProfileContact, speed_m_s: float, r0: float, b0: float, mu: float,
                   shear_modulus_Pa: float) -> ProfileContactLaw:
    """The compiled step loop's :class:`ProfileContactLaw` of ``pc`` at a speed [m/s]."""
    ab = np.log(np.asarray(pc.ab_nodes))
    # the scalars as float64 values, as they were when they travelled in one float vector
    scalars = np.array([speed_m_s, pc.f11, pc.f22, pc.conicity, r0, b0, mu, shear_modulus_Pa,
                        pc.K_gy, pc.table.y0_m, pc.table.step_m,
                        LOAD_NODES_N[1] - LOAD_NODES_N[0], ab[0], ab[1] - ab[0], pc.t_max,
                        -pc.table.step_m * ((pc.rail_shift.shape[1] - 1) // 2)])
    return ProfileContactLaw(*(float(v) for v in scalars), patches=pc.patches,
                             rail_shift=pc.rail_shift, creep=pc.creep)
