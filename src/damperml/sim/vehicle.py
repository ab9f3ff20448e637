"""Linearised 4-axle coach (Manchester benchmark vehicle 1, Tab. 1 of Melnik et al.).

Seven rigid bodies move in track-following frames (each body's frame follows the track
centreline at the body's own position, canted with the track):

* carbody and two bogie frames: longitudinal x, lateral y, vertical z, roll, pitch, yaw
  (6 DOF each; x is kept so that longitudinal elements - traction rods, primary longitudinal
  springs - do not add a spurious pitch stiffness, see docs/vehicle.md),
* four wheelsets: lateral y and yaw (2 DOF each). Their vertical motion and roll are prescribed
  by the rigid rails (``z = (zL + zR)/2``, ``roll = (zL - zR)/(2 b0)``); their longitudinal
  motion is held by the longitudinal creep.

26 DOF, 52 states. The equations are assembled once from a list of :class:`ForceElement`: each
element (spring and/or damper along a direction between two bodies at one attachment point)
adds ``k J^T J`` and ``c J^T J`` to the stiffness and damping of the extended coordinate vector
``[q, u]`` (u: prescribed inputs, see :data:`INPUT_NAMES`), where ``J`` is the element's
kinematic Jacobian. Curvature geometry enters the same way: each body's track frame is offset
and yawed relative to the vehicle's reference frame (carbody centre) by the track's heading
change, so suspension deflections in a curve include the quasi-static curving terms. Contact
terms (linear creep, gravitational stiffness) are added by :mod:`damperml.sim.contact`; the
nonlinear contact, flange and bump-stop forces enter through the matrix ``L_nl``.

Roll is a right-handed rotation about x (positive lowers the right side, y < 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from damperml.channels import SensorLayout
from damperml.io import load_config_group, to_plain
from damperml.scenarios import ComponentFaults
from damperml.schema import VEHICLE, validate
from damperml.sim.contact import (
    ContactParameters,
    ProfileContact,
    gravitational_stiffness,
    kalker_coefficients,
    load_profile_contact,
)

__all__ = [
    "BODIES",
    "DOF_NAMES",
    "INPUT_NAMES",
    "NL_NAMES",
    "N_DOF",
    "N_INPUT",
    "Body",
    "CoachModel",
    "ForceElement",
    "LinearSystem",
    "eigenvalue_figure",
    "load_vehicle",
    "modes",
    "modes_table",
    "sensor_matrices",
    "vehicle_config",
]

BODIES: tuple[str, ...] = ("carbody", "bogie1", "bogie2", "ws1", "ws2", "ws3", "ws4")
RIGID_DOFS: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")
WHEELSET_DOFS: tuple[str, ...] = ("y", "yaw")

DOF_NAMES: tuple[str, ...] = tuple(
    [f"{b}_{d}" for b in BODIES[:3] for d in RIGID_DOFS]
    + [f"{b}_{d}" for b in BODIES[3:] for d in WHEELSET_DOFS]
)
"""The 26 degrees of freedom, in state order (displacements; velocities follow)."""

INPUT_NAMES: tuple[str, ...] = tuple(
    [f"ws{i}_{k}" for i in range(1, 5) for k in ("z", "roll")]
    + [f"ws{i}_track_y" for i in range(1, 5)]
    + [f"ws{i}_curvature" for i in range(1, 5)]
    + [f"{b}_frame_{k}" for b in BODIES for k in ("y", "roll", "yaw")]
    + [f"{b}_anc" for b in BODIES]
)
"""Prescribed inputs u (44): wheelset vertical [m] and roll [rad] from the rails, rails' mean
lateral alignment at each wheelset as seen from the axle centre (``(yL + yR)/2 - r0 roll``) [m], curvature at each wheelset [1/m], each body's track
frame offset [m], roll [rad] and yaw [rad] relative to the reference frame, and each body's
non-compensated lateral acceleration ``V^2 kappa - g cant / (2 b0)`` [m/s^2]."""

N_DOF = len(DOF_NAMES)
N_INPUT = len(INPUT_NAMES)
NL_NAMES: tuple[str, ...] = tuple(
    [f"ws{i}_dFy" for i in range(1, 5)] + [f"ws{i}_dMz" for i in range(1, 5)]
    + ["bumpstop1", "bumpstop2"]
)
"""Nonlinear generalised forces: per wheelset the lateral force [N] and yaw moment [N m] that
the saturated creep and flange forces add to the linear creep, and the two bump-stop forces [N]."""


def _skew(r: np.ndarray) -> np.ndarray:
    """Matrix S with ``S @ theta == r x theta``."""
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True)
class ForceElement:
    """A linear spring/damper between two bodies.

    Parameters
    ----------
    name : str
    body_i, body_j : str
        Bodies (from :data:`BODIES`); the deflection is ``motion(j) - motion(i)``.
    point_m : tuple of 3 float
        Attachment point (x forward of the carbody centre, y left, z above rail) [m], the
        same on both bodies (zero-length element at static equilibrium).
    direction : tuple of 3 float
        Unit vector of the element's line of action (translational) or rotation axis.
    stiffness : float
        [N/m] or [N m/rad].
    damping : float
        [N s/m] or [N m s/rad].
    rotational : bool
        True for a torsional element acting on the relative rotation about ``direction``.
    preload_N : float
        Static compressive force along z [N] (vertical springs): adds the geometric roll and
        pitch stiffness of the tilting support forces. It is the weight the element carries,
        so a weakened spring keeps it (its deflection changes, not its load).
    stiffness_component, damping_component : str
        The names of the element's stiffness and damping in
        :data:`damperml.components.COMPONENTS` ("" for none): what a fault addresses.
    """

    name: str
    body_i: str
    body_j: str
    point_m: tuple[float, float, float]
    direction: tuple[float, float, float]
    stiffness: float = 0.0
    damping: float = 0.0
    rotational: bool = False
    preload_N: float = 0.0
    stiffness_component: str = ""
    damping_component: str = ""


@dataclass
class Body:
    """Rigid body: mass [kg], inertias [kg m^2], CG position (x [m] from carbody centre, z [m])."""

    name: str
    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    x_m: float
    z_m: float


def _cfg_get(cfg: Mapping, *keys: str) -> float:
    """The number at ``cfg[keys[0]][keys[1]]...``: present and finite, as :data:`VEHICLE`
    guarantees (checked at the top of :class:`CoachModel`)."""
    node: Any = cfg
    for k in keys:
        node = node[k]
    return float(node)


@dataclass
class LinearSystem:
    """The linearised coach at one speed: ``M q'' + C q' + K q = F_u u + F_ud u' + L_nl g``.

    State-space form ``x' = A x + B [u; u'] + G g`` with ``x = [q; q']``.

    Attributes
    ----------
    M, C, K : ndarray, (26, 26)
        Mass, damping (suspension + creep) and stiffness (suspension + geometric + creep +
        gravitational) matrices.
    F_u, F_ud : ndarray, (26, 44)
        Generalised forces per unit input and input rate.
    L_nl : ndarray, (26, 10)
        Generalised forces per unit nonlinear force (:data:`NL_NAMES`).
    A : ndarray, (52, 52); B : ndarray, (52, 88); G : ndarray, (52, 10)
    speed_m_s : float
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F_u: np.ndarray
    F_ud: np.ndarray
    L_nl: np.ndarray
    speed_m_s: float
    A: np.ndarray = field(init=False)
    B: np.ndarray = field(init=False)
    G: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.M.shape[0]
        minv = np.linalg.inv(self.M)
        self.A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ self.K, -minv @ self.C]])
        self.B = np.vstack([np.zeros((n, 2 * N_INPUT)), minv @ np.hstack([self.F_u, self.F_ud])])
        self.G = np.vstack([np.zeros((n, self.L_nl.shape[1])), minv @ self.L_nl])

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues [1/s] of A (52, complex)."""
        return np.linalg.eigvals(self.A)


class CoachModel:
    """The coach, assembled once from its force elements.

    Parameters
    ----------
    params : mapping
        The ``vehicle`` config (``conf/vehicle/manchester_coach.yaml``).
    faults : ComponentFaults, DamperFractions, mapping, sequence of 8 float or None
        Degraded suspension components as fractions of nominal
        (:class:`damperml.scenarios.ComponentFaults`: component names, or corners for the
        primary vertical dampers; 8 floats are the eight primary vertical dampers); None: all
        nominal.
    checked : bool
        ``params`` are a checked coach's (``CoachModel.params``, or those with a payload
        added): not validated again.

    Attributes
    ----------
    M : ndarray (26, 26)
        Mass matrix [kg, kg m^2].
    K_ext, C_ext : ndarray (70, 70)
        Suspension stiffness and damping of the extended coordinates ``[q, u]``.
    K, C : ndarray (26, 26)
        The q-block of the suspension (+ geometric) stiffness and damping.
    elements : list of ForceElement
    faults : ComponentFaults
    damper_fractions : ndarray (8,)
        The primary vertical dampers' fractions of c_nom (the study's view of ``faults``).
    sensors : SensorLayout
        The accelerometers (``vehicle.sensors``), the columns of every acceleration array.
    dof_names, input_names : tuple of str
    static_wheel_load_N : float
        Q0 = total weight / 8.
    """

    dof_names = DOF_NAMES
    input_names = INPUT_NAMES

    def __init__(self, params: Mapping, faults: Any = None, *, checked: bool = False) -> None:
        self.params = to_plain(params)
        # every key read below (damperml.schema), once: a coach derived from a checked one
        # (another fault, a payload) says so
        p = self.params if checked else validate(self.params, VEHICLE, "vehicle")
        self.faults = ComponentFaults(faults)
        self.damper_fractions = np.array(self.faults.damper_fractions)
        self.g = float(p["gravity_m_s2"])
        g = self.g
        self.contact = ContactParameters.from_config(p["contact"])
        geo = lambda k: _cfg_get(p, "geometry", k)
        self.r0 = geo("wheel_radius_m")
        self.b0 = geo("contact_half_distance_m")
        self.a_bogie = geo("bogie_pivot_half_spacing_m")
        self.a_wheel = geo("wheelbase_half_m")
        self.y_primary = geo("primary_lateral_half_spacing_m")
        self.y_secondary = geo("secondary_lateral_half_spacing_m")
        self.h_body = geo("carbody_cg_height_m")
        self.h_bogie = geo("bogie_cg_height_m")
        self.h_axle = geo("axle_height_m")
        self.h_secondary = geo("secondary_height_m")
        self.h_rod = geo("traction_rod_height_m")
        m_c = _cfg_get(p, "mass", "carbody_kg")
        m_b = _cfg_get(p, "mass", "bogie_kg")
        m_w = _cfg_get(p, "mass", "wheelset_kg")
        for name, v in (("carbody_kg", m_c), ("bogie_kg", m_b), ("wheelset_kg", m_w)):
            if v <= 0:
                raise ValueError(f"vehicle config: mass.{name} = {v!r} must be > 0")
        inertia = lambda b, k: _cfg_get(p, "inertia", f"{b}_{k}_kgm2")
        ab, aw = self.a_bogie, self.a_wheel
        self.bodies = {
            "carbody": Body("carbody", m_c, (inertia("carbody", "roll"), inertia("carbody", "pitch"),
                                             inertia("carbody", "yaw")), 0.0, self.h_body),
            "bogie1": Body("bogie1", m_b, (inertia("bogie", "roll"), inertia("bogie", "pitch"),
                                           inertia("bogie", "yaw")), ab, self.h_bogie),
            "bogie2": Body("bogie2", m_b, (inertia("bogie", "roll"), inertia("bogie", "pitch"),
                                           inertia("bogie", "yaw")), -ab, self.h_bogie),
        }
        for i, x in enumerate((ab + aw, ab - aw, -ab + aw, -ab - aw), start=1):
            self.bodies[f"ws{i}"] = Body(f"ws{i}", m_w, (inertia("wheelset", "roll"), 0.0,
                                                         inertia("wheelset", "yaw")), x, self.h_axle)
        self.total_mass_kg = m_c + 2 * m_b + 4 * m_w
        self.static_wheel_load_N = self.total_mass_kg * g / 8.0
        self.f11, self.f22, self.f23 = kalker_coefficients(self.contact, self.static_wheel_load_N)
        self.conicity = self.contact.conicity
        self.contact_model = str(p["contact"].get("model", "linear"))
        self.profile_contact: ProfileContact | None = None
        if self.contact_model == "profile":
            # linear part about the centred wheelset from the profile tables (quasi-linearised
            # at contact.linearisation_amplitude_m); the rest is the nonlinear contact force
            pc = load_profile_contact(p["contact"], self.static_wheel_load_N)
            self.profile_contact = pc
            self.conicity, self.f11, self.f22 = pc.conicity, pc.f11, pc.f22
        self.K_gy, self.K_gpsi = gravitational_stiffness(
            2 * self.static_wheel_load_N, self.conicity, self.b0)
        if self.profile_contact is not None:
            self.K_gy = self.profile_contact.K_gy

        self.n_ext = N_DOF + N_INPUT
        self._body_maps = {b: self._body_map(b) for b in BODIES}
        self._frame_maps = {b: self._frame_map(b) for b in BODIES}
        self.elements = self._build_elements()
        self.bump_elements = self._bump_stop_elements()
        self._assemble()
        self.sensors = self._sensor_layout()

    # -- kinematics ----------------------------------------------------------------------

    def _body_map(self, body: str) -> np.ndarray:
        """6 x n_ext selection: the body's (x, y, z, roll, pitch, yaw) in extended coordinates."""
        t = np.zeros((6, self.n_ext))
        if body.startswith("ws"):
            i = int(body[2:])
            t[1, DOF_NAMES.index(f"{body}_y")] = 1.0
            t[5, DOF_NAMES.index(f"{body}_yaw")] = 1.0
            t[2, N_DOF + INPUT_NAMES.index(f"ws{i}_z")] = 1.0
            t[3, N_DOF + INPUT_NAMES.index(f"ws{i}_roll")] = 1.0
        else:
            for k, d in enumerate(RIGID_DOFS):
                t[k, DOF_NAMES.index(f"{body}_{d}")] = 1.0
        return t

    def _frame_map(self, body: str) -> np.ndarray:
        t = np.zeros((6, self.n_ext))
        t[1, N_DOF + INPUT_NAMES.index(f"{body}_frame_y")] = 1.0
        t[3, N_DOF + INPUT_NAMES.index(f"{body}_frame_roll")] = 1.0
        t[5, N_DOF + INPUT_NAMES.index(f"{body}_frame_yaw")] = 1.0
        return t

    def point_jacobian(self, body: str, point_m: Sequence[float], with_frame: bool = True) -> np.ndarray:
        """Displacement of a body-fixed point in extended coordinates.

        Parameters
        ----------
        body : str
        point_m : 3 floats
            Point (x, y, z) [m] in vehicle coordinates (z above rail).
        with_frame : bool
            Include the motion of the body's track frame relative to the reference frame.

        Returns
        -------
        ndarray, (3, n_ext)
            ``u_P = t + theta x r`` (small rotations) for the body, plus the same for its
            track frame about the rail-level centreline point under the body.
        """
        b = self.bodies[body]
        p = np.asarray(point_m, dtype=float)
        tb = self._body_maps[body]
        jac = tb[:3] - _skew(p - np.array([b.x_m, 0.0, b.z_m])) @ tb[3:]
        if with_frame:
            tf = self._frame_maps[body]
            jac = jac + tf[:3] - _skew(p - np.array([b.x_m, 0.0, 0.0])) @ tf[3:]
        return jac

    def element_jacobian(self, e: ForceElement) -> np.ndarray:
        """Row (n_ext,) mapping extended coordinates to the element's deflection."""
        n = np.asarray(e.direction, dtype=float)
        if e.rotational:
            rot = lambda b: self._body_maps[b][3:] + self._frame_maps[b][3:]
            return n @ (rot(e.body_j) - rot(e.body_i))
        return n @ (self.point_jacobian(e.body_j, e.point_m) - self.point_jacobian(e.body_i, e.point_m))

    # -- elements ------------------------------------------------------------------------

    def _build_elements(self) -> list[ForceElement]:
        p, g = self.params, self.g
        ex, ey, ez = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
        pri = lambda k: _cfg_get(p, "primary", k)
        sec = lambda k: _cfg_get(p, "secondary", k)
        m_c = self.bodies["carbody"].mass_kg
        m_b = self.bodies["bogie1"].mass_kg
        pre_primary = (m_c / 2 + m_b) * g / 4
        pre_secondary = m_c * g / 4
        els: list[ForceElement] = []
        for i in range(1, 5):
            ws = f"ws{i}"
            bogie = "bogie1" if i <= 2 else "bogie2"
            x = self.bodies[ws].x_m
            for side, sy in (("L", 1.0), ("R", -1.0)):
                pt = (x, sy * self.y_primary, self.h_axle)
                tag = f"{i}{side}"
                els += [
                    ForceElement(f"primary_long_{tag}", ws, bogie, pt, ex,
                                 pri("k_longitudinal_N_m"), pri("c_longitudinal_Ns_m"),
                                 stiffness_component=f"primary.k_longitudinal.{tag}",
                                 damping_component=f"primary.c_longitudinal.{tag}"),
                    ForceElement(f"primary_lat_{tag}", ws, bogie, pt, ey,
                                 pri("k_lateral_N_m"), pri("c_lateral_Ns_m"),
                                 stiffness_component=f"primary.k_lateral.{tag}",
                                 damping_component=f"primary.c_lateral.{tag}"),
                    ForceElement(f"primary_vert_spring_{tag}", ws, bogie, pt, ez,
                                 pri("k_vertical_N_m"), 0.0, preload_N=pre_primary,
                                 stiffness_component=f"primary.k_vertical.{tag}"),
                    ForceElement(f"primary_damper_{tag}", ws, bogie, pt, ez, 0.0,
                                 pri("c_vertical_Ns_m"),
                                 damping_component=f"primary.c_vertical.{tag}"),
                ]
        for k, bogie in enumerate(("bogie1", "bogie2"), start=1):
            x = self.bodies[bogie].x_m
            for side, sy in (("L", 1.0), ("R", -1.0)):
                pt = (x, sy * self.y_secondary, self.h_secondary)
                place = f"{bogie}.{'left' if side == 'L' else 'right'}"
                els += [
                    ForceElement(f"secondary_long_{k}{side}", bogie, "carbody", pt, ex,
                                 sec("k_longitudinal_N_m"), 0.0,
                                 stiffness_component=f"secondary.k_longitudinal.{place}"),
                    ForceElement(f"secondary_lat_spring_{k}{side}", bogie, "carbody", pt, ey,
                                 sec("k_lateral_N_m"), 0.0,
                                 stiffness_component=f"secondary.k_lateral.{place}"),
                    ForceElement(f"secondary_vert_{k}{side}", bogie, "carbody", pt, ez,
                                 sec("k_vertical_N_m"), sec("c_vertical_Ns_m"),
                                 preload_N=pre_secondary,
                                 stiffness_component=f"secondary.k_vertical.{place}",
                                 damping_component=f"secondary.c_vertical.{place}"),
                ]
            centre = (x, 0.0, self.h_secondary)
            els += [
                ForceElement(f"secondary_lat_damper_{k}", bogie, "carbody", centre, ey, 0.0,
                             sec("c_lateral_Ns_m"),
                             damping_component=f"secondary.c_lateral.{bogie}"),
                ForceElement(f"traction_rod_{k}", bogie, "carbody", (x, 0.0, self.h_rod), ex,
                             _cfg_get(p, "traction_rod", "k_N_m"), _cfg_get(p, "traction_rod", "c_Ns_m"),
                             stiffness_component=f"traction_rod.k.{bogie}",
                             damping_component=f"traction_rod.c.{bogie}"),
                ForceElement(f"secondary_yaw_bending_{k}", bogie, "carbody", centre, ez,
                             2 * sec("k_yaw_bending_Nm_rad"), 0.0, rotational=True,
                             stiffness_component=f"secondary.k_yaw_bending.{bogie}"),
                ForceElement(f"anti_roll_bar_{k}", bogie, "carbody", centre, ex,
                             sec("anti_roll_bar_Nm_rad"), 0.0, rotational=True,
                             stiffness_component=f"secondary.k_anti_roll.{bogie}"),
            ]
        return [self._degraded(e) for e in els]

    def _degraded(self, e: ForceElement) -> ForceElement:
        """The element with its stiffness and damping scaled by the faults that name them."""
        k = self.faults.fraction(e.stiffness_component) if e.stiffness_component else 1.0
        c = self.faults.fraction(e.damping_component) if e.damping_component else 1.0
        if k == 1.0 and c == 1.0:
            return e
        return replace(e, stiffness=e.stiffness * k, damping=e.damping * c)

    def _sensor_layout(self) -> SensorLayout:
        """``vehicle.sensors`` as a :class:`~damperml.channels.SensorLayout`, its bodies checked."""
        layout = SensorLayout.from_config(self.params["sensors"], checked=True)  # with vehicle
        for sensor in layout:
            for key, body in (("body", sensor.body), ("x_from", sensor.x_from)):
                if body not in BODIES:
                    raise ValueError(f"vehicle.sensors.{sensor.name}.{key} = {body!r}; "
                                     f"expected one of {BODIES}")
        return layout

    def _bump_stop_elements(self) -> list[ForceElement]:
        out = []
        for k, bogie in enumerate(("bogie1", "bogie2"), start=1):
            x = self.bodies[bogie].x_m
            out.append(ForceElement(f"bump_stop_{k}", bogie, "carbody", (x, 0.0, self.h_secondary),
                                    (0.0, 1.0, 0.0)))
        bs = self.params["bump_stop"]
        d = np.asarray(bs["displacement_mm"], dtype=float) * 1e-3
        f = np.asarray(bs["force_N"], dtype=float)
        gap = float(bs["gap_m"])
        if d.ndim != 1 or d.size != f.size or d.size < 2 or np.any(np.diff(d) <= 0):
            raise ValueError("bump_stop: displacement_mm must increase and match force_N in length")
        if abs(d[0] - gap) > 1e-9 or f[0] != 0.0:
            raise ValueError("bump_stop: the table must start at (gap_m, 0 N)")
        self.bump_table_m = d
        self.bump_table_N = f
        return out

    # -- assembly ------------------------------------------------------------------------

    def _assemble(self) -> None:
        n = self.n_ext
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        self.element_rows = {}
        for e in self.elements:
            j = self.element_jacobian(e)
            self.element_rows[e.name] = j
            K += e.stiffness * np.outer(j, j)
            C += e.damping * np.outer(j, j)
        # geometric stiffness of preloaded vertical springs: the support forces' moment arms
        # change with roll/pitch (destabilising when the support is below the CG)
        Kgeo = np.zeros((N_DOF, N_DOF))
        for e in self.elements:
            if e.preload_N == 0.0:
                continue
            for body, f_up in ((e.body_j, e.preload_N), (e.body_i, -e.preload_N)):
                if body.startswith("ws"):
                    continue
                arm = e.point_m[2] - self.bodies[body].z_m
                for d in ("roll", "pitch"):
                    k = DOF_NAMES.index(f"{body}_{d}")
                    Kgeo[k, k] += arm * f_up
        self.K_ext, self.C_ext = K, C
        self.K = K[:N_DOF, :N_DOF] + Kgeo
        self.C = C[:N_DOF, :N_DOF]
        M = np.zeros(N_DOF)
        for b in BODIES:
            body = self.bodies[b]
            for d, val in zip(RIGID_DOFS, (body.mass_kg,) * 3 + body.inertia_kgm2):
                name = f"{b}_{d}"
                if name in DOF_NAMES:
                    M[DOF_NAMES.index(name)] = val
        self.M = np.diag(M)
        self.bump_rows = np.array([self.element_jacobian(e) for e in self.bump_elements])

    def with_faults(self, faults: Any) -> CoachModel:
        """The same coach with other degraded components (nothing else degraded).

        Parameters
        ----------
        faults : ComponentFaults, DamperFractions, mapping, sequence of 8 float or None
            See :class:`damperml.scenarios.ComponentFaults`.

        Returns
        -------
        CoachModel
        """
        return CoachModel(self.params, faults, checked=True)

    def with_damper_fractions(self, damper_fractions: Any) -> CoachModel:
        """The same coach with the eight primary vertical dampers at fractions of c_nom
        (the study's view of :meth:`with_faults`)."""
        return CoachModel(self.params, damper_fractions, checked=True)

    @classmethod
    def from_config(cls, cfg: Mapping, faults: Any = None) -> CoachModel:
        """Build from the ``vehicle`` config group (or a root config holding ``vehicle``)."""
        cfg = to_plain(cfg)
        if "vehicle" in cfg and "mass" not in cfg:
            cfg = cfg["vehicle"]
        return cls(cfg, faults)

    # -- linearisation -------------------------------------------------------------------

    def idx(self, name: str) -> int:
        """Index of a DOF name."""
        return DOF_NAMES.index(name)

    def uidx(self, name: str) -> int:
        """Index of an input name."""
        return INPUT_NAMES.index(name)

    def linearised(self, speed_kmh: float) -> LinearSystem:
        """The linear system at a speed: suspension + linear creep + gravitational stiffness.

        Parameters
        ----------
        speed_kmh : float
            > 0.

        Returns
        -------
        LinearSystem
        """
        if not (np.isfinite(speed_kmh) and speed_kmh > 0):
            raise ValueError(f"speed_kmh = {speed_kmh!r} must be > 0")
        v = speed_kmh / 3.6
        K = self.K.copy()
        C = self.C.copy()
        F_u = -self.K_ext[:N_DOF, N_DOF:].copy()
        F_ud = -self.C_ext[:N_DOF, N_DOF:].copy()
        f11, f22, lam, r0, b0 = self.f11, self.f22, self.conicity, self.r0, self.b0
        for i in range(1, 5):
            iy, ip = self.idx(f"ws{i}_y"), self.idx(f"ws{i}_yaw")
            it, ik = self.uidx(f"ws{i}_track_y"), self.uidx(f"ws{i}_curvature")
            # lateral: F = -2 f22 (y_r'/V - psi) - K_gy y_r
            C[iy, iy] += 2 * f22 / v
            K[iy, ip] += -2 * f22
            K[iy, iy] += self.K_gy
            F_ud[iy, it] += 2 * f22 / v
            F_u[iy, it] += self.K_gy
            # yaw: M = -2 f11 b0 (lambda y_r / r0 + b0 psi'/V + b0 kappa) - K_gpsi psi
            K[ip, iy] += 2 * f11 * b0 * lam / r0
            C[ip, ip] += 2 * f11 * b0**2 / v
            K[ip, ip] += self.K_gpsi
            F_u[ip, it] += 2 * f11 * b0 * lam / r0
            F_u[ip, ik] += -2 * f11 * b0**2
        for b in BODIES:
            F_u[self.idx(f"{b}_y"), self.uidx(f"{b}_anc")] += -self.bodies[b].mass_kg
        L = np.zeros((N_DOF, len(NL_NAMES)))
        for i in range(1, 5):
            L[self.idx(f"ws{i}_y"), i - 1] = 1.0
            L[self.idx(f"ws{i}_yaw"), 4 + i - 1] = 1.0
        # bump stop: restoring force f(d) along +y on body j (carbody) is -f, on body i +f
        L[:, 8:10] = -self.bump_rows[:, :N_DOF].T
        return LinearSystem(self.M, C, K, F_u, F_ud, L, v)

    # -- loads -----------------------------------------------------------------------------

    def wheel_load_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Quasi-static wheel loads as a linear function of state and inputs.

        ``Q = Q0 + Qx @ x + Qw @ [u; u']`` per wheel (1L, 1R, ... 4R): the suspension's
        vertical force and roll moment on each wheelset, and the roll moment ``r0 * Y`` of the
        lateral contact force, taken from the wheelset's quasi-static lateral balance
        ``Y = m_w a_nc - F_susp_y``. Wheelset inertia is added in post-processing.

        Returns
        -------
        Q0 : float
        Qx : ndarray (8, 52)
        Qw : ndarray (8, 88)
        """
        cached = getattr(self, "_wheel_load_cache", None)
        if cached is not None:
            return cached
        n = N_DOF
        Qx = np.zeros((8, 2 * n))
        Qw = np.zeros((8, 2 * N_INPUT))
        for i in range(1, 5):
            ws = f"ws{i}"
            rows = {}
            for name, col in (("z", N_DOF + self.uidx(f"{ws}_z")), ("roll", N_DOF + self.uidx(f"{ws}_roll")),
                              ("y", self.idx(f"{ws}_y"))):
                # generalised suspension force on this coordinate = -(K_ext x + C_ext x')
                rows[name] = (-self.K_ext[col], -self.C_ext[col])

            def split(k_row, c_row):
                xq = np.concatenate([k_row[:n], c_row[:n]])
                xu = np.concatenate([k_row[n:], c_row[n:]])
                return xq, xu

            fz_x, fz_u = split(*rows["z"])
            mr_x, mr_u = split(*rows["roll"])
            fy_x, fy_u = split(*rows["y"])
            m_w = self.bodies[ws].mass_kg
            anc = np.zeros(2 * N_INPUT)
            anc[self.uidx(f"{ws}_anc")] = m_w
            # Y = m_w a_nc - F_susp_y ; Q_L + Q_R = 2 Q0 - F_z ; b0 (Q_L - Q_R) = -M_roll - r0 Y
            y_x, y_u = -fy_x, anc - fy_u
            diff_x = (-mr_x - self.r0 * y_x) / self.b0
            diff_u = (-mr_u - self.r0 * y_u) / self.b0
            Qx[2 * (i - 1)] = (-fz_x + diff_x) / 2
            Qx[2 * (i - 1) + 1] = (-fz_x - diff_x) / 2
            Qw[2 * (i - 1)] = (-fz_u + diff_u) / 2
            Qw[2 * (i - 1) + 1] = (-fz_u - diff_u) / 2
        self._wheel_load_cache = (self.static_wheel_load_N, Qx, Qw)
        return self._wheel_load_cache

    def bump_stop_force(self, d: Any) -> np.ndarray:
        """Restoring bump-stop force magnitude [N] (odd in d) for deflection d [m]."""
        d = np.asarray(d, dtype=float)
        a = np.abs(d)
        t, f = self.bump_table_m, self.bump_table_N
        slope = (f[-1] - f[-2]) / (t[-1] - t[-2])
        mag = np.where(a <= t[0], 0.0, np.interp(a, t, f) + np.where(a > t[-1], (a - t[-1]) * slope, 0.0))
        return np.sign(d) * mag


def vehicle_config(name: str = "manchester_coach") -> dict:
    """``conf/vehicle/<name>.yaml`` as Hydra composes it, without Hydra.

    An entry may extend others of the group (``defaults: [manchester_coach, _self_]``, as
    ``manchester_coach_profile`` does): they are merged in order, the entry's own keys last.
    """
    from omegaconf import OmegaConf

    cfg = load_config_group("vehicle", name)
    defaults = cfg.pop("defaults", None)
    if not defaults:
        return cfg
    parts = []
    for entry in defaults:
        if entry == "_self_":
            parts.append(cfg)
        elif isinstance(entry, str):
            parts.append(vehicle_config(entry))
        else:
            raise ValueError(f"vehicle {name!r}: defaults entry {entry!r} is not a vehicle name")
    if "_self_" not in defaults:
        parts.append(cfg)
    return to_plain(OmegaConf.merge(*parts))


def load_vehicle(name: str = "manchester_coach", faults: Any = None) -> CoachModel:
    """Build a coach from ``conf/vehicle/<name>.yaml`` outside a Hydra app
    (:func:`vehicle_config`); ``faults`` as :class:`CoachModel` takes them."""
    return CoachModel(vehicle_config(name), faults)




# -- sensors --------------------------------------------------------------------------------


def sensor_matrices(model: CoachModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear maps from (q'', rail accelerations, inputs) to the coach's sensors.

    One row per sensor of ``model.sensors`` (:class:`~damperml.channels.SensorLayout`), in
    its order: the acceleration of the sensor's point on its body, along its axis, in the
    body's track-following frame. Built once per model and cached.

    Returns
    -------
    Sq : ndarray (n_sensors, 26)
        Point acceleration per unit generalised acceleration (body's own track frame).
    Sr : ndarray (n_sensors, 8)
        Per unit wheelset vertical/roll acceleration input (columns ws1_z, ws1_roll, ...).
    Su : ndarray (n_sensors, 44)
        Per unit input: a lateral sensor also reads its body's non-compensated acceleration
        (the specific force of the curves, ``*_anc``).
    """
    cached = getattr(model, "_sensor_matrix_cache", None)
    if cached is not None:
        return cached
    n = len(model.sensors)
    Sq = np.zeros((n, N_DOF))
    Sr = np.zeros((n, 8))
    Su = np.zeros((n, N_INPUT))
    rail_cols = [N_DOF + INPUT_NAMES.index(f"ws{i}_{k}") for i in range(1, 5) for k in ("z", "roll")]
    for row, sensor in enumerate(model.sensors):
        dx, y, z = sensor.point_m
        point = (model.bodies[sensor.x_from].x_m + dx, y, z)
        comp = "xyz".index(sensor.axis)
        jac = model.point_jacobian(sensor.body, point, with_frame=False)[comp]
        Sq[row] = jac[:N_DOF]
        Sr[row] = jac[rail_cols]
        if sensor.axis == "y":
            Su[row, INPUT_NAMES.index(f"{sensor.body}_anc")] = 1.0
    model._sensor_matrix_cache = (Sq, Sr, Su)
    return model._sensor_matrix_cache


# -- eigen-analysis (section 6.2, Fig. 8 of Melnik et al.) ---------------------------------


def _mode_name(v: np.ndarray, masses: np.ndarray, oscillatory: bool) -> tuple[str, str]:
    """Name a mode from its displacement eigenvector by kinetic-energy shares."""
    e = masses * np.abs(v) ** 2
    e = e / e.sum()
    share: dict[tuple[str, str], float] = {}
    for j, name in enumerate(DOF_NAMES):
        body, dof = name.split("_")
        cls = "carbody" if body == "carbody" else ("bogie" if body.startswith("bogie") else "wheelset")
        share[(cls, dof)] = share.get((cls, dof), 0.0) + e[j]
    (cls, dof), _ = max(share.items(), key=lambda kv: kv[1])
    dominant = DOF_NAMES[int(np.argmax(e))]
    if cls == "carbody":
        if dof in ("y", "roll") and share[("carbody", "y")] + share[("carbody", "roll")] > 0.5:
            y = v[DOF_NAMES.index("carbody_y")]
            phi = v[DOF_NAMES.index("carbody_roll")]
            # lateral motion vanishes at height rz above the CG (y - phi rz = 0): the roll
            # centre. Lower sway ("lower-centre roll"): roll centre below the CG.
            rz = np.real(y / phi) if abs(phi) > 0 else -np.inf
            return ("carbody lower sway" if rz < 0 else "carbody upper sway"), dominant
        words = {"x": "longitudinal", "z": "bounce", "pitch": "pitch", "yaw": "yaw"}
        return f"carbody {words.get(dof, dof)}", dominant
    if cls == "bogie":
        words = {"x": "longitudinal", "y": "lateral", "z": "bounce", "roll": "roll",
                 "pitch": "pitch", "yaw": "yaw"}
        b1 = sum(e[j] for j, n in enumerate(DOF_NAMES) if n.startswith("bogie1"))
        b2 = sum(e[j] for j, n in enumerate(DOF_NAMES) if n.startswith("bogie2"))
        which = " (bogie 1)" if b1 > 4 * b2 else (" (bogie 2)" if b2 > 4 * b1 else "")
        return f"bogie {words[dof]}{which}", dominant
    kind = "kinematic (hunting)" if oscillatory else "creep-damped"
    return f"wheelset {kind} {'lateral' if dof == 'y' else 'yaw'}", dominant


def modes(model: CoachModel, speed_kmh: float) -> list[dict[str, Any]]:
    """Eigenvalues of the linearised coach with frequency, damping ratio and a mode name.

    Parameters
    ----------
    model : CoachModel
    speed_kmh : float
        Speed of the linearisation (creep damping depends on it).

    Returns
    -------
    list of dict
        One entry per eigenvalue with non-negative imaginary part (complex pairs counted
        once), sorted by frequency: ``eigenvalue`` (complex, 1/s), ``frequency_hz``
        (damped, ``Im / 2 pi``), ``natural_frequency_hz`` (``|lambda| / 2 pi``),
        ``damping_ratio`` (``-Re / |lambda|``), ``name`` and ``dominant_dof``.
    """
    lin = model.linearised(speed_kmh)
    ev, vec = np.linalg.eig(lin.A)
    masses = np.diag(lin.M)
    out = []
    for k in np.argsort(np.abs(ev.imag) + 1e-9 * np.abs(ev.real)):
        lam = ev[k]
        if lam.imag < -1e-9:
            continue
        zeta = float(-lam.real / abs(lam)) if abs(lam) > 0 else 1.0
        osc = lam.imag > 1e-6 and zeta < 0.9  # nearly critically damped: a creep mode
        name, dom = _mode_name(vec[:N_DOF, k], masses, osc)
        out.append({"eigenvalue": complex(lam), "frequency_hz": float(abs(lam.imag) / (2 * np.pi)),
                    "natural_frequency_hz": float(abs(lam) / (2 * np.pi)),
                    "damping_ratio": float(-lam.real / abs(lam)) if abs(lam) > 0 else 1.0,
                    "name": name, "dominant_dof": dom})
    return out


def modes_table(model: CoachModel, speed_kmh: float = 160.0, oscillatory_only: bool = True):
    """The modes of :func:`modes` as a pandas DataFrame (frequency [Hz], damping ratio [-]).

    Parameters
    ----------
    model : CoachModel
    speed_kmh : float
    oscillatory_only : bool
        Drop real (overdamped, creep) eigenvalues.
    """
    import pandas as pd

    rows = [m for m in modes(model, speed_kmh) if (m["frequency_hz"] > 0 or not oscillatory_only)]
    df = pd.DataFrame(rows)[["name", "frequency_hz", "damping_ratio", "natural_frequency_hz",
                             "dominant_dof", "eigenvalue"]]
    return df


def eigenvalue_figure(nominal: CoachModel, faulty: CoachModel, speed_kmh: float = 160.0,
                      labels: tuple[str, str] = ("nominal", "10 % c_nom at wheelset 1")):
    """Fig. 8 of the study: real parts (a) and positive imaginary parts (b) of the eigenvalues.

    Parameters
    ----------
    nominal, faulty : CoachModel
    speed_kmh : float
    labels : 2 str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import (
        Figure,  # not pyplot: leaves a notebook's backend alone
    )

    fig = Figure(figsize=(11, 4))
    ax_re, ax_im = fig.subplots(1, 2)
    for model, label, marker in ((nominal, labels[0], "o"), (faulty, labels[1], "x")):
        ev = model.linearised(speed_kmh).eigenvalues()
        ev = ev[np.argsort(ev.real)]
        ax_re.plot(np.arange(1, ev.size + 1), ev.real, marker, ms=4, mfc="none", label=label)
        pos = np.sort(ev.imag[ev.imag > 1e-6])
        ax_im.plot(np.arange(1, pos.size + 1), pos, marker, ms=4, mfc="none", label=label)
    ax_re.set(xlabel="eigenvalue number", ylabel="real part [1/s]", title="a) real part",
              yscale="symlog")
    ax_im.set(xlabel="eigenvalue number", ylabel="imaginary part [rad/s]",
              title="b) imaginary part (positive)")
    for ax in (ax_re, ax_im):
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle(f"Linearised coach eigenvalues at {speed_kmh:g} km/h")
    fig.tight_layout()
    return fig
