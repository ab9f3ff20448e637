"""Wheel-rail contact geometry from real profiles, tabulated against the wheelset's lateral shift.

The wheel is a body of revolution of the wheel profile, the rail a prism of the rail profile
(straight track; cant and curvature are the vehicle model's rotation of the track frame). For a
wheelset pose (lateral shift ``y``, height, roll, yaw) the candidate contact points of a wheel are
the points of its surface whose normal has no longitudinal component (the rail's normal has
none): one per wheel profile line, at the angle ``theta`` ahead of the bottom that solves
``cos(psi) sin(theta) - sin(phi) sin(psi) cos(theta) = -r' cos(phi) sin(psi)`` (0 without yaw;
``r'`` the profile's slope dr/dY), the lead that gives a yawed flange contact its longitudinal
offset. The vertical gap between those points and the rail surface below them is minimised
separately on the tread and on the flange side of the wheel (split where the wheel profile's
slope first exceeds ``flange_split_angle_rad``, 0.2 rad by default: between the tread and the
flange root of S1002), so a table always holds two candidate patches per wheel: two-point contact
is where both gaps vanish, a flange jump where the smaller gap changes region.

:func:`solve_wheelset` puts both wheels on their rails (rigid contact: roll and height such that
each wheel's smallest gap is zero), :func:`contact_table` does so on a lateral grid and stores,
per wheel and patch, the gap, contact angle, rolling radius, contact position and the relative
curvatures with the Hertz and Kalker constants of the patch (:mod:`damperml.sim.hertz`) as plain
float64 arrays, cached on disk by the hash of its inputs. :func:`equivalent_conicity` is EN
15302's equivalent conicity from the table's rolling-radius difference.

Frames: project frame x forward, y left, z up (the wheelset centre at ``y``, height
``r0 + height``); profile frame of :mod:`damperml.sim.profiles` (y towards the field side, z up).
Side index 0 is the left wheel (``+y``), 1 the right one. The contact angle ``delta`` is the tilt
of the rail's surface normal from vertical, positive towards the track centre (on both sides: the
tread's few hundredths of a radian, the flange's about 1.2); the contact frame of a patch is
``e_x`` forward, ``e_n = (0, -s sin(delta), cos(delta))`` (``s`` = +1 left, -1 right, the normal
from rail into wheel) and ``e_s = e_n x e_x``, right-handed, in which
:mod:`damperml.sim.fastsim` takes creepages of the wheel relative to the rail
(:func:`rigid_creepages`) and returns the forces on the wheel.

Using a table in an integrator: ``i = (y - table.y0_m) / table.step_m`` indexes the uniform grid;
interpolate :attr:`ContactTable.wheelset` (roll, height, rolling-radius difference) and
:attr:`ContactTable.patches` (fields :data:`PATCH_FIELDS`) linearly (:func:`interpolate_rows`
is a compiled helper). The normal approach of a patch at a pose ``(y, roll_table + d_roll,
height_table + d_height)`` is ``-(gap + d_height + arm_y * d_roll) * cos(delta)``; Hertz gives
the normal force ``N = (approach / approach_unit)^1.5`` and the semi-axes ``a_unit N^(1/3)``,
``b_unit N^(1/3)`` for FASTSIM.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit  # the table lookup runs in the integrator's compiled loop
from scipy.interpolate import make_interp_spline

from damperml.io import PROJECT_ROOT, atomic_write, canonical_json
from damperml.runs import run_input_hash
from damperml.sim.fastsim import kalker_coefficients
from damperml.sim.hertz import hertz_unit_constants
from damperml.sim.profiles import Profile, ProfilePair

__all__ = [
    "DEFAULT_CACHE_DIR",
    "NO_CANDIDATE_GAP_M",
    "PATCH_FIELDS",
    "SIDES",
    "WHEELSET_FIELDS",
    "ContactPoint",
    "ContactTable",
    "SampledProfile",
    "WheelsetGeometry",
    "contact_table",
    "equivalent_conicity",
    "interpolate_rows",
    "plot_conicity",
    "rigid_creepages",
    "sample_profile",
    "share_load",
    "solve_wheelset",
]

SIDES = ("left", "right")
"""Side index 0 is the left wheel and rail (+y), 1 the right one."""

PATCHES = ("tread", "flange")

PATCH_FIELDS = (
    "gap_m",                 # vertical gap at the table's rigid pose (0 where the patch bears;
                             # NO_CANDIDATE_GAP_M where the region has no candidate)
    "contact_angle_rad",     # tilt of the rail normal from vertical, + towards the track centre
    "rolling_radius_m",      # wheel radius at the contact point
    "arm_y_m",               # contact point y minus wheelset centre y (about +-0.75 m)
    "arm_z_m",               # contact point z minus wheelset centre z (about -r)
    "lead_x_m",              # contact point x ahead of the axle (yaw only; 0 in the table)
    "wheel_y_m",             # contact point on the wheel profile (profile frame)
    "rail_y_m",              # contact point on the rail profile (profile frame)
    "curvature_x_per_m",     # relative curvature in the rolling direction (wheel only)
    "curvature_y_per_m",     # relative lateral curvature (wheel + rail profile), floored
    "hertz_a_unit",          # semi-axis along x at 1 N [m N^-1/3]
    "hertz_b_unit",          # lateral semi-axis at 1 N [m N^-1/3]
    "hertz_approach_unit",   # normal approach at 1 N [m N^-2/3]
    "kalker_c11",
    "kalker_c22",
    "kalker_c23",
)
"""Columns of :attr:`ContactTable.patches` (last axis), in this order."""

WHEELSET_FIELDS = ("roll_rad", "height_m", "delta_r_m")
"""Columns of :attr:`ContactTable.wheelset`: roll (left up positive), height of the centre
relative to ``r0`` above the top of rail, rolling-radius difference ``r_left - r_right`` of the
bearing patches."""

DEFAULT_CACHE_DIR = PROJECT_ROOT / "data" / "cache" / "contact_geometry"
"""Where :func:`contact_table` keeps computed tables (``<input hash>.npz``; data/ is not
committed)."""

_TABLE_FORMAT = 2
"""Bumped when the table's computation or layout changes, so old cache files are recomputed."""

NO_CANDIDATE_GAP_M = 1.0
"""Gap [m] stored for a region without a contact candidate of its own (its smallest gap on the
region's border): never in contact, and interpolating towards a real candidate keeps the gap
large until that candidate's grid row."""

MIN_LATERAL_CURVATURE_PER_M = 0.5
"""Floor of the relative lateral curvature [1/m] (radius 2 m) for Hertz: a conformal or
locally concave pair has no Hertz ellipse; the floor gives a wide, flat patch instead (see
docs/contact.md)."""


@dataclass(frozen=True, eq=False)
class SampledProfile:
    """A profile resampled on a uniform lateral grid: height, slope and curvature.

    The smooth curve is the interpolating cubic spline (not-a-knot) of the profile's points on
    the part where it is a function of y with ``|dz/dy| <= max_slope`` (vertical faces such as
    the flange back and the rail's sides below the gauge corner are cut off: no contact there).

    Parameters
    ----------
    kind : {"wheel", "rail"}
    y0_m, step_m : float
        First grid point and spacing [m].
    z_m, slope, curvature_per_m : numpy.ndarray
        Height [m], ``dz/dy`` and the signed curvature ``z'' / (1 + z'^2)^1.5`` [1/m] (positive
        where the profile bends upwards) on the grid.
    """

    kind: str
    y0_m: float
    step_m: float
    z_m: np.ndarray
    slope: np.ndarray
    curvature_per_m: np.ndarray

    @property
    def y_m(self) -> np.ndarray:
        """The grid [m]."""
        return self.y0_m + self.step_m * np.arange(self.z_m.size)

    def interpolate(self, y_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Height, slope and curvature at ``y_m`` (linear between grid points; the end values
        beyond the grid)."""
        u = (np.asarray(y_m, dtype=float) - self.y0_m) / self.step_m
        out = []
        for arr in (self.z_m, self.slope, self.curvature_per_m):
            out.append(np.interp(u, np.arange(arr.size), arr))
        return out[0], out[1], out[2]


def sample_profile(profile: Profile, step_m: float = 1e-5, max_slope: float = 5.0,
                   anchor_y_m: float | None = None) -> SampledProfile:
    """Resample a profile on a uniform grid (see :class:`SampledProfile`).

    Parameters
    ----------
    profile : Profile
    step_m : float
        Grid spacing [m] (10 um: position errors far below the benchmark's 0.5 mm).
    max_slope : float
        Steepest ``|dz/dy|`` kept (5: 79 deg, above S1002's 70 deg flange flank).
    anchor_y_m : float, optional
        A point of the part to keep; default the wheel profile's origin or the rail's top.

    Raises
    ------
    ValueError
        A non-positive step or slope, or fewer than 4 points left around the anchor.
    """
    if not step_m > 0.0:
        raise ValueError(f"step_m = {step_m!r}: expected > 0")
    if not max_slope > 0.0:
        raise ValueError(f"max_slope = {max_slope!r}: expected > 0")
    y, z = profile.y_m, profile.z_m
    if anchor_y_m is None:
        anchor_y_m = 0.0 if profile.kind == "wheel" else float(y[np.argmax(z)])
    steep = np.abs(np.diff(z) / np.diff(y)) > max_slope
    i = int(np.clip(np.searchsorted(y, anchor_y_m) - 1, 0, y.size - 2))
    lo = i
    while lo > 0 and not steep[lo - 1]:
        lo -= 1
    hi = i
    while hi < steep.size - 1 and not steep[hi + 1]:
        hi += 1
    if steep[i]:
        raise ValueError(f"profile {profile.name!r} is steeper than {max_slope} at the anchor "
                         f"y = {anchor_y_m} m")
    ys, zs = y[lo:hi + 2], z[lo:hi + 2]
    if ys.size < 4:
        raise ValueError(f"profile {profile.name!r}: only {ys.size} points with |slope| <= "
                         f"{max_slope} around y = {anchor_y_m} m")
    spline = make_interp_spline(ys, zs, k=3)
    n = math.floor((ys[-1] - ys[0]) / step_m) + 1
    grid = ys[0] + step_m * np.arange(n)
    zg = spline(grid)
    d1 = spline(grid, 1)
    d2 = spline(grid, 2)
    curvature = d2 / (1.0 + d1 * d1) ** 1.5
    for arr in (zg, d1, curvature):
        arr.flags.writeable = False
    return SampledProfile(kind=profile.kind, y0_m=float(ys[0]), step_m=float(step_m),
                          z_m=zg, slope=d1, curvature_per_m=curvature)


@dataclass(frozen=True)
class ContactPoint:
    """One candidate contact patch of one wheel at one pose (SI units, project frame).

    ``gap_m`` is the smallest vertical distance between wheel and rail in the patch's region
    (negative: overlap); the other fields are those of :data:`PATCH_FIELDS` (geometry only)
    plus the contact point's absolute position, the region's name and whether the point is a
    local minimum of the gap (False where the region's smallest gap lies on its border: the
    other region's contact zone running on, not a contact of its own).
    """

    side: int
    region: str
    gap_m: float
    contact_angle_rad: float
    rolling_radius_m: float
    arm_y_m: float
    arm_z_m: float
    lead_x_m: float
    wheel_y_m: float
    rail_y_m: float
    curvature_x_per_m: float
    curvature_y_per_m: float
    y_m: float
    z_m: float
    local_minimum: bool = True

    @property
    def normal(self) -> np.ndarray:
        """Unit normal (3,) from rail into wheel, project frame."""
        s = 1.0 if self.side == 0 else -1.0
        d = self.contact_angle_rad
        return np.array([0.0, -s * math.sin(d), math.cos(d)])


class WheelsetGeometry:
    """The sampled profiles of a pair, placed on both sides of a track: contact search.

    Parameters
    ----------
    pair : ProfilePair
    step_m : float
        Grid spacing of the sampled profiles [m].
    flange_split_angle_rad : float
        The wheel profile is split into tread and flange region where its slope angle first
        exceeds this, going from the profile origin towards the flange.

    Raises
    ------
    ValueError
        No split point on the wheel profile (a wheel without flange).
    """

    def __init__(self, pair: ProfilePair, step_m: float = 1e-5,
                 flange_split_angle_rad: float = 0.2) -> None:
        self.pair = pair
        self.step_m = float(step_m)
        self.flange_split_angle_rad = float(flange_split_angle_rad)
        self.max_slope = 5.0
        self.wheel = sample_profile(pair.wheel, step_m, self.max_slope)
        self.rail = sample_profile(pair.rail, step_m, self.max_slope)
        self.r0 = pair.nominal_rolling_radius_m
        self.wheel_offset = pair.wheel_offset_m
        self.rail_offset = pair.rail_offset_m
        yw = self.wheel.y_m
        origin = int(np.clip(round(-self.wheel.y0_m / step_m), 0, yw.size - 1))
        limit = math.tan(flange_split_angle_rad)
        # the flange side is negative y: walk from the origin towards it
        steep = np.nonzero(self.wheel.slope[:origin + 1][::-1] > limit)[0]
        if steep.size == 0:
            raise ValueError(f"wheel {pair.wheel.name!r}: slope never exceeds "
                             f"tan({flange_split_angle_rad}) on the flange side")
        self.split_index = origin - int(steep[0])
        self.split_y_m = float(yw[self.split_index])
        # rail height and slope on the wheel's grid positions are interpolated per pose
        self._rail_u = np.arange(self.rail.z_m.size, dtype=float)

    # -- one wheel -----------------------------------------------------------------------------

    def _surface(self, side: int, y: float, height: float, roll: float, yaw: float):
        """Candidate points of one wheel (one per wheel grid point) in the project frame."""
        s = 1.0 if side == 0 else -1.0
        zw, dzw = self.wheel.z_m, self.wheel.slope
        r = self.r0 - zw
        big_y = s * (self.wheel_offset + self.wheel.y_m)
        dr = -s * dzw
        cphi, sphi, cpsi, spsi = math.cos(roll), math.sin(roll), math.cos(yaw), math.sin(yaw)
        if yaw == 0.0:
            theta = np.zeros_like(r)
        else:
            a, b = cpsi, -sphi * spsi
            c = -dr * cphi * spsi
            amp = math.hypot(a, b)
            theta = np.arcsin(np.clip(c / amp, -1.0, 1.0)) - math.atan2(b, a)
        px, py, pz = r * np.sin(theta), big_y, -r * np.cos(theta)
        qx, qy, qz = px, py * cphi - pz * sphi, py * sphi + pz * cphi
        x = qx * cpsi - qy * spsi
        yt = qx * spsi + qy * cpsi + y
        zt = qz + self.r0 + height
        return x, yt, zt, r

    def wheel_contact(self, side: int, y: float, height: float = 0.0, roll: float = 0.0,
                      yaw: float = 0.0) -> tuple[ContactPoint, ContactPoint]:
        """The tread and the flange candidate patch of one wheel at a pose (no solving).

        Parameters
        ----------
        side : {0, 1}
            0 left, 1 right.
        y, height, roll, yaw : float
            Wheelset lateral shift [m] (left positive), height of its centre above ``r0`` [m],
            roll [rad] (left side up positive), yaw [rad] (turning left positive).

        Returns
        -------
        (ContactPoint, ContactPoint)
            Tread region, flange region.

        Raises
        ------
        ValueError
            ``side`` not 0 or 1.

        Notes
        -----
        A region that lies off the rail (the flange of the wheel moved away from its rail)
        still gets a point: beyond its sampled part the rail is continued downwards at the
        steepest kept slope, so the gap there is large and finite.
        """
        if side not in (0, 1):
            raise ValueError(f"side = {side!r}: expected 0 (left) or 1 (right)")
        s = 1.0 if side == 0 else -1.0
        x, yt, zt, _ = self._surface(side, y, height, roll, yaw)
        yr = s * yt - self.rail_offset
        gap = zt - self._rail_height(yr)
        k = self.split_index
        out = []
        for region, lo, hi in (("tread", k, gap.size), ("flange", 0, k)):
            j = lo + int(np.argmin(gap[lo:hi]))
            t, gmin, interior = 0.0, float(gap[j]), False
            if lo < j < hi - 1:
                curv = gap[j - 1] - 2.0 * gap[j] + gap[j + 1]
                if curv > 0.0:
                    t = 0.5 * (gap[j - 1] - gap[j + 1]) / curv
                    gmin = float(gap[j] - 0.125 * (gap[j - 1] - gap[j + 1]) ** 2 / curv)
                    interior = True
            out.append(self._point(side, region, j, t, gmin, x, yt, zt, yr, y, height,
                                   interior))
        return out[0], out[1]

    def _rail_height(self, yr: np.ndarray) -> np.ndarray:
        """Rail height under ``yr``; beyond the sampled part (the steep sides) the rail falls
        away at the steepest kept slope, so a wheel region off the rail has a large, finite
        gap instead of none."""
        rail = self.rail
        u = (yr - rail.y0_m) / rail.step_m
        z = np.interp(u, self._rail_u, rail.z_m)
        below = u < 0.0
        above = u > rail.z_m.size - 1
        z[below] -= self.max_slope * (-u[below]) * rail.step_m
        z[above] -= self.max_slope * (u[above] - (rail.z_m.size - 1)) * rail.step_m
        return z

    def _point(self, side, region, j, t, gap, x, yt, zt, yr, y, height,
               interior) -> ContactPoint:
        def at(arr):
            if t == 0.0:
                return float(arr[j])
            j2 = j + 1 if t > 0.0 else j - 1
            return float(arr[j] + abs(t) * (arr[j2] - arr[j]))

        yw = self.wheel.y0_m + (j + t) * self.step_m
        zw, dzw, kw = (float(v) for v in self.wheel.interpolate(yw))
        yr_c = at(yr)
        _, dzr, kr = (float(v) for v in self.rail.interpolate(yr_c))
        r = self.r0 - zw
        return ContactPoint(
            side=side, region=region, gap_m=gap,
            contact_angle_rad=math.atan(dzr),
            rolling_radius_m=r,
            arm_y_m=at(yt) - y, arm_z_m=at(zt) - (self.r0 + height), lead_x_m=at(x),
            wheel_y_m=yw, rail_y_m=yr_c,
            curvature_x_per_m=1.0 / (r * math.sqrt(1.0 + dzw * dzw)),
            curvature_y_per_m=kw - kr,
            y_m=at(yt), z_m=at(zt), local_minimum=interior)

    def interpenetration(self, side: int, y: float, height: float, roll: float, yaw: float,
                         approach_m: float, region: str = "tread") -> tuple[float, float, float]:
        """Width and centroid of the region where a wheel, lowered by ``approach_m``, would
        overlap its rail (the undeformed interpenetration).

        A measure of conformity: a Hertz patch is a few mm wide, a near-conformal tread contact
        overlaps over 10 mm and more, and its contact point is then ill-defined to that width.
        CONTACT reports, as its contact reference point, a centroid of this kind.

        Parameters
        ----------
        side, y, height, roll, yaw : as in :meth:`wheel_contact`
        approach_m : float
            Vertical approach [m] (Hertz's normal approach over cos(contact angle)).
        region : {"tread", "flange"}

        Returns
        -------
        width_m : float
            Lateral extent of the overlap along the wheel profile [m] (0 if none).
        wheel_y_m, rail_y_m : float
            Overlap-weighted centroid on the wheel and rail profile [m] (NaN if none).

        Raises
        ------
        ValueError
            An unknown region.
        """
        if region not in PATCHES:
            raise ValueError(f"region = {region!r}: expected one of {PATCHES}")
        s = 1.0 if side == 0 else -1.0
        _, yt, zt, _ = self._surface(side, y, height - approach_m, roll, yaw)
        yr = s * yt - self.rail_offset
        overlap = np.clip(self._rail_height(yr) - zt, 0.0, None)
        part = slice(self.split_index, None) if region == "tread" else slice(0, self.split_index)
        overlap = overlap[part]
        total = float(overlap.sum())
        if total == 0.0:
            return 0.0, math.nan, math.nan
        width = float(np.count_nonzero(overlap)) * self.step_m
        return (width, float(overlap @ self.wheel.y_m[part]) / total,
                float(overlap @ yr[part]) / total)

    def touching_height(self, side: int, y: float, roll: float = 0.0,
                        yaw: float = 0.0) -> tuple[float, tuple[ContactPoint, ContactPoint]]:
        """Height at which one wheel just touches its rail, and its patches there.

        The gap is linear in the height (a vertical shift), so this is one evaluation.
        """
        tread, flange = self.wheel_contact(side, y, 0.0, roll, yaw)
        height = -min(tread.gap_m, flange.gap_m)
        return height, self.wheel_contact(side, y, height, roll, yaw)


def solve_wheelset(geometry: WheelsetGeometry, y: float, yaw: float = 0.0, tol_m: float = 1e-9,
                   max_iter: int = 100) -> tuple[float, float, list[tuple[ContactPoint, ...]]]:
    """Rigid contact of a wheelset: roll and height with both wheels touching their rails.

    The difference of the two wheels' smallest gaps at zero height grows monotonically with the
    roll (about 2 b0 per radian on the treads, far less on a flange); its root is found by secant
    steps kept inside a bracket by bisection (the gaps have kinks where a contact point jumps).

    Parameters
    ----------
    geometry : WheelsetGeometry
    y : float
        Lateral shift of the wheelset centre [m], left positive.
    yaw : float
        Yaw angle [rad].
    tol_m : float
        Converged when the two wheels' smallest gaps differ by less than this [m] (1 nm,
        against Hertz approaches of some 20 um).
    max_iter : int

    Returns
    -------
    roll_rad, height_m : float
        Height of the wheelset centre above ``r0`` with both smallest gaps zero (their mean).
    patches : list of (ContactPoint, ContactPoint)
        Per side (left, right): tread and flange candidate at the solved pose.

    Raises
    ------
    RuntimeError
        No convergence in ``max_iter`` iterations.
    """
    def difference(roll: float):
        sides = [geometry.wheel_contact(side, y, 0.0, roll, yaw) for side in (0, 1)]
        best = [min(p, key=lambda c: c.gap_m) for p in sides]
        return best[0].gap_m - best[1].gap_m, best

    lo, hi = -0.2, 0.2  # bracket of the roll [rad]
    roll = 0.0
    diff = math.inf
    previous = None
    for _ in range(max_iter):
        diff, best = difference(roll)
        if abs(diff) < tol_m or hi - lo < 1e-12:
            height = -0.5 * (best[0].gap_m + best[1].gap_m)
            return roll, height, [geometry.wheel_contact(side, y, height, roll, yaw)
                                  for side in (0, 1)]
        if diff > 0.0:
            hi = min(hi, roll)
        else:
            lo = max(lo, roll)
        if previous is None or previous[0] == roll:
            # first step: a positive roll lifts the left wheel by about arm_left * d_roll and
            # lowers the right one (on a flange the lateral swing of the flank takes much back)
            slope = best[0].arm_y_m - best[1].arm_y_m
        else:
            slope = (diff - previous[1]) / (roll - previous[0])
        previous = (roll, diff)
        step = roll - diff / slope if slope > 0.0 else math.nan
        roll = step if lo < step < hi else 0.5 * (lo + hi)
    raise RuntimeError(f"solve_wheelset: no convergence at y = {y} m, yaw = {yaw} rad "
                       f"after {max_iter} iterations (gap difference {diff:.3e} m)")


def rigid_creepages(point: ContactPoint, speed_m_s: float, centre_velocity: Sequence[float],
                    angular_velocity: Sequence[float]) -> tuple[float, float, float]:
    """Creepages of the wheel relative to the (fixed) rail at a contact point.

    ``v = centre_velocity + omega x (p - c)`` is the velocity of the wheel's material at the
    contact point ``p`` (``p - c`` = ``(lead_x, arm_y, arm_z)``); the creepages are the slip
    ``(v . e_x, v . e_s)`` and the spin ``omega . e_n`` in the patch's frame (module docstring)
    divided by Kalker's rolling speed ``V_r = V - (v . e_x) / 2``, the mean speed of the rail's
    and the wheel's material through the contact point, which moves with the wheelset at ``V``
    (CONTACT's ``VELOC``; differs from V by half the longitudinal creepage). Kalker's law then
    gives the force on the wheel ``F = -f xi``.

    Parameters
    ----------
    point : ContactPoint
    speed_m_s : float
        Forward speed V of the wheelset along the track [m/s], > 0.
    centre_velocity : sequence of 3 floats
        Velocity of the wheelset centre [m/s], project frame (``(V, y_dot, z_dot)``).
    angular_velocity : sequence of 3 floats
        Wheelset angular velocity [rad/s], project frame; rolling forward is about +y along the
        axle (``V / r0`` rotated by roll and yaw), plus roll and yaw rates.

    Returns
    -------
    xi, eta : float
        Longitudinal and lateral creepage [-].
    phi : float
        Spin creepage [1/m].

    Raises
    ------
    ValueError
        ``speed_m_s`` not positive.
    """
    if not speed_m_s > 0.0:
        raise ValueError(f"speed_m_s = {speed_m_s!r}: expected > 0")
    arm = np.array([point.lead_x_m, point.arm_y_m, point.arm_z_m])
    omega = np.asarray(angular_velocity, dtype=float)
    v = np.asarray(centre_velocity, dtype=float) + np.cross(omega, arm)
    e_n = point.normal
    e_x = np.array([1.0, 0.0, 0.0])
    e_s = np.cross(e_n, e_x)
    rolling = speed_m_s - 0.5 * float(v @ e_x)
    return (float(v @ e_x) / rolling, float(v @ e_s) / rolling, float(omega @ e_n) / rolling)


def share_load(points: Sequence[ContactPoint], vertical_load_N: float,
               shear_modulus_Pa: float = 82.0e9, poisson_ratio: float = 0.28,
               lateral_forces_N: Sequence[float] | None = None) -> tuple[float, np.ndarray]:
    """Share one wheel's vertical load between its candidate patches by their Hertz approach.

    The wheel is lowered rigidly by ``d`` below the pose at which the ``points`` were found.
    A patch whose gap is below ``d`` has the normal approach ``(d - gap) cos(delta)`` and, by
    Hertz on its own curvatures (:func:`damperml.sim.hertz.hertz_unit_constants`, the lateral
    curvature floored at :data:`MIN_LATERAL_CURVATURE_PER_M` as in the table), carries
    ``N = ((d - gap) cos(delta) / d1)^1.5``; ``d`` is the root of the vertical balance::

        sum_i N_i cos(delta_i) + s F_s,i sin(delta_i) = Q        (s = +1 left, -1 right)

    (the lateral creep force along ``e_s = e_n x e_x`` has the vertical component
    ``s sin(delta) F_s``). It is the load sharing of the simulator's real-profile contact
    (docs/vehicle.md, "Contact from real profiles", step 3, on the table's rows) for points at
    any pose, so that a two-patch case of the Manchester benchmark (A-2.2, right wheel at 5 mm:
    flange root and tread, docs/contact.md) can be loaded as two patches.

    Parameters
    ----------
    points : sequence of ContactPoint
        Candidate patches of one wheel at one pose (:meth:`WheelsetGeometry.wheel_contact`);
        a point that is not a local minimum of the gap (``local_minimum`` False: the other
        region's contact zone running on) carries nothing.
    vertical_load_N : float
        Q [N], the vertical force the wheel presses on its rail, > 0.
    shear_modulus_Pa, poisson_ratio : float
        Material of wheel and rail, for Hertz.
    lateral_forces_N : sequence of float, optional
        Lateral creep force ``F_s`` on the wheel per point [N] (default 0): its vertical
        component takes a share of ``Q``.

    Returns
    -------
    penetration_m : float
        ``d`` [m], the vertical lowering below the points' pose (at least the smallest gap).
    normal_forces_N : numpy.ndarray
        ``N_i`` [N] per point (0 where ``gap_i >= d``).

    Raises
    ------
    ValueError
        No point, a non-positive load, mixed sides, no point that is a local minimum, or a
        ``lateral_forces_N`` of another length; a load the lateral forces already carry.
    """
    if not points:
        raise ValueError("points: expected at least one ContactPoint")
    if not (math.isfinite(vertical_load_N) and vertical_load_N > 0.0):
        raise ValueError(f"vertical_load_N = {vertical_load_N!r}: expected > 0")
    if len({p.side for p in points}) != 1:
        raise ValueError("points: expected the patches of one wheel (one side)")
    if lateral_forces_N is None:
        lateral_forces_N = [0.0] * len(points)
    if len(lateral_forces_N) != len(points):
        raise ValueError(f"lateral_forces_N: {len(lateral_forces_N)} values for "
                         f"{len(points)} points")
    s = 1.0 if points[0].side == 0 else -1.0
    bearing = [i for i, p in enumerate(points) if p.local_minimum]
    if not bearing:
        raise ValueError("points: none is a local minimum of the gap (no contact of its own)")
    gap = np.array([points[i].gap_m for i in bearing])
    cos_d = np.array([math.cos(points[i].contact_angle_rad) for i in bearing])
    d1 = np.array([hertz_unit_constants(points[i].curvature_x_per_m,
                                        max(points[i].curvature_y_per_m,
                                            MIN_LATERAL_CURVATURE_PER_M),
                                        shear_modulus_Pa, poisson_ratio)[2] for i in bearing])
    load = vertical_load_N - s * sum(f * math.sin(p.contact_angle_rad)
                                     for f, p in zip(lateral_forces_N, points))
    if not load > 0.0:
        raise ValueError(f"vertical_load_N = {vertical_load_N!r}: the lateral forces' vertical "
                         f"components already carry it (net {load!r} N)")
    # sum_i cos_i (k_i (d - gap_i)^+)^1.5 = load, k_i = cos_i / d1_i: increasing and convex in d,
    # so Newton from above (the first-touching patch bearing alone) converges monotonically
    k = cos_d / d1
    first = int(np.argmin(gap))
    d = float(gap[first] + (load / cos_d[first]) ** (2.0 / 3.0) / k[first])
    for _ in range(100):
        e = np.clip(d - gap, 0.0, None)
        base = k * e
        f = float(np.sum(cos_d * base ** 1.5)) - load
        df = float(np.sum(1.5 * cos_d * k * np.sqrt(base)))
        step = f / df
        d -= step
        if abs(step) <= 1e-15 + 1e-12 * abs(d - gap[first]):
            break
    normal = np.zeros(len(points))
    normal[bearing] = (k * np.clip(d - gap, 0.0, None)) ** 1.5
    return d, normal


@dataclass(frozen=True, eq=False)
class ContactTable:
    """Contact geometry of a profile pair on a uniform grid of wheelset lateral shifts.

    Parameters
    ----------
    y0_m, step_m : float
        First lateral shift and grid spacing [m]; ``y_m = y0_m + step_m * arange(n)``.
    wheelset : numpy.ndarray
        (n, 3) float64, columns :data:`WHEELSET_FIELDS`.
    patches : numpy.ndarray
        (n, 2, 2, len(PATCH_FIELDS)) float64: shift, side (left, right), patch (tread,
        flange), field.
    meta : dict
        The inputs (profile pair name and digest, material, grid, split angle) and the hash.
    """

    y0_m: float
    step_m: float
    wheelset: np.ndarray
    patches: np.ndarray
    meta: dict

    @property
    def y_m(self) -> np.ndarray:
        """The lateral grid [m]."""
        return self.y0_m + self.step_m * np.arange(self.wheelset.shape[0])

    def field(self, name: str) -> np.ndarray:
        """A column by name: (n,) for a wheelset field, (n, 2, 2) for a patch field."""
        if name in WHEELSET_FIELDS:
            return self.wheelset[:, WHEELSET_FIELDS.index(name)]
        if name in PATCH_FIELDS:
            return self.patches[..., PATCH_FIELDS.index(name)]
        raise ValueError(f"name = {name!r}: not in WHEELSET_FIELDS or PATCH_FIELDS")

    def bearing(self, name: str) -> np.ndarray:
        """(n, 2) the field of the bearing patch (smaller gap) of each wheel."""
        gaps = self.field("gap_m")
        pick = np.argmin(gaps, axis=2)
        values = self.field(name)
        return np.take_along_axis(values, pick[..., None], axis=2)[..., 0]


def _hertz_kalker(curv_x: float, curv_y: float, shear_modulus: float, poisson: float):
    a1, b1, d1 = hertz_unit_constants(curv_x, curv_y, shear_modulus, poisson)
    c11, c22, c23 = kalker_coefficients(a1 / b1, poisson)
    return a1, b1, d1, c11, c22, c23


def _table_inputs(pair: ProfilePair, y_max_m: float, step_m: float, grid_step_m: float,
                  flange_split_angle_rad: float, shear_modulus_Pa: float,
                  poisson_ratio: float) -> dict:
    return {"format": _TABLE_FORMAT, "pair": pair.name, "pair_digest": pair.digest(),
            "y_max_m": y_max_m, "step_m": step_m, "grid_step_m": grid_step_m,
            "flange_split_angle_rad": flange_split_angle_rad,
            "shear_modulus_Pa": shear_modulus_Pa, "poisson_ratio": poisson_ratio,
            "min_lateral_curvature_per_m": MIN_LATERAL_CURVATURE_PER_M}


def contact_table(pair: ProfilePair, y_max_m: float = 0.012, step_m: float = 1e-4, *,
                  grid_step_m: float = 1e-5, flange_split_angle_rad: float = 0.2,
                  shear_modulus_Pa: float = 82.0e9, poisson_ratio: float = 0.28,
                  cache_dir: str | Path | None = DEFAULT_CACHE_DIR) -> ContactTable:
    """Tabulate the rigid contact of a wheelset on its rails from ``-y_max_m`` to ``+y_max_m``.

    Parameters
    ----------
    pair : ProfilePair
    y_max_m : float
        Largest lateral shift [m] (S1002/UIC60 1435: flange contact beyond about 6.5 mm).
    step_m : float
        Table spacing [m]; ``y_max_m`` must be a multiple of it.
    grid_step_m : float
        Spacing of the sampled profiles [m].
    flange_split_angle_rad : float
        Tread/flange split of the wheel profile (:class:`WheelsetGeometry`).
    shear_modulus_Pa, poisson_ratio : float
        Material of wheel and rail (the same for both), for Hertz and Kalker.
    cache_dir : path or None
        A table computed with equal inputs is read from ``<cache_dir>/<hash>.npz``, a new one
        written there (atomically); None computes without cache.

    Returns
    -------
    ContactTable

    Raises
    ------
    ValueError
        Non-positive or inconsistent grid sizes.

    Examples
    --------
    >>> from damperml.sim.profiles import load_profile_pair
    >>> table = contact_table(load_profile_pair("s1002_uic60"), y_max_m=0.002, step_m=0.001,
    ...                       cache_dir=None)
    >>> table.y_m.round(3).tolist()
    [-0.002, -0.001, 0.0, 0.001, 0.002]
    >>> bool(abs(table.field("delta_r_m")[2]) < 1e-9)   # centred: equal radii
    True
    """
    if not (y_max_m > 0.0 and step_m > 0.0):
        raise ValueError(f"y_max_m = {y_max_m!r}, step_m = {step_m!r}: expected both > 0")
    half = y_max_m / step_m
    if abs(half - round(half)) > 1e-6:
        raise ValueError(f"y_max_m = {y_max_m!r} is not a multiple of step_m = {step_m!r}")
    inputs = _table_inputs(pair, y_max_m, step_m, grid_step_m, flange_split_angle_rad,
                           shear_modulus_Pa, poisson_ratio)
    key = run_input_hash(inputs)
    path = Path(cache_dir) / f"{key}.npz" if cache_dir is not None else None
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as npz:
                if str(npz["input_hash"]) == key:
                    return ContactTable(y0_m=-y_max_m, step_m=step_m,
                                        wheelset=np.array(npz["wheelset"]),
                                        patches=np.array(npz["patches"]),
                                        meta={**inputs, "input_hash": key})
        except (OSError, KeyError, ValueError):
            pass  # an unreadable cache file is recomputed and replaced
    n_half = round(half)
    y_grid = step_m * np.arange(-n_half, n_half + 1)
    geometry = WheelsetGeometry(pair, grid_step_m, flange_split_angle_rad)
    wheelset = np.zeros((y_grid.size, len(WHEELSET_FIELDS)))
    patches = np.zeros((y_grid.size, 2, 2, len(PATCH_FIELDS)))
    for i, y in enumerate(y_grid):
        roll, height, sides = solve_wheelset(geometry, float(y))
        radii = []
        for side, candidates in enumerate(sides):
            for p, point in enumerate(candidates):
                curv_y = max(point.curvature_y_per_m, MIN_LATERAL_CURVATURE_PER_M)
                hk = _hertz_kalker(point.curvature_x_per_m, curv_y, shear_modulus_Pa,
                                   poisson_ratio)
                gap = max(point.gap_m, 0.0) if point.local_minimum else NO_CANDIDATE_GAP_M
                patches[i, side, p] = (
                    gap, point.contact_angle_rad, point.rolling_radius_m,
                    point.arm_y_m, point.arm_z_m, point.lead_x_m, point.wheel_y_m,
                    point.rail_y_m, point.curvature_x_per_m, curv_y, *hk)
            radii.append(min(candidates, key=lambda c: c.gap_m).rolling_radius_m)
        wheelset[i] = (roll, height, radii[0] - radii[1])
    table = ContactTable(y0_m=float(y_grid[0]), step_m=step_m, wheelset=wheelset,
                         patches=patches, meta={**inputs, "input_hash": key})
    if path is not None:
        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, wheelset=wheelset, patches=patches, input_hash=np.array(key),
                         meta_json=np.array(canonical_json(inputs)))
        atomic_write(path, write)
    return table


@njit(cache=True)
def interpolate_rows(values, y0, step, y):  # pragma: no cover - compiled
    """Linear interpolation of ``values`` (n, ...) on the uniform grid ``y0 + step * i`` at
    ``y`` (clamped to the grid's ends); returns the interpolated row."""
    u = (y - y0) / step
    n = values.shape[0]
    if u <= 0.0:
        return values[0].copy()
    if u >= n - 1:
        return values[n - 1].copy()
    i = int(u)
    w = u - i
    return values[i] * (1.0 - w) + values[i + 1] * w


def equivalent_conicity(table: ContactTable, amplitudes_m: Sequence[float] | np.ndarray,
                        n_samples: int = 720) -> np.ndarray:
    """Equivalent conicity against amplitude from the table's rolling-radius difference.

    EN 15302's linear-regression definition: for a sinusoidal lateral motion of amplitude
    ``A`` the least-squares line through ``delta_r(A sin t)`` over one period (uniform in
    time ``t``, i.e. each shift weighted by the motion's dwell, ``1/sqrt(A^2 - y^2)``) has the
    slope ``2 tan(gamma_e)``; for an odd ``delta_r`` this is also its first-harmonic
    (describing-function) gain. Constant-conicity profiles give ``tan(gamma_e)`` = the cone's
    slope at every amplitude.

    Parameters
    ----------
    table : ContactTable
    amplitudes_m : sequence of float
        Amplitudes [m], each within the table's range.
    n_samples : int
        Samples per period (midpoint rule in ``t``).

    Returns
    -------
    numpy.ndarray
        ``tan(gamma_e)`` for each amplitude [-].

    Raises
    ------
    ValueError
        An amplitude that is not positive or exceeds the table.
    """
    amplitudes = np.atleast_1d(np.asarray(amplitudes_m, dtype=float))
    y_max = min(-table.y0_m, table.y_m[-1])
    bad = amplitudes[(amplitudes <= 0.0) | (amplitudes > y_max + 1e-12)]
    if bad.size:
        raise ValueError(f"amplitudes_m {bad.tolist()}: expected 0 < A <= {y_max} m (the table)")
    t = 2.0 * math.pi * (np.arange(n_samples) + 0.5) / n_samples
    delta_r = table.field("delta_r_m")
    out = np.empty_like(amplitudes)
    for k, amp in enumerate(amplitudes):
        y = amp * np.sin(t)
        dr = np.interp(y, table.y_m, delta_r)
        yc, drc = y - y.mean(), dr - dr.mean()
        out[k] = 0.5 * float(yc @ drc) / float(yc @ yc)
    return out


def plot_conicity(amplitudes_m: np.ndarray, conicity: np.ndarray, reference: float | None = 0.2,
                  label: str = "S1002 / UIC60 1:40"):
    """Figure of equivalent conicity against amplitude (EN 15302 regression).

    Parameters
    ----------
    amplitudes_m, conicity : numpy.ndarray
        From :func:`equivalent_conicity`.
    reference : float, optional
        A constant conicity to draw for comparison (the linear model's 0.2).
    label : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(np.asarray(amplitudes_m) * 1e3, conicity, "o-", label=label)
    if reference is not None:
        ax.axhline(reference, color="k", ls="--", lw=1, label=f"constant {reference:g}")
    ax.set_xlabel("amplitude [mm]")
    ax.set_ylabel("equivalent conicity tan(gamma_e) [-]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig
