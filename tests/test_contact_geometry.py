"""Contact geometry from real profiles: analytic cone, symmetry, tables, conicity, load
sharing, and the Manchester contact benchmark (case A-2.2, CONTACT's results) case by case and
wheel by wheel: each check's tolerance sized per case class at about twice what that class
achieves (:data:`TOLERANCES`), the right wheel's two-region case 11 loaded as two patches, the
whole chain (our creepages to forces) against CONTACT's forces, and a mutation test proving
that a creep stiffness off by 10 % fails.

Run as a script (``python tests/test_contact_geometry.py``) it prints the benchmark tables of
docs/contact.md; :func:`test_docs_table_is_current` checks that the doc holds them.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from conftest import CONTACT_BENCHMARK_DIR, needs_contact_benchmark

from damperml.io import PROJECT_ROOT
from damperml.sim.contact_geometry import (
    MIN_LATERAL_CURVATURE_PER_M,
    PATCH_FIELDS,
    WHEELSET_FIELDS,
    ContactTable,
    WheelsetGeometry,
    contact_table,
    equivalent_conicity,
    interpolate_rows,
    plot_conicity,
    rigid_creepages,
    share_load,
    solve_wheelset,
)
from damperml.sim.fastsim import fastsim, kalker_linear
from damperml.sim.hertz import hertz_ellipse
from damperml.sim.profiles import Profile, ProfilePair, load_profile_pair

BENCHMARK_DIR = CONTACT_BENCHMARK_DIR
needs_benchmark = needs_contact_benchmark
DOC = PROJECT_ROOT / "docs" / "contact.md"

G, NU, MU = 82.0e9, 0.28, 0.3  # the benchmark's material and friction (its .inp files)
CONFORMAL_WIDTH_M = 0.015
"""A tread contact whose undeformed interpenetration at the Hertz approach is wider than this
is near-conformal: its 'contact point' is defined only to within that width (the three
near-conformal cases of the benchmark overlap over 18 mm, every other one over at most 12.7)."""
PARTIAL_SLIP = 0.97
"""CONTACT's abs(F) / (mu FN) below this: a case in partial slip (left wheel at 0.5 mm, 0.84;
the near-conformal ones); every other case is at 0.985-1.0."""
FLANK_ANGLE_RAD = 0.6
"""A flange contact steeper than this is on the flank (CONTACT: 0.80-1.16 rad), a flatter one
on the flange root (0.29-0.42 rad)."""
SIDE_NAMES = ("left", "right")


# -- the benchmark's files ---------------------------------------------------------------------

def read_contact_inputs(path: Path) -> list[dict]:
    """Per case of a CONTACT .inp of the benchmark: lateral shift Y [mm], vertical load FZ [N],
    roll, yaw [rad] (CONTACT's frame: y right, z down), rolling speed VS [mm/s], VPITCH."""
    text = path.read_text()
    six = r"^\s*(\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s+"
    pose = re.findall(six + r"S, Y, FZ", text, re.MULTILINE)
    rates = re.findall(six + r"VS,", text, re.MULTILINE)
    assert len(pose) == len(rates) == 21, f"{path}: expected 21 cases"
    return [{"y_mm": float(p[1]), "fz_N": float(p[2]), "roll": float(p[3]), "yaw": float(p[4]),
             "vs_mm_s": float(r[0]), "vpitch": float(r[5])} for p, r in zip(pose, rates)]


def read_contact_results(path: Path) -> list[dict]:
    """Per case of a CONTACT .ref_out: the one patch's reference location, angle, creepages,
    forces and approach (mm, rad, N)."""
    out = []
    for block in re.split(r"\n Case +\d+\n", path.read_text())[1:]:
        patches = block.split("----- DATA FOR CONTACT PATCH")[1:]
        # CONTACT prints one patch per case; in the right wheel's case 11 it holds two
        # regions (read_contact_map), which we load as two patches
        assert len(patches) == 1, "CONTACT prints one patch per case of A-2.2"
        def row(header: str, patch: str = patches[0]) -> list[float]:
            return [float(v) for v in re.search(header + r".*\n(.*)\n", patch).group(1).split()]

        loc, wheel = row(r"XCP\(TR\) +YCP\(TR\)"), row(r"XCP\(W\) +YCP\(W\)")
        kin, frc, rel = row(r"CHI +DQ +VELOC"), row(r"FN +FX +FS +MN"), row(r"FN/G +FX/FSTAT")
        out.append({"ycp_w": wheel[1], "ycp_r": loc[4], "deltcp": loc[3], "cksi": kin[3],
                    "ceta": kin[4], "cphi": kin[5], "fn": frc[0], "fx": frc[1], "fs": frc[2],
                    "approach": rel[3]})
    assert len(out) == 21
    return out


def read_contact_map(path: Path, case: int) -> list[dict]:
    """The contact regions of one case in CONTACT's map of its (single) patch ("FORM OF THE
    CONTACT, ADHESION AND SLIP-AREA'S"): one row per lateral element (DS), one column per
    longitudinal element (DX), 'S' slip, 'A' adhesion, '.' no contact. Rows without contact
    separate the regions. Per region: its rows, the number of contact elements and, in
    elements, its lateral extent (rows) and its longest row (the longitudinal extent)."""
    block = re.split(r"\n Case +\d+\n", path.read_text())[case]
    form = block.split("FORM OF THE CONTACT")[1].split("X  -->")[0]
    lines = [m.groups() for m in re.finditer(r"^ +(\d+) +([.oSA ]+)$", form, re.MULTILINE)]
    regions, current = [], None
    for number, cells in sorted(((int(n), c.replace(" ", "")) for n, c in lines)):
        elements = cells.count("S") + cells.count("A")
        if elements == 0:
            current = None
            continue
        if current is None:
            current = {"rows": [], "elements": 0, "longest": 0}
            regions.append(current)
        current["rows"].append(number)
        current["elements"] += elements
        current["longest"] = max(current["longest"], len(cells.strip(".o")))
    return regions


def rotation(roll: float, yaw: float) -> np.ndarray:
    cr, sr, cy, sy = math.cos(roll), math.sin(roll), math.cos(yaw), math.sin(yaw)
    return np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]]) \
        @ np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])


def loaded_wheel(points, creepages, fz_N: float, stiffness_scale: float = 1.0) -> dict:
    """Hertz + FASTSIM on a wheel's candidate patches under the vertical load ``fz_N``, the
    load shared between them by their Hertz approach (:func:`share_load`, the simulator's
    sharing) with the lateral creep forces' vertical share: ``sum N cos(delta) + s F_s
    sin(delta) = FZ``. ``creepages`` per point (CONTACT's convention, phi in 1/m).
    ``stiffness_scale`` multiplies FASTSIM's creep stiffness (its shear modulus, which enters
    only the flexibilities; Hertz keeps G): 1 is the model, anything else a mutation.
    Returns per-patch lists (N, a, b, approach, fx, fs; 0 where a patch carries nothing) and
    the totals."""
    lateral = [0.0] * len(points)
    for _ in range(50):
        _, normal = share_load(points, fz_N, G, NU, lateral)
        patches = []
        for point, creep, n in zip(points, creepages, normal):
            if n <= 0.0:
                patches.append({"fn": 0.0, "fx": 0.0, "fs": 0.0, "a": 0.0, "b": 0.0,
                                "approach": 0.0})
                continue
            curv_y = max(point.curvature_y_per_m, MIN_LATERAL_CURVATURE_PER_M)
            a, b, approach, _ = hertz_ellipse(point.curvature_x_per_m, curv_y, n, G, NU)
            fx, fs, _ = fastsim(*creep, a, b, n, MU, G * stiffness_scale, NU)
            patches.append({"fn": n, "fx": fx, "fs": fs, "a": a, "b": b,
                            "approach": approach})
        update = [p["fs"] for p in patches]
        if max(abs(u - v) for u, v in zip(update, lateral)) < 1e-7 * fz_N:
            break
        lateral = update
    return {"patches": patches, **{k: sum(p[k] for p in patches) for k in ("fn", "fx", "fs")}}


def compare_case(geometry: WheelsetGeometry, side: int, number: int, inp: dict,
                 ref: dict) -> dict:
    """Our contact at the case's prescribed pose next to CONTACT's, in CONTACT's conventions
    (mm, rad, its per-wheel frames: the left wheel's profile coordinates mirrored).

    Both candidate patches of the wheel are loaded (:func:`loaded_wheel`); the one that
    touches first is the one compared with CONTACT's reference point. On CONTACT's creepages
    that patch gets CONTACT's, a second bearing patch CONTACT's plus our kinematic difference
    between the two patches; on our own creepages ("the whole chain") each patch its own."""
    s = 1.0 if side == 0 else -1.0
    y, roll, yaw = -inp["y_mm"] * 1e-3, inp["roll"], -inp["yaw"]  # to y left, z up
    height, candidates = geometry.touching_height(side, y, roll, yaw)
    points = [c for c in candidates if c.local_minimum]
    first = min(range(len(points)), key=lambda i: points[i].gap_m)
    point = points[first]
    speed = inp["vs_mm_s"] * 1e-3
    omega = -inp["vpitch"] * (rotation(roll, yaw) @ np.array([0.0, 1.0, 0.0]))
    own = []
    for p in points:
        xi, eta, phi = rigid_creepages(p, speed, (speed, 0.0, 0.0), omega)
        own.append((-xi, eta, phi))
    contact_creep = np.array((ref["cksi"], ref["ceta"], ref["cphi"] * 1e3))
    theirs = [tuple(contact_creep + np.subtract(c, own[first])) for c in own]
    row = {
        "case": number, "side": side, "y_mm": inp["y_mm"], "yaw_mrad": inp["yaw"] * 1e3,
        "fz_N": inp["fz_N"], "points": points, "first": first,
        "creep_theirs": theirs, "creep_own": own,
        "region": point.region,
        "their_region": "flange" if -s * ref["ycp_w"] * 1e-3 < geometry.split_y_m else "tread",
        "ycp_w": (-s * point.wheel_y_m * 1e3, ref["ycp_w"]),
        "ycp_r": (-s * point.rail_y_m * 1e3, ref["ycp_r"]),
        "deltcp": (s * point.contact_angle_rad, ref["deltcp"]),
        "cksi": (own[first][0], ref["cksi"]), "ceta": (own[first][1], ref["ceta"]),
        "cphi": (own[first][2] * 1e-3, ref["cphi"]),
        "rolling_radius_m": point.rolling_radius_m, "ref": ref,
    }
    row.update(loaded_forces(row))
    width, _, _ = geometry.interpenetration(
        side, y, height, roll, yaw,
        row["approach"][0] * 1e-3 / math.cos(point.contact_angle_rad), point.region)
    row["overlap_mm"] = width * 1e3
    row["conformal"] = point.region == "tread" and width > CONFORMAL_WIDTH_M
    row["kind"] = case_class(row)
    return row


def loaded_forces(row: dict, stiffness_scale: float = 1.0) -> dict:
    """The force fields of a benchmark row (on CONTACT's and on our own creepages), with
    FASTSIM's creep stiffness scaled by ``stiffness_scale`` (1: the model)."""
    ref = row["ref"]
    on_theirs = loaded_wheel(row["points"], row["creep_theirs"], row["fz_N"], stiffness_scale)
    on_ours = loaded_wheel(row["points"], row["creep_own"], row["fz_N"], stiffness_scale)
    bearing = [p for p in on_theirs["patches"] if p["fn"] > 0.0]
    first = on_theirs["patches"][row["first"]]
    mu_n = MU * ref["fn"]
    return {
        "n_patches": len(bearing), "patches": on_theirs["patches"],
        "approach": (first["approach"] * 1e3, ref["approach"]),
        "fn": (on_theirs["fn"], ref["fn"]), "fx": (on_theirs["fx"], ref["fx"]),
        "fs": (on_theirs["fs"], ref["fs"]), "fx_own": on_ours["fx"], "fs_own": on_ours["fs"],
        "a_over_b": first["a"] / first["b"],
        "saturation": math.hypot(ref["fx"], ref["fs"]) / mu_n,
        "our_saturation": math.hypot(on_theirs["fx"], on_theirs["fs"]) / (MU * on_theirs["fn"]),
        "force_error": math.hypot(on_theirs["fx"] - ref["fx"], on_theirs["fs"] - ref["fs"])
        / mu_n,
        "force_error_own": math.hypot(on_ours["fx"] - ref["fx"], on_ours["fs"] - ref["fs"])
        / mu_n,
    }


def mutated(rows: list[dict], stiffness_scale: float) -> list[dict]:
    """The benchmark rows with FASTSIM's creep stiffness scaled (a mutation of the model)."""
    return [{**r, **loaded_forces(r, stiffness_scale)} for r in rows]


def benchmark_rows(geometry: WheelsetGeometry) -> list[dict]:
    rows = []
    for side, name in ((0, "left"), (1, "right")):
        inputs = read_contact_inputs(BENCHMARK_DIR / f"mbench_a22_{name}.inp")
        results = read_contact_results(BENCHMARK_DIR / f"mbench_a22_{name}.ref_out")
        rows += [compare_case(geometry, side, k + 1, i, r)
                 for k, (i, r) in enumerate(zip(inputs, results))]
    return rows


def case_class(row: dict) -> str:
    """The case class a benchmark row's tolerances belong to (docs/contact.md)."""
    if row["region"] == "tread":
        if row["conformal"]:
            return "conformal"
        return "tread, partial slip" if row["saturation"] < PARTIAL_SLIP else "tread"
    if row["n_patches"] == 2:
        return "root + tread"
    return "flange flank" if abs(row["deltcp"][1]) > FLANK_ANGLE_RAD else "flange root"


def case_errors(row: dict) -> dict:
    """What each benchmark check measures in one row (ours against CONTACT's)."""
    def diff(name):
        return abs(row[name][0] - row[name][1])

    return {
        "location_mm": max(diff("ycp_w"), diff("ycp_r")),
        "angle_mrad": diff("deltcp") * 1e3,
        "cksi": diff("cksi"), "ceta": diff("ceta"), "cphi_per_mm": diff("cphi"),
        "approach": abs(row["approach"][0] / row["approach"][1] - 1.0),
        "approach_excess": row["approach"][0] / row["approach"][1] - 1.0,
        "fn": abs(row["fn"][0] / row["fn"][1] - 1.0),
        "force": row["force_error"], "force_own": row["force_error_own"],
        "deficit": row["saturation"] - row["our_saturation"],
    }


def class_maxima(rows: list[dict]) -> dict:
    """Per case class and check, the largest error over the class's rows (signed checks:
    the (smallest, largest) pair)."""
    out: dict = {}
    for r in rows:
        for name, value in case_errors(r).items():
            tol = TOLERANCES[r["kind"]].get(name)
            if tol is None:
                continue
            have = out.setdefault(r["kind"], {}).get(name)
            if isinstance(tol, tuple):
                have = (value, value) if have is None else (min(have[0], value),
                                                            max(have[1], value))
            else:
                have = value if have is None else max(have, value)
            out[r["kind"]][name] = have
    return out


def benchmark_failures(rows: list[dict], checks: Sequence[str] | None = None) -> list[str]:
    """Every check of :data:`TOLERANCES` that a row fails (empty: all pass); ``checks``
    restricts them (e.g. :data:`FORCE_CHECKS`)."""
    failures = []
    for r in rows:
        where = f"{SIDE_NAMES[r['side']]} case {r['case']} ({r['kind']})"
        for name, value in case_errors(r).items():
            tol = TOLERANCES[r["kind"]].get(name)
            if tol is None or (checks is not None and name not in checks):
                continue
            lo, hi = tol if isinstance(tol, tuple) else (-math.inf, tol)
            if not lo <= value <= hi:
                failures.append(f"{where}: {name} {value:.4g} outside [{lo:.4g}, {hi:.4g}]")
    return failures


def linear_limit_errors(rows: list[dict], stiffness_scale: float = 1.0) -> list[dict]:
    """FASTSIM's creep force slope at vanishing creepage on every bearing benchmark patch
    (our Hertz ellipse under its shared load) against Kalker's exact linear theory for that
    ellipse: each of the case's creepages (CONTACT's) on its own, scaled down so that the
    linear force is 1e-4 mu N (no slip), both force components compared to the linear
    force's size. ``stiffness_scale`` scales FASTSIM's creep stiffness (a mutation)."""
    out = []
    for r in rows:
        for patch, creep in zip(r["patches"], r["creep_theirs"]):
            if patch["fn"] <= 0.0:
                continue
            a, b, n = patch["a"], patch["b"], patch["fn"]
            worst = 0.0
            for k in range(3):
                unit = [0.0, 0.0, 0.0]
                unit[k] = 1.0 if creep[k] >= 0.0 else -1.0
                lin = np.array(kalker_linear(*unit, a, b, G, NU))
                scale = 1e-4 * MU * n / float(np.hypot(*lin))
                f = np.array(fastsim(*(scale * u for u in unit), a, b, n, MU,
                                     G * stiffness_scale, NU)[:2])
                worst = max(worst, float(np.hypot(*(f - scale * lin))) / (1e-4 * MU * n))
            out.append({"case": r["case"], "side": r["side"], "kind": r["kind"],
                        "a_over_b": a / b, "error": worst})
    return out


def markdown_tables(rows: list[dict]) -> str:
    """The two comparison tables of docs/contact.md (ours / CONTACT in each cell)."""
    def pair(values, fmt):
        return f"{values[0]:{fmt}} / {values[1]:{fmt}}"

    def kind(r):
        return r["kind"] + ("" if r["region"] == r["their_region"]
                            else " (CONTACT: " + r["their_region"] + ")")

    lines = [("| case | Y [mm] | yaw [mrad] | wheel | class | YCP(W) [mm] | YCP(R) [mm] | "
              "DELTCP [mrad] | CKSI [1e-3] | CETA [1e-3] | CPHI [1e-3/mm] |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['y_mm']:.1f} | {r['yaw_mrad']:.1f} | "
            f"{SIDE_NAMES[r['side']]} | {kind(r)} | {pair(r['ycp_w'], '.2f')} | "
            f"{pair(r['ycp_r'], '.2f')} | "
            f"{pair((r['deltcp'][0] * 1e3, r['deltcp'][1] * 1e3), '.1f')} | "
            f"{pair((r['cksi'][0] * 1e3, r['cksi'][1] * 1e3), '.3f')} | "
            f"{pair((r['ceta'][0] * 1e3, r['ceta'][1] * 1e3), '.3f')} | "
            f"{pair((r['cphi'][0] * 1e3, r['cphi'][1] * 1e3), '.4f')} |")
    lines += ["", ("| case | wheel | patches | a/b | approach [um] | FN [N] | FX [N] | FS [N] | "
                   "FX, FS own creepages [N] | abs(F)/(mu FN) | abs(dF)/(mu FN), own |"),
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {SIDE_NAMES[r['side']]} | {r['n_patches']} | "
            f"{r['a_over_b']:.2f} | "
            f"{pair((r['approach'][0] * 1e3, r['approach'][1] * 1e3), '.1f')} | "
            f"{pair(r['fn'], '.0f')} | {pair(r['fx'], '.0f')} | {pair(r['fs'], '.0f')} | "
            f"{r['fx_own']:.0f}, {r['fs_own']:.0f} | "
            f"{pair((r['our_saturation'], r['saturation']), '.3f')} | "
            f"{r['force_error']:.3f}, {r['force_error_own']:.3f} |")
    return "\n".join(lines)


# -- fixtures ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pair() -> ProfilePair:
    return load_profile_pair("s1002_uic60")


@pytest.fixture(scope="module")
def geometry(pair) -> WheelsetGeometry:
    return WheelsetGeometry(pair)


@pytest.fixture(scope="module")
def table(pair, tmp_path_factory) -> ContactTable:
    return contact_table(pair, cache_dir=tmp_path_factory.mktemp("contact_tables"))


@pytest.fixture(scope="module")
def rows(geometry) -> list[dict]:
    if not BENCHMARK_DIR.is_dir():
        pytest.skip(f"contact benchmark folder {BENCHMARK_DIR} not present")
    return benchmark_rows(geometry)


# -- a coned wheel: analytic constant conicity -------------------------------------------------

CONE_SLOPE = 0.05  # 1:20


def coned_pair(rail_radius_m: float = 0.005) -> ProfilePair:
    """A 1:20 cone with a 45-degree flange, on rails with a circular crown (at most 70 mm wide)
    and steep sides."""
    y = np.linspace(-0.055, 0.060, 2301)
    z = np.where(y >= -0.025, CONE_SLOPE * y, CONE_SLOPE * -0.025 - (-0.025 - y))
    z = np.where(y >= -0.045, z, z[np.searchsorted(y, -0.045)] + 3.0 * (-0.045 - y))
    wheel = Profile("wheel", y, z, name="cone 1:20")
    half = min(0.8 * rail_radius_m, 0.035)
    head = np.linspace(-half, half, 801)
    zh = np.sqrt(rail_radius_m ** 2 - head ** 2) - rail_radius_m
    side = np.linspace(0.0, 0.03, 301)[1:]
    ry = np.concatenate([head[0] - side[::-1] / 20.0, head, head[-1] + side / 20.0])
    rz = np.concatenate([zh[0] - side[::-1], zh, zh[-1] - side])
    rail = Profile("rail", ry, rz, name=f"crown R{rail_radius_m * 1e3:g} mm")
    return ProfilePair(name="cone", wheel=wheel, rail=rail, flange_back_position_m=-0.055)


def cone_conicity(table: ContactTable, rail_radius_m: float) -> float:
    """The exact small-angle conicity of a cone gamma on crowns of radius R: rolling the
    wheelset by phi moves each contact by (r0 + R) phi across wheel and rail, and both wheels
    touching gives tan(phi) = delta_r / (2 b), so delta_r = 2 gamma y / (1 - gamma (r0 + R) / b)
    (b the contact half-distance, r0 the centred rolling radius), to first order in the angles:
    measured within 1e-5 on the 5 mm crown, 1e-3 on R300."""
    centre = table.patches[table.y_m.size // 2, 0, 0]
    b = centre[PATCH_FIELDS.index("arm_y_m")]
    r0 = centre[PATCH_FIELDS.index("rolling_radius_m")]
    return CONE_SLOPE / (1.0 - CONE_SLOPE * (r0 + rail_radius_m) / b)


@pytest.mark.parametrize("rail_radius_m", [0.005, 0.3])
def test_coned_wheel_has_the_analytic_constant_conicity(rail_radius_m, tmp_path):
    table = contact_table(coned_pair(rail_radius_m), y_max_m=0.006, step_m=2e-4,
                          cache_dir=tmp_path)
    assert np.all(np.argmin(table.field("gap_m"), axis=2) == 0)  # treads only, no flange
    expected = cone_conicity(table, rail_radius_m)
    assert 1.03 < expected / CONE_SLOPE < 1.09  # the roll's share: 3 % on a 5 mm, 7 % on R300
    off_centre = table.y_m != 0.0
    np.testing.assert_allclose(table.field("delta_r_m")[off_centre],
                               2 * expected * table.y_m[off_centre], rtol=2e-3)
    amplitudes = np.array([0.5, 1.0, 3.0, 6.0]) * 1e-3
    np.testing.assert_allclose(equivalent_conicity(table, amplitudes), expected, rtol=2e-3)


# -- the S1002 / UIC60 table ---------------------------------------------------------------------

def test_table_is_symmetric_and_rigidly_in_contact(table, geometry):
    roll, delta_r = table.field("roll_rad"), table.field("delta_r_m")
    np.testing.assert_allclose(roll, -roll[::-1], atol=1e-12)
    np.testing.assert_allclose(delta_r, -delta_r[::-1], atol=1e-12)
    gaps = table.field("gap_m")
    assert np.all(gaps >= 0.0)
    assert np.all(gaps.min(axis=2) < 2e-9)  # each wheel touches its rail (rigid contact)
    # left at +y mirrors right at -y, patch by patch
    for name in ("contact_angle_rad", "rolling_radius_m", "wheel_y_m", "hertz_a_unit"):
        f = table.field(name)
        np.testing.assert_allclose(f[:, 0], f[::-1, 1], rtol=1e-9, atol=1e-12)
    # the pose solved on its own agrees with the table
    roll_5, height_5, _ = solve_wheelset(geometry, 0.005)
    i = round((0.005 - table.y0_m) / table.step_m)
    assert table.wheelset[i, :2] == pytest.approx((roll_5, height_5), abs=1e-12)


def test_gravitational_shape_of_the_table(table):
    # shifted left, the left wheel climbs to a larger radius, the wheelset rolls left side up
    # (positive roll about x forward) and rises; the centred wheelset is lowest
    y = table.y_m
    right = y > 0.0005
    assert np.all(table.field("delta_r_m")[right] > 0.0)
    assert np.all(table.field("roll_rad")[right] > 0.0)
    height = table.field("height_m")
    assert height.argmin() == y.size // 2
    # 7 mm left: the left wheel bears on its flange (about 1.07 rad), the right on its tread
    angles = table.bearing("contact_angle_rad")[round((0.007 - table.y0_m) / table.step_m)]
    assert angles[0] > 1.0
    assert angles[1] < 0.1


def test_s1002_uic60_conicity_against_contacts_rolling_radii(table, pair):
    """EN 15302 equivalent conicity of S1002/UIC60 1:40 at 1435 mm, from our table and from
    CONTACT's contact points (its wheel profile positions give its rolling radii)."""
    amplitudes = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 1e-3
    ours = equivalent_conicity(table, amplitudes)
    # the value the linear model uses today is 0.2; S1002/UIC60 1:40 is close at 2.5-3 mm
    assert 0.15 < ours[2] < 0.22
    assert ours[0] > ours[2] < ours[5]  # high at small amplitude (the tread's contact jump)
    if not BENCHMARK_DIR.is_dir():
        pytest.skip("benchmark folder missing: no CONTACT rolling radii")
    left = read_contact_results(BENCHMARK_DIR / "mbench_a22_left.ref_out")
    right = read_contact_results(BENCHMARK_DIR / "mbench_a22_right.ref_out")
    inputs = read_contact_inputs(BENCHMARK_DIR / "mbench_a22_left.inp")

    def radius(y_profile_mm):
        return -np.interp(y_profile_mm * 1e-3, pair.wheel.y_m, pair.wheel.z_m)

    y = np.array([-i["y_mm"] * 1e-3 for i in inputs])  # CONTACT's rightward shifts
    dr = np.array([radius(-lf["ycp_w"]) - radius(rt["ycp_w"]) for lf, rt in zip(left, right)])
    y_odd, dr_odd = np.concatenate([-y[:0:-1], y]), np.concatenate([-dr[:0:-1], dr])
    order = np.argsort(y_odd)
    theirs = ContactTable(y0_m=float(y_odd[order][0]), step_m=5e-4,
                          wheelset=np.column_stack([np.zeros(y.size * 2 - 1),
                                                    np.zeros(y.size * 2 - 1), dr_odd[order]]),
                          patches=np.zeros((y.size * 2 - 1, 2, 2, len(PATCH_FIELDS))), meta={})
    contact = equivalent_conicity(theirs, amplitudes)
    # from 2 mm on the sinusoid averages over the near-conformal centre: within 4 %
    np.testing.assert_allclose(ours[1:], contact[1:], rtol=0.04)
    assert abs(ours[0] - contact[0]) < 0.06  # 1 mm: the conformal jump (docs/contact.md)


def test_flange_jumps_of_the_table_match_the_benchmark(table):
    """The right wheel's jump to the flange root (5.0 mm in CONTACT, with yaw) and onto the
    flange flank (6.5 mm) at the same shifts, +-0.5 mm, in the zero-yaw table."""
    shift = -table.y_m  # CONTACT's rightward shift
    region = np.argmin(table.field("gap_m"), axis=2)[:, 1]
    angle = table.bearing("contact_angle_rad")[:, 1]
    order = np.argsort(shift)
    shift, region, angle = shift[order], region[order], angle[order]
    root = shift[np.argmax((region == 1) & (shift > 0))]
    flank = shift[np.argmax((angle > 0.8) & (shift > 0))]
    assert root == pytest.approx(0.0050, abs=5e-4)
    assert flank == pytest.approx(0.0065, abs=5e-4)


@needs_benchmark
def test_rigid_roll_matches_the_benchmarks_prescribed_roll(geometry):
    """The benchmark prescribes the wheelset's roll per case; our rigid contact with both wheels
    on their rails, at the same shift and yaw, gives it within 8 % (5 % past 1.5 mm)."""
    for inp in read_contact_inputs(BENCHMARK_DIR / "mbench_a22_left.inp")[1:]:
        roll, _, _ = solve_wheelset(geometry, -inp["y_mm"] * 1e-3, -inp["yaw"])
        tol = 0.08 if inp["y_mm"] < 1.5 else 0.05
        assert roll == pytest.approx(inp["roll"], rel=tol)


def test_table_cache_reads_back_and_recomputes_what_changed(pair, tmp_path):
    first = contact_table(pair, y_max_m=0.001, step_m=5e-4, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and files[0].stem == first.meta["input_hash"]
    again = contact_table(pair, y_max_m=0.001, step_m=5e-4, cache_dir=tmp_path)
    np.testing.assert_array_equal(again.patches, first.patches)
    files[0].write_bytes(b"not a zip")  # a broken cache file is recomputed and replaced
    fixed = contact_table(pair, y_max_m=0.001, step_m=5e-4, cache_dir=tmp_path)
    np.testing.assert_array_equal(fixed.wheelset, first.wheelset)
    other = contact_table(pair, y_max_m=0.001, step_m=5e-4, poisson_ratio=0.3,
                          cache_dir=tmp_path)
    assert other.meta["input_hash"] != first.meta["input_hash"]
    assert len(list(tmp_path.glob("*.npz"))) == 2
    assert not np.array_equal(other.field("hertz_a_unit"), first.field("hertz_a_unit"))
    with pytest.raises(ValueError, match="multiple"):
        contact_table(pair, y_max_m=0.001, step_m=3e-4, cache_dir=None)


def test_table_rows_are_what_an_integrator_interpolates(table):
    i = 37
    np.testing.assert_array_equal(
        interpolate_rows(table.patches, table.y0_m, table.step_m, table.y_m[i]), table.patches[i])
    mid = interpolate_rows(table.wheelset, table.y0_m, table.step_m,
                           table.y_m[i] + 0.5 * table.step_m)
    np.testing.assert_allclose(mid, 0.5 * (table.wheelset[i] + table.wheelset[i + 1]))
    beyond = interpolate_rows(table.wheelset, table.y0_m, table.step_m, 1.0)
    np.testing.assert_array_equal(beyond, table.wheelset[-1])  # clamped
    assert table.patches.dtype == np.float64 and table.patches.flags.c_contiguous
    assert table.wheelset.shape == (table.y_m.size, len(WHEELSET_FIELDS))
    with pytest.raises(ValueError, match="PATCH_FIELDS"):
        table.field("no_such_field")


def test_hertz_constants_of_the_table_scale_to_the_static_wheel_load(table):
    # centred S1002/UIC60 at the coach's 54.5 kN: a wide, short patch (conformal tread)
    i = table.y_m.size // 2
    a1, b1 = table.patches[i, 0, 0, PATCH_FIELDS.index("hertz_a_unit")], \
        table.patches[i, 0, 0, PATCH_FIELDS.index("hertz_b_unit")]
    a, b = a1 * 54.5e3 ** (1 / 3), b1 * 54.5e3 ** (1 / 3)
    assert 3e-3 < a < 6e-3 and b > a


def test_no_creepage_for_a_centred_wheelset_rolling_at_its_own_radius(geometry):
    _, _, sides = solve_wheelset(geometry, 0.0)
    point = sides[0][0]
    speed = 30.0
    omega = np.array([0.0, speed / point.rolling_radius_m, 0.0])
    xi, eta, phi = rigid_creepages(point, speed, (speed, 0.0, 0.0), omega)
    assert abs(xi) < 1e-9 and abs(eta) < 1e-12
    # the spin of a coned contact: -sin(delta) / r, the tread's geometric spin
    assert phi == pytest.approx(-math.sin(point.contact_angle_rad) / point.rolling_radius_m,
                                rel=1e-9)


def test_share_load_balances_the_wheel_load_at_one_penetration(geometry):
    # left wheel 3 mm to the left: its flange does not touch, the tread bears alone
    _, _, sides = solve_wheelset(geometry, 0.003)
    tread, flange = sides[0]
    d, normal = share_load([tread, flange], 54.5e3)
    assert normal[1] == 0.0 and flange.gap_m > d
    assert normal[0] == pytest.approx(54.5e3 / math.cos(tread.contact_angle_rad), rel=1e-12)
    # right wheel 5 mm to the right: flange root and tread (10 um apart) both bear
    _, _, sides = solve_wheelset(geometry, -0.005)
    points = list(sides[1])
    lateral = [-300.0, -2000.0]
    for forces, load in ((None, 54.5e3), (lateral, 54.5e3 + 2000.0 * math.sin(0.3))):
        d, normal = share_load(points, load, G, NU, forces)
        assert np.all(normal > 5e3)
        f = forces or [0.0, 0.0]
        vertical = sum(n * math.cos(p.contact_angle_rad) - f_s * math.sin(p.contact_angle_rad)
                       for n, p, f_s in zip(normal, points, f))  # s = -1: the right wheel
        assert vertical == pytest.approx(load, rel=1e-12)
        for n, p in zip(normal, points):  # one rigid lowering d, Hertz's approach per patch
            _, _, approach, _ = hertz_ellipse(
                p.curvature_x_per_m, max(p.curvature_y_per_m, MIN_LATERAL_CURVATURE_PER_M), n,
                G, NU)
            assert (d - p.gap_m) * math.cos(p.contact_angle_rad) == pytest.approx(approach,
                                                                                 rel=1e-9)
    with pytest.raises(ValueError, match="vertical_load_N"):
        share_load(points, 0.0)
    with pytest.raises(ValueError, match="one side"):
        share_load([points[0], tread], 1e4)
    with pytest.raises(ValueError, match="lateral_forces_N"):
        share_load(points, 1e4, lateral_forces_N=[0.0])


def test_share_load_is_the_simulators_load_sharing(geometry, table):
    """The benchmark's two-patch loading is the simulator's (contact._share_load on the
    table's kernel rows) wherever the right wheel has both patches, 4.6 to 5.2 mm."""
    from damperml.sim.contact import _share_load, kernel_rows

    for shift in (0.0046, 0.0049, 0.005, 0.0052):
        i = round((-shift - table.y0_m) / table.step_m)
        _, _, sides = solve_wheelset(geometry, float(table.y_m[i]))
        _, ours = share_load(list(sides[1]), 54.5e3)
        rows = kernel_rows(table.patches[i:i + 1, 1])
        simulator = np.zeros((1, 4))
        _share_load(rows, 0, 54.5e3, simulator)
        assert np.count_nonzero(ours) == 2, shift
        np.testing.assert_allclose(ours, simulator[0, :2], rtol=1e-5)


def test_conicity_figure_and_errors(table):
    amplitudes = np.array([1.0, 3.0]) * 1e-3
    fig = plot_conicity(amplitudes, equivalent_conicity(table, amplitudes))
    assert fig.axes[0].get_xlabel() == "amplitude [mm]"
    with pytest.raises(ValueError, match="amplitudes_m"):
        equivalent_conicity(table, [0.0])
    with pytest.raises(ValueError, match="amplitudes_m"):
        equivalent_conicity(table, [0.05])


# -- the benchmark, case by case ----------------------------------------------------------------
#
# Every tolerance belongs to a case class (case_class) and is about twice the largest error
# measured in that class (class_maxima; docs/contact.md, "How the checks were sized"), except
# the tread's location and angle, which are the issue's 0.5 mm / 2 mrad (tighter than twice).
# test_tolerances_are_sized_to_what_is_achieved keeps it so: a tolerance more than 2.5 times
# what its class achieves fails, as does one below it.

TOLERANCES = {
    # the centred wheelset (both wheels) and the right wheel at 0.5 mm: the tread's gap is
    # almost flat over 18 mm, the 'contact point' defined only to within that width
    "conformal": {
        "location_mm": 3.0, "angle_mrad": 12.0,        # measured 2.50 mm, 10.0 mrad
        "cksi": 6e-4, "ceta": 2.5e-6, "cphi_per_mm": 4e-5,  # 3.2e-4, 1.2e-6, 2.2e-5 1/mm
        "approach_excess": (0.04, 0.6),  # Hertz on the local curvature is softer: +9.3 / 30.8 %
        "fn": 1.5e-3,                                   # 0.07 %
        "force": 0.10, "force_own": 0.25,              # 6.8 %, 16.7 % of mu FN
    },
    # the left wheel at 0.5 mm: a Hertzian tread patch in partial slip (CONTACT 0.84 mu FN)
    "tread, partial slip": {
        "location_mm": 0.5, "angle_mrad": 2.0,         # the issue's; measured 0.40, 1.35
        "cksi": 4e-5, "ceta": 1e-6, "cphi_per_mm": 6e-6,  # 1.8e-5, 2e-9 (CONTACT prints 4
        "approach": 0.02, "fn": 8e-4,                  # digits), 2.9e-6; 0.96 %, 0.04 %
        "force": 0.10, "force_own": 0.09,              # 4.9 %, 4.6 % of mu FN
        # FASTSIM's partial-slip deficit against the exact theory, abs(F_CONTACT) - abs(F),
        # measured 4.84 % of mu FN: +-10 % creep stiffness moves it to 1.1 / 9.1 %
        "deficit": (0.025, 0.075),
    },
    "tread": {
        "location_mm": 0.5, "angle_mrad": 2.0,         # the issue's; measured 0.32, 1.40
        "cksi": 1e-4, "ceta": 1.2e-5, "cphi_per_mm": 6e-6,  # 4.8e-5, 5.7e-6, 3.0e-6
        "approach": 0.03, "fn": 1.5e-3,                # 2.2 %, 0.06 %
        "force": 0.025, "force_own": 0.025,            # 2.1 %, 1.25 % of mu FN
    },
    # the right wheel at 5 mm: flange root and tread, two regions 10 mm apart, both bearing
    "root + tread": {
        "location_mm": 1.0, "angle_mrad": 10.0,        # measured 0.51 mm, 8.1 mrad
        "cksi": 6e-4, "ceta": 6e-5, "cphi_per_mm": 3e-5,  # 3.2e-4, 3.3e-5, 1.7e-5
        "approach": 0.01, "fn": 2.5e-3,                # 0.47 %, 0.12 %
        "force": 0.025, "force_own": 0.03,             # 1.2 %, 1.6 % of mu FN
    },
    "flange root": {  # the right wheel at 5.5 and 6 mm
        "location_mm": 0.09, "angle_mrad": 8.0,        # measured 0.045 mm, 4.2 mrad
        "cksi": 6e-5, "ceta": 8e-5, "cphi_per_mm": 1.6e-5,  # 3.1e-5, 3.9e-5, 8.3e-6
        "approach": 0.025, "fn": 1.5e-3,               # 1.2 %, 0.06 %
        "force": 0.007, "force_own": 0.008,            # 0.35 %, 0.40 % of mu FN
    },
    "flange flank": {  # the right wheel from 6.5 mm on
        "location_mm": 0.01, "angle_mrad": 0.2,        # measured 0.0041 mm, 0.092 mrad
        "cksi": 4e-4, "ceta": 1.6e-4, "cphi_per_mm": 1.5e-6,  # 1.8e-4, 8.4e-5, 6.1e-7
        "approach": 0.015, "fn": 3e-3,                 # 0.73 %, 0.16 %
        "force": 0.016, "force_own": 0.011,            # 0.81 %, 0.52 % of mu FN
    },
}
"""Per case class and check, the largest accepted error (a (low, high) pair: a signed check).
Checks: ``location_mm`` (YCP(W) and YCP(R)), ``angle_mrad`` (DELTCP), ``cksi``, ``ceta``,
``cphi_per_mm`` (our kinematics at our point against CONTACT's at its reference point),
``approach`` (relative; ``approach_excess`` signed), ``fn`` (relative), ``force`` (the force
vector's error over mu FN, FASTSIM on CONTACT's creepages), ``force_own`` (the same on our own
creepages: the whole chain), ``deficit`` (CONTACT's abs(F) / (mu FN) minus ours)."""

GEOMETRY_CHECKS = ("location_mm", "angle_mrad")
CREEPAGE_CHECKS = ("cksi", "ceta", "cphi_per_mm")
NORMAL_CHECKS = ("approach", "approach_excess", "fn")
FORCE_CHECKS = ("force", "force_own", "deficit")

SIZED_BY_OUTPUT_PRECISION = {("tread, partial slip", "ceta")}
"""Tolerances not sized from the measured error: CONTACT prints CETA to four digits (1.200E-03,
the yaw itself), and ours agrees to 2e-9, so the tolerance is that precision's 1e-6."""

LINEAR_LIMIT_TOL = 3e-3
"""FASTSIM's linear limit against Kalker's linear theory on every benchmark patch, relative to
the linear force: measured 0.15 % (the 20 x 20 grid's midpoint quadrature, the same on every
patch); a creep stiffness off by 10 % is off by 10 %."""


@needs_benchmark
def test_benchmark_case_classes(rows):
    """The classes the tolerances are sized for hold the cases they were measured on."""
    members = {}
    for r in rows:
        members.setdefault(r["kind"], []).append((r["side"], r["case"]))
        # the wheel region of the contact, ours and CONTACT's, agree in every case
        assert r["region"] == r["their_region"], (r["side"], r["case"])
    right = list(range(1, 22))
    assert members == {
        "conformal": [(0, 1), (1, 1), (1, 2)],
        "tread, partial slip": [(0, 2)],
        "tread": [(0, c) for c in right[2:]] + [(1, c) for c in range(3, 11)],
        "root + tread": [(1, 11)],
        "flange root": [(1, 12), (1, 13)],
        "flange flank": [(1, c) for c in range(14, 22)],
    }
    # two bearing patches in the right wheel's case 11 only, as CONTACT's contact map shows
    assert [(r["side"], r["case"]) for r in rows if r["n_patches"] == 2] == [(1, 11)]


@needs_benchmark
def test_tolerances_are_sized_to_what_is_achieved(rows):
    """Each tolerance covers its class's largest error and is at most 2.5 times it: a check
    that could not fail where the model is off by twice its error would be too loose."""
    maxima = class_maxima(rows)
    for kind, tolerances in TOLERANCES.items():
        for name, tol in tolerances.items():
            measured = maxima[kind][name]
            if isinstance(tol, tuple):
                assert tol[0] <= measured[0] and measured[1] <= tol[1], (kind, name)
                continue
            assert measured <= tol, (kind, name, measured, tol)
            if (kind, name) not in SIZED_BY_OUTPUT_PRECISION:
                assert tol <= 2.5 * measured, (kind, name, measured, tol)


@needs_benchmark
def test_benchmark_contact_location_and_angle(rows):
    assert not benchmark_failures(rows, GEOMETRY_CHECKS)


@needs_benchmark
def test_benchmark_jump_to_the_flange_at_the_same_shift(rows):
    for side in (0, 1):
        mine = [r for r in rows if r["side"] == side]
        first_ours = next((r["y_mm"] for r in mine if r["region"] == "flange"), None)
        first_theirs = next((r["y_mm"] for r in mine if r["their_region"] == "flange"), None)
        assert first_ours == first_theirs
        flank_ours = next((r["y_mm"] for r in mine if abs(r["deltcp"][0]) > 0.8), None)
        flank_theirs = next((r["y_mm"] for r in mine if abs(r["deltcp"][1]) > 0.8), None)
        assert flank_ours == flank_theirs
    right = [r for r in rows if r["side"] == 1]
    assert next(r["y_mm"] for r in right if r["region"] == "flange") == 5.0
    assert next(r["y_mm"] for r in right if abs(r["deltcp"][0]) > 0.8) == 6.5


@needs_benchmark
def test_benchmark_creepages(rows):
    """Our kinematics at our contact point against CONTACT's at its reference point."""
    assert not benchmark_failures(rows, CREEPAGE_CHECKS)


@needs_benchmark
def test_benchmark_approach_and_normal_force(rows):
    """Hertz's approach on our local curvatures against CONTACT's, on the tread and on the
    flange (root, flank, and the two-patch case 11 under its shared load); the normal force
    from the vertical load and the lateral creep force's vertical share."""
    assert not benchmark_failures(rows, NORMAL_CHECKS)


@needs_benchmark
def test_benchmark_tangential_forces(rows):
    """Hertz + FASTSIM on CONTACT's creepages against CONTACT's exact (non-Hertzian)
    solution, and FASTSIM's partial-slip deficit where the patch is Hertzian."""
    assert not benchmark_failures(rows, ("force", "deficit"))


@needs_benchmark
def test_benchmark_whole_chain_forces(rows):
    """Our contact point, our creepages from the case's kinematics, our Hertz patch(es) and
    load sharing, FASTSIM: the forces against CONTACT's."""
    assert not benchmark_failures(rows, ("force_own",))
    # where our creepages equal CONTACT's (the flank, within 1 %) the chain adds nothing
    for r in rows:
        if r["kind"] == "flange flank":
            assert math.hypot(r["fx_own"] - r["fx"][0], r["fs_own"] - r["fs"][0]) \
                < 0.01 * MU * r["fn"][1]


@needs_benchmark
def test_centred_wheelset_fx_has_the_linear_theorys_sign_and_size(rows):
    """Far from saturation (the centred wheelset, 8.5 % of mu FN) FX is Kalker's linear
    theory on our ellipse less FASTSIM's partial slip, in sign and size, on CONTACT's and on
    our own creepages; CONTACT's own FX vanishes (0.3 N: its pitch rate nulls the net slip of
    its non-elliptic patch, docs/contact.md), so the comparison is with the theory."""
    for r in (r for r in rows if r["case"] == 1):
        patch = r["patches"][r["first"]]
        assert abs(r["fx"][1]) < 1.0
        for creep, fx in ((r["creep_theirs"][r["first"]], r["fx"][0]),
                          (r["creep_own"][r["first"]], r["fx_own"])):
            linear, _ = kalker_linear(*creep, patch["a"], patch["b"], G, NU)
            assert math.copysign(1.0, linear) == -math.copysign(1.0, creep[0])  # F = -f xi
            # measured 0.853 (CONTACT's CKSI, 199 N) and 0.867 (ours, 485 N)
            assert 0.75 < fx / linear <= 1.0, (r["side"], fx, linear)


@needs_benchmark
def test_case_11_is_two_patches_as_in_contacts_contact_map(rows):
    """The right wheel at 5 mm: CONTACT's one 'patch' is two regions, the flange root and
    the tread 10 mm apart (its contact map). Ours: both candidates bear under the shared
    load, with the map's sizes and spacing; loaded as one patch instead, the approach is
    10.7 % too large and the force 4.2 % of mu FN off (as two: 0.47 %, 1.2 %)."""
    r = next(r for r in rows if (r["side"], r["case"]) == (1, 11))
    regions = read_contact_map(BENCHMARK_DIR / "mbench_a22_right.ref_out", 11)
    assert len(regions) == 2
    flange, tread = sorted(regions, key=lambda g: -g["longest"] / len(g["rows"]))
    ours = dict(zip((p.region for p in r["points"]), r["patches"]))
    dx = ds = 0.2  # mm, the .inp's DX, DS
    for theirs, patch in ((flange, ours["flange"]), (tread, ours["tread"])):
        # extents within one element (measured: 0.8 and 0.2 elements on the root's
        # 8.6 x 1.2 mm, 0.5 and 0.2 on the tread's 3.5 x 2.6 mm) ...
        assert abs(2e3 * patch["a"] / dx - theirs["longest"]) < 1.0
        assert abs(2e3 * patch["b"] / ds - len(theirs["rows"])) < 1.0
        # ... and the areas, which say how the load is shared, within 15 % (-6.8 %, +2.5 %)
        area = math.pi * patch["a"] * patch["b"] * 1e6
        assert area == pytest.approx(theirs["elements"] * dx * ds, rel=0.15)
    # their spacing across the patch, centre to centre: 10.4 mm ours, 10.3 CONTACT's
    def centre(g):
        return float(np.mean(g["rows"])) * ds
    tp, fp = (next(p for p in r["points"] if p.region == k) for k in ("tread", "flange"))
    delta = -r["ref"]["deltcp"]  # right wheel: CONTACT's angle is negative
    e_s = np.array([math.cos(delta), -math.sin(delta)])  # the patch plane's lateral axis
    spacing = abs(float(np.array([tp.y_m - fp.y_m, tp.z_m - fp.z_m]) @ e_s)) * 1e3
    assert spacing == pytest.approx(abs(centre(tread) - centre(flange)), abs=2 * ds)
    # loaded as one patch (the flange root alone) it is what the single-patch model gave
    alone = loaded_wheel([fp], [r["creep_theirs"][r["points"].index(fp)]], r["fz_N"])
    ref = r["ref"]
    error = math.hypot(alone["fx"] - ref["fx"], alone["fs"] - ref["fs"]) / (MU * ref["fn"])
    assert alone["patches"][0]["approach"] * 1e3 / ref["approach"] > 1.08  # measured 1.107
    assert error > 2.0 * r["force_error"]  # measured 4.2 % against 1.2 % as two patches


@needs_benchmark
def test_fastsim_linear_limit_on_the_benchmark_patches(rows):
    """The creep force slope at vanishing creepage on every bearing benchmark patch (a/b from
    0.5 to 23) is Kalker's exact linear theory for its ellipse."""
    errors = linear_limit_errors(rows)
    assert len(errors) == 43  # 42 cases, case 11 with two patches
    assert max(e["error"] for e in errors) < LINEAR_LIMIT_TOL


@needs_benchmark
@pytest.mark.parametrize("stiffness_scale", [0.9, 1.1])
def test_a_creep_stiffness_off_by_ten_percent_fails_the_force_checks(rows, stiffness_scale):
    """The checks' sensitivity, proven: FASTSIM with its creep stiffness scaled by 0.9 or 1.1
    (the flexibilities L1, L2, L3 over the scale; Hertz unchanged) is rejected by the force
    checks against CONTACT (the partial-slip deficit of the left wheel at 0.5 mm) and by the
    linear-limit check; the unmutated model passes both. The saturated cases cannot tell (38
    of the 42 wheel cases saturate), and in partial slip a 10 % stiffer FASTSIM is closer to
    CONTACT than the model: what bites there is FASTSIM's own partial-slip deficit."""
    assert not benchmark_failures(mutated(rows, 1.0), FORCE_CHECKS)
    assert max(e["error"] for e in linear_limit_errors(rows, 1.0)) < LINEAR_LIMIT_TOL
    failures = benchmark_failures(mutated(rows, stiffness_scale), FORCE_CHECKS)
    assert any(f.startswith("left case 2 (tread, partial slip): deficit") for f in failures)
    errors = linear_limit_errors(rows, stiffness_scale)
    assert min(e["error"] for e in errors) > 30 * LINEAR_LIMIT_TOL  # measured 9.9 %, 10.2 %
    # the saturated treads and flanges alone would have let it pass
    saturated = [r for r in mutated(rows, stiffness_scale)
                 if r["kind"] in ("tread", "flange root", "flange flank")
                 and r["saturation"] > 0.999]
    assert len(saturated) == 27
    assert not benchmark_failures(saturated, ("force",))


@needs_benchmark
def test_docs_table_is_current(rows):
    text = DOC.read_text(encoding="utf-8")
    match = re.search(r"<!-- benchmark-table:start -->\n(.*?)\n<!-- benchmark-table:end -->",
                      text, re.DOTALL)
    assert match, f"{DOC} lacks the benchmark-table markers"
    assert match.group(1).strip() == markdown_tables(rows).strip(), (
        "docs/contact.md's benchmark tables are stale: regenerate them with "
        "`python tests/test_contact_geometry.py`")


if __name__ == "__main__":
    if not BENCHMARK_DIR.is_dir():
        sys.exit(f"no benchmark folder {BENCHMARK_DIR}")
    print(markdown_tables(benchmark_rows(WheelsetGeometry(load_profile_pair("s1002_uic60")))))
