"""The one home of config schemas: every group's keys, types and constraints.

Each config group the code reads has one schema here (:data:`GROUPS`), declared with three
small types modelled on scikit-learn's ``sklearn.utils._param_validation``:

* :class:`Key`: a leaf; its value must satisfy one of its constraints
  (:class:`Interval`, :class:`Options`, :class:`Array`, a type such as ``str`` or ``bool``, or
  a :class:`Node` for a mapping), or be null where ``nullable``; ``Key()`` takes any value;
* :class:`Node`: a mapping with known keys; any other key is refused, a missing key that is
  not ``optional`` too;
* :class:`Entries`: a mapping of free names (the scenarios, the fault fractions), each entry
  checked by one schema.

A schema declares names, types, units and constraints, never values: the defaults live in
``conf/`` only, so the code reads what the schema guarantees (``vehicle.gravity_m_s2``, not
``p.get("gravity_m_s2", 9.81)``). ``optional`` keys are those some readers' inputs lack on
purpose (a dataset manifest has no ``features.kind``, the linear contact no
``contact.model``). Every error names the full key path and the bad value in one format::

    vehicle.mass.carbody_kg = -5.0: must be > 0 [kg]
    vehicle.primary: unknown key(s) ['k_vertcal_N_m']; known: ['k_longitudinal_N_m', ...]

Options that name what the code implements (``contact.model``, ``features.kind``) refer to the
implementing module's constant (``Options(str, ref="damperml.sim.contact:CONTACT_MODELS")``),
read when first checked, so the list of values is declared once and this module imports
nothing of the package.
"""

from __future__ import annotations

import copy
import importlib
import math
from collections.abc import Callable, Collection, Iterator, Sequence
from collections.abc import Mapping as MappingABC
from numbers import Integral, Real
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

__all__ = [
    "ANY",
    "ANALYSIS",
    "FEATURES",
    "GROUPS",
    "IRREGULARITY",
    "IRREGULARITY_SYNTHESIS",
    "PROFILE_CONTACT_KEYS",
    "ROBUSTNESS",
    "SCENARIO",
    "SPLIT_SUBSET",
    "VEHICLE",
    "Array",
    "DirectoryName",
    "ConfigError",
    "Entries",
    "Interval",
    "Key",
    "Node",
    "Options",
    "Requires",
    "validate",
]


class ConfigError(ValueError):
    """A config value or key the schema refuses (a ValueError, as the apps have always raised)."""


# --------------------------------------------------------------------------------------------
# Constraints
# --------------------------------------------------------------------------------------------


def _is_number(value: Any, kind: type) -> bool:
    # bool is an Integral in Python but never a number in a config
    return isinstance(value, kind) and not isinstance(value, bool)


class Interval:
    """A number of ``type`` between ``left`` and ``right`` (None: unbounded), finite.

    Parameters
    ----------
    type : Real or Integral
        ``Integral`` asks for an integer (``3``, not ``3.0``), ``Real`` for any finite number.
    left, right : float or None
        Bounds; None leaves that side open.
    closed : {"left", "right", "both", "neither"}
        Which bounds belong to the interval.

    Examples
    --------
    >>> str(Interval(Real, 0, None, closed="neither")), str(Interval(Real, 0, 1, closed="left"))
    ('> 0', 'in [0, 1)')
    >>> Interval(Integral, 1, None, closed="left").is_satisfied_by(2.0)
    False
    """

    def __init__(self, type: type, left: float | None, right: float | None, *,  # noqa: A002
                 closed: str) -> None:
        if closed not in ("left", "right", "both", "neither"):
            raise ValueError(f"closed = {closed!r}; expected left, right, both or neither")
        self.type, self.left, self.right, self.closed = type, left, right, closed

    def is_satisfied_by(self, value: Any) -> bool:
        if not _is_number(value, self.type) or not math.isfinite(value):
            return False
        lo_in = self.closed in ("left", "both")
        hi_in = self.closed in ("right", "both")
        if self.left is not None and not (value >= self.left if lo_in else value > self.left):
            return False
        return self.right is None or (value <= self.right if hi_in else value < self.right)

    def __str__(self) -> str:
        what = "an integer " if self.type is Integral else ""
        lo_in = self.closed in ("left", "both")
        hi_in = self.closed in ("right", "both")
        if self.left is None and self.right is None:
            return "an integer" if self.type is Integral else "a finite number"
        if self.right is None:
            return f"{what}{'>=' if lo_in else '>'} {self.left:g}"
        if self.left is None:
            return f"{what}{'<=' if hi_in else '<'} {self.right:g}"
        return (f"{what}in {'[' if lo_in else '('}{self.left:g}, {self.right:g}"
                f"{']' if hi_in else ')'}")


class DirectoryName:
    """A name that stays inside its folder: letters, digits, ``.``, ``_``, ``-``, not starting
    with ``.`` (a campaign, a dataset version).

    Examples
    --------
    >>> DirectoryName().is_satisfied_by("diagnosis-test"), DirectoryName().is_satisfied_by("../x")
    (True, False)
    """

    def is_satisfied_by(self, value: Any) -> bool:
        return (isinstance(value, str) and bool(value) and value[0] != "."
                and all(c.isalnum() or c in "._-" for c in value))

    def __str__(self) -> str:
        return "a name of letters, digits, '.', '_' and '-' (not a path, no leading '.')"


class Options:
    """One of a set of values of ``type``.

    Parameters
    ----------
    type : type
        The values' type (``str``, ``int``...).
    options : collection, optional
        The values, in the order the message lists them.
    ref : str, optional
        ``"module:NAME"`` of the implementing module's constant that lists them, read on first
        use (declared once, where the code that implements them lives).
    """

    def __init__(self, type: type, options: Collection | None = None, *,  # noqa: A002
                 ref: str | None = None) -> None:
        if (options is None) == (ref is None):
            raise ValueError("give either options or ref")
        self.type, self._options, self.ref = type, options, ref

    @property
    def options(self) -> tuple:
        """The allowed values (the referenced constant's, read once)."""
        if self._options is None:
            module, name = str(self.ref).split(":")
            self._options = getattr(importlib.import_module(module), name)
        return tuple(self._options)

    def is_satisfied_by(self, value: Any) -> bool:
        return (isinstance(value, self.type) and not (isinstance(value, bool)
                                                      and self.type is not bool)
                and value in self.options)

    def __str__(self) -> str:
        return f"one of {list(self.options)}"


class Array:
    """A list of ``length`` (None: any, at least one) values each satisfying ``item``.

    Examples
    --------
    >>> a = Array(Interval(Real, 0, None, closed="neither"), length=2)
    >>> a.is_satisfied_by([1.0, 2.0]), a.is_satisfied_by([1.0]), str(a)
    (True, False, 'a list of 2 values each > 0')
    """

    def __init__(self, item: Any, *, length: int | None = None, min_length: int = 1) -> None:
        self.item, self.length, self.min_length = _constraint(item), length, min_length

    def is_satisfied_by(self, value: Any) -> bool:
        if isinstance(value, (str, bytes, MappingABC)) or not isinstance(value, Sequence):
            return False
        if (len(value) != self.length) if self.length is not None else len(value) < self.min_length:
            return False
        return all(self.item.is_satisfied_by(v) for v in value)

    def __str__(self) -> str:
        n = f"{self.length} values" if self.length is not None else (
            "values" if self.min_length <= 0 else "one or more values")
        return f"a list of {n} each {self.item}"


class _InstanceOf:
    """A value of a Python type (``str``, ``bool``, ``Real``...)."""

    _WORDS = {str: "a string", bool: "true or false", Real: "a number", Integral: "an integer"}

    def __init__(self, type: type) -> None:  # noqa: A002
        self.type = type

    def is_satisfied_by(self, value: Any) -> bool:
        if isinstance(value, bool) and self.type is not bool:
            return False
        if self.type in (Real, float) and _is_number(value, Real):
            return math.isfinite(value)
        return isinstance(value, self.type)

    def __str__(self) -> str:
        return self._WORDS.get(self.type, f"a {self.type.__name__}")


def _constraint(c: Any) -> Any:
    return _InstanceOf(c) if isinstance(c, type) else c


# --------------------------------------------------------------------------------------------
# Schemas
# --------------------------------------------------------------------------------------------

_SKIP = object()
"""A value not to check here: an interpolation that does not resolve outside its app, ``???``."""


def _get(node: Any, key: str) -> Any:
    """``node[key]``, or :data:`_SKIP` for a DictConfig value its reader resolves later."""
    if not isinstance(node, DictConfig):
        return node[key]
    if OmegaConf.is_missing(node, key):
        return _SKIP
    try:
        return node[key]
    except OmegaConfBaseException:
        return _SKIP


class Key:
    """A leaf of a schema: its constraints (any one satisfied), unit and presence.

    Parameters
    ----------
    *constraints
        :class:`Interval`, :class:`Options`, :class:`Array`, a :class:`Node` or
        :class:`Entries` (a mapping so checked), or a type (``str``, ``bool``, ``Real``).
        None given: any value.
    unit : str, optional
        Shown in the message, e.g. ``"kg"``.
    nullable : bool
        Null is allowed (and then means what the reader documents).
    optional : bool
        The key may be absent.
    hint : str, optional
        Words appended to the message (an example of a good value).
    """

    def __init__(self, *constraints: Any, unit: str | None = None, nullable: bool = False,
                 optional: bool = False, hint: str = "") -> None:
        self.constraints = tuple(_constraint(c) for c in constraints)
        self.unit, self.nullable, self.optional, self.hint = unit, nullable, optional, hint

    @property
    def node(self) -> Node | Entries | None:
        """The schema of a mapping value, if the key has one."""
        return next((c for c in self.constraints if isinstance(c, (Node, Entries))), None)

    def describe(self) -> str:
        """``must be > 0 [kg]``: what the message says after the value."""
        words = " or ".join(
            "a mapping" if isinstance(c, (Node, Entries)) else str(c) for c in self.constraints)
        if self.nullable:
            words += " or null"
        return f"must be {words}" + (f" [{self.unit}]" if self.unit else "")

    def check(self, value: Any, path: str) -> None:
        """Raise :class:`ConfigError` ``"<path> = <value>: must be ..."`` unless ``value`` fits."""
        if value is _SKIP or not self.constraints or (value is None and self.nullable):
            return
        for c in self.constraints:
            if isinstance(c, (Node, Entries)):
                if isinstance(value, MappingABC):
                    c.check(value, path)
                    return
            elif c.is_satisfied_by(value):
                return
        raise ConfigError(f"{path} = {_plain(value)!r}: {self.describe()}{self.hint}")


def _plain(value: Any) -> Any:
    """A DictConfig/ListConfig value as plain containers, for the message."""
    return OmegaConf.to_container(value, resolve=False) if OmegaConf.is_config(value) else value


class Requires:
    """Keys a node needs when one of its keys has a value (``contact.model: profile``).

    Parameters
    ----------
    key : str
    value : Any
    keys : sequence of str
        Needed then (declared ``optional`` in the node).
    """

    def __init__(self, key: str, value: Any, keys: Sequence[str]) -> None:
        self.key, self.value, self.keys = key, value, tuple(keys)

    def check(self, node: MappingABC, path: str) -> None:
        if self.key in node and node[self.key] == self.value:
            missing = [k for k in self.keys if k not in node]
            if missing:
                name = path.rsplit(".", 1)[-1]
                raise ConfigError(f"{path}.{self.key} = {self.value!r}: needs "
                                  + ", ".join(f"{name}.{k}" for k in missing))


class Node(MappingABC):
    """A mapping with known keys (a mapping itself: key -> :class:`Key` or :class:`Node`).

    Parameters
    ----------
    keys : mapping of str to Key or Node
        The known keys, in the order messages list them.
    rules : sequence of Requires, optional
        Cross-key requirements.
    hints : mapping of str to str, optional
        Extra words for an unknown key that once existed (``n_harmonics``).
    optional, nullable : bool
        As a value of its parent (see :class:`Key`).
    """

    def __init__(self, keys: MappingABC[str, Key | Node | Entries], *,
                 rules: Sequence[Requires] = (), hints: MappingABC[str, str] | None = None,
                 optional: bool = False, nullable: bool = False) -> None:
        self.keys_ = dict(keys)
        self.rules, self.hints = tuple(rules), dict(hints or {})
        self.optional, self.nullable = optional, nullable

    def __getitem__(self, key: str) -> Key | Node | Entries:
        return self.keys_[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys_)

    def __len__(self) -> int:
        return len(self.keys_)

    def __repr__(self) -> str:
        return f"Node({list(self.keys_)})"

    def check_unknown(self, node: MappingABC, path: str) -> None:
        """Raise ``"<path>: unknown key(s) [...]; known: [...]"`` for a key not declared."""
        unknown = sorted(set(map(str, node)) - set(self.keys_))
        if unknown:
            hint = "".join(self.hints.get(k, "") for k in unknown)
            raise ConfigError(f"{path}: unknown key(s) {unknown}; known: {list(self.keys_)}"
                              f"{hint}")

    def check_values(self, node: MappingABC, path: str) -> None:
        """Check the constraints of the keys present (not unknown or missing keys)."""
        present = set(map(str, node))
        for key, spec in self.keys_.items():
            if key in present:
                _check_value(spec, _get(node, key), f"{path}.{key}")

    def check(self, node: Any, path: str) -> None:
        """Raise :class:`ConfigError` for an unknown key, a bad value, then a missing key.

        Parameters
        ----------
        node : mapping
            The config node (``DictConfig`` or dict).
        path : str
            Its full dotted name, for the message (``vehicle.primary``).
        """
        if not isinstance(node, MappingABC):
            raise ConfigError(f"{path} = {_plain(node)!r}: must be a mapping"
                              + (" or null" if self.nullable else ""))
        self.check_unknown(node, path)
        self.check_values(node, path)
        for rule in self.rules:  # before the missing keys: it says why they are needed
            rule.check(node, path)
        present = set(map(str, node))  # `in` is False for a DictConfig's ??? value
        missing = [k for k, spec in self.keys_.items() if not spec.optional and k not in present]
        if missing:
            raise ConfigError(f"{path}: missing key(s) {missing}")


class Entries:
    """A mapping of free names, every entry checked by ``entry`` (``scenarios``, fault fractions).

    Parameters
    ----------
    entry : Key or Node
        The schema of each value.
    name : Key, optional
        The constraint on each name (default: any).
    optional, nullable : bool
        As a value of its parent.
    """

    def __init__(self, entry: Key | Node, *, name: Key | None = None, optional: bool = False,
                 nullable: bool = False) -> None:
        self.entry, self.name = entry, name
        self.optional, self.nullable = optional, nullable

    def check(self, node: Any, path: str) -> None:
        if not isinstance(node, MappingABC):
            raise ConfigError(f"{path} = {_plain(node)!r}: must be a mapping"
                              + (" or null" if self.nullable else ""))
        for key in node:
            if self.name is not None:
                self.name.check(key, f"{path} name {key!r}")
            _check_value(self.entry, _get(node, key), f"{path}.{key}")


def _check_value(spec: Key | Node | Entries, value: Any, path: str) -> None:
    if value is _SKIP:
        return
    if isinstance(spec, Key):
        spec.check(value, path)
    elif value is None and spec.nullable:
        return
    else:
        spec.check(value, path)


def validate(node: Any, schema: Node | Entries, path: str) -> Any:
    """Check a config node against its schema and return it unchanged.

    Parameters
    ----------
    node : mapping
        A config node (``DictConfig`` or dict).
    schema : Node or Entries
    path : str
        The node's full dotted name (``vehicle``, ``scenarios.Sc2``).

    Returns
    -------
    mapping
        ``node``.

    Raises
    ------
    ConfigError
        The first unknown or missing key, or bad value, with its full path.

    Examples
    --------
    >>> validate({"mass": {"carbody_kg": -5.0}}, Node({"mass": Node({"carbody_kg": Key(
    ...     Interval(Real, 0, None, closed="neither"), unit="kg")})}), "vehicle")
    Traceback (most recent call last):
    ...
    damperml.schema.ConfigError: vehicle.mass.carbody_kg = -5.0: must be > 0 [kg]
    """
    schema.check(node, path)
    return node


# --------------------------------------------------------------------------------------------
# Shorthands for the declarations below
# --------------------------------------------------------------------------------------------

ANY = Key()
"""Any value (a node another reader checks, or not yet typed)."""

_POS = Interval(Real, 0, None, closed="neither")
_NONNEG = Interval(Real, 0, None, closed="left")
_FRACTION = Interval(Real, 0, 1, closed="left")
_COUNT = Interval(Integral, 1, None, closed="left")
_NUMBERS = Array(Real)
_INTS = Array(Integral)
_STRS = Array(str)


def _pos(unit: str, **kw: Any) -> Key:
    return Key(_POS, unit=unit, **kw)


def _nonneg(unit: str, **kw: Any) -> Key:
    return Key(_NONNEG, unit=unit, **kw)


def _keys(names: str, make: Callable[[], Key]) -> dict[str, Key]:
    return {n: make() for n in names.split()}


def _with(spec: Key | Node | Entries, **attrs: Any) -> Key | Node | Entries:
    """A copy of ``spec`` with other presence (``optional``, ``nullable``)."""
    out = copy.copy(spec)
    for name, value in attrs.items():
        setattr(out, name, value)
    return out


# --------------------------------------------------------------------------------------------
# vehicle (conf/vehicle/*.yaml; damperml.sim.vehicle.CoachModel, damperml.sim.contact)
# --------------------------------------------------------------------------------------------

PROFILE_CONTACT_KEYS: tuple[str, ...] = (
    "profiles", "rail_lateral_stiffness_N_m", "linearisation_amplitude_m", "table_y_max_m",
    "table_step_m", "creep_table_nodes", "fastsim_grid",
)
"""Keys of ``vehicle.contact`` that ``model: profile`` needs
(``conf/vehicle/manchester_coach_profile.yaml``; :func:`damperml.sim.contact.load_profile_contact`)."""

PROFILE_PAIR = Node({  # conf/profiles/*.yaml, damperml.sim.profiles.ProfilePair.from_config
    "name": Key(str, optional=True),
    "wheel_file": Key(str), "rail_file": Key(str),
    "rail_file_inclined": Key(bool),
    "rail_inclination": Key(Interval(Real, None, None, closed="neither"), unit="-"),
    "track_gauge_m": _pos("m"),
    "gauge_measuring_depth_m": _nonneg("m"),
    "flange_back_distance_m": _pos("m"),
    "flange_back_position_m": Key(Real, unit="m"),
    "nominal_rolling_radius_m": _pos("m"),
})
"""A wheel/rail profile pair (``vehicle.contact.profiles`` given inline instead of by name)."""

CONTACT = Node({
    # the linear contact (damperml.sim.contact.ContactParameters)
    "conicity": _pos("-"),
    "friction_coefficient": _pos("-"),
    "flangeway_clearance_m": _pos("m"),
    "flange_stiffness_N_m": _pos("N/m"),
    "flange_damping_Ns_m": _nonneg("N s/m"),
    "flange_blend_m": _pos("m"),
    "youngs_modulus_Pa": _pos("Pa"),
    "poisson_ratio": Key(Interval(Real, 0, 0.5, closed="left"), unit="-"),
    "shear_modulus_Pa": _pos("Pa"),
    "semi_axis_a_ref_m": _pos("m"),
    "semi_axis_b_ref_m": _pos("m"),
    "reference_load_N": _pos("N"),
    "kalker_c11": _pos("-"),
    "kalker_c22": _pos("-"),
    "kalker_c23": Key(Real, unit="-"),
    "saturation": Key(Options(str, ("shen_hedrick_elkins",))),
    # absent: the linear contact (conf/vehicle/manchester_coach.yaml states no model)
    "model": Key(Options(str, ref="damperml.sim.contact:CONTACT_MODELS"), optional=True),
    # the real-profile contact (model: profile)
    "profiles": Key(str, PROFILE_PAIR, optional=True),
    "rail_lateral_stiffness_N_m": _pos("N/m", optional=True),
    "linearisation_amplitude_m": _pos("m", optional=True),
    "table_y_max_m": _pos("m", optional=True),
    "table_step_m": _pos("m", optional=True),
    "creep_table_nodes": Key(_COUNT, optional=True),
    "fastsim_grid": Key(Array(_COUNT, length=2), optional=True),
}, rules=[Requires("model", "profile", PROFILE_CONTACT_KEYS)])
"""``vehicle.contact``: the linear contact's parameters, and the profile contact's."""

SENSOR = Node({
    # a body name: the coach checks it against its bodies (carbody, bogie1, ... ws4)
    "body": Key(str),
    "point_m": Key(Array(Real, length=3), unit="m",
                   hint=" ([dx forward of x_from's reference x, y left, z above rail])"),
    "axis": Key(Options(str, ref="damperml.channels:AXES")),
    "x_from": Key(str, optional=True),
    "tags": Key(Entries(Key(str, Integral)), optional=True),
})
"""One accelerometer of ``vehicle.sensors`` (:class:`damperml.channels.Sensor`)."""

SENSORS = Entries(SENSOR)
"""``vehicle.sensors``: sensor name -> :data:`SENSOR`, in channel order
(:meth:`damperml.channels.SensorLayout.from_config`)."""

VEHICLE = Node({
    "name": Key(str),
    "geometry": Node(_keys(
        "bogie_pivot_half_spacing_m wheelbase_half_m wheel_radius_m contact_half_distance_m "
        "primary_lateral_half_spacing_m secondary_lateral_half_spacing_m carbody_cg_height_m "
        "bogie_cg_height_m axle_height_m secondary_height_m traction_rod_height_m",
        lambda: _pos("m"))),
    "mass": Node(_keys("carbody_kg bogie_kg wheelset_kg", lambda: _pos("kg"))),
    "inertia": Node(_keys(
        "carbody_roll_kgm2 carbody_pitch_kgm2 carbody_yaw_kgm2 bogie_roll_kgm2 bogie_pitch_kgm2 "
        "bogie_yaw_kgm2 wheelset_roll_kgm2 wheelset_yaw_kgm2", lambda: _pos("kg m^2"))),
    "primary": Node({  # per axlebox
        **_keys("k_longitudinal_N_m k_lateral_N_m k_vertical_N_m", lambda: _nonneg("N/m")),
        **_keys("c_longitudinal_Ns_m c_lateral_Ns_m c_vertical_Ns_m", lambda: _nonneg("N s/m")),
    }),
    "secondary": Node({
        **_keys("k_longitudinal_N_m k_lateral_N_m k_vertical_N_m", lambda: _nonneg("N/m")),
        **_keys("c_vertical_Ns_m c_lateral_Ns_m", lambda: _nonneg("N s/m")),
        **_keys("k_yaw_bending_Nm_rad anti_roll_bar_Nm_rad", lambda: _nonneg("N m/rad")),
    }),
    "traction_rod": Node({"k_N_m": _nonneg("N/m"), "c_Ns_m": _nonneg("N s/m")}),
    "bump_stop": Node({
        "gap_m": _nonneg("m"),
        "displacement_mm": Key(_NUMBERS, unit="mm"),
        "force_N": Key(_NUMBERS, unit="N"),
    }),
    "contact": CONTACT,
    "gravity_m_s2": _pos("m/s^2"),
    "sensors": SENSORS,
})
"""The ``vehicle`` group: every key :class:`damperml.sim.vehicle.CoachModel` reads."""


# --------------------------------------------------------------------------------------------
# irregularity (conf/irregularity/*.yaml; damperml.sim.irregularity)
# --------------------------------------------------------------------------------------------

IRREGULARITY_SYNTHESIS = Node({
    "harmonics_per_decade": _pos("1/decade"),
    "wavelength_min_m": _pos("m"),
    "wavelength_max_m": _pos("m"),
    "spacing": Key(Options(str, ref="damperml.sim.irregularity:SPACINGS")),
    "lateral_rails": Key(Options(str, ref="damperml.sim.irregularity:LATERAL_RAILS")),
})
"""The synthesis keys of ``irregularity`` (what ``simulate.irregularity`` may replace)."""

SPECTRUM = Node({
    "name": Key(str, optional=True),
    "type": Key(optional=True),  # accepted and ignored (GermanSpectrum.from_config)
    **_keys("a_vertical_m_rad a_alignment_m_rad a_gauge_m_rad", lambda: _nonneg("m rad", optional=True)),
    **_keys("omega_c_rad_m omega_r_rad_m omega_s_rad_m", lambda: _pos("rad/m", optional=True)),
    "half_gauge_m": _pos("m", optional=True),
})
"""``irregularity.spectrum`` (:meth:`damperml.sim.irregularity.GermanSpectrum.from_config`);
keys left out take the spectrum's own."""

_N_HARMONICS_HINT = {"n_harmonics": "; the harmonic count is set per decade of wavelength "
                                    "(harmonics_per_decade: 87 gives 200 over 5-1000 m)"}

IRREGULARITY = Node({
    "spectrum": SPECTRUM,
    # keys left out take TrackIrregularities' values (a library call); conf/ states them all
    **{k: _with(v, optional=True) for k, v in IRREGULARITY_SYNTHESIS.items()},
    "seed": Key(Integral, optional=True),
    "name": Key(str, optional=True),
}, hints=_N_HARMONICS_HINT)
"""The ``irregularity`` group (:meth:`damperml.sim.irregularity.TrackIrregularities.from_config`)."""


# --------------------------------------------------------------------------------------------
# features, split, scenarios (the learning side)
# --------------------------------------------------------------------------------------------

# Every key is optional: FeatureConfig.from_mapping also reads a dataset manifest's
# features_config, whose layout leaves out what the kind does not use (docs/features.md).
FEATURES = Node({
    "version": Key(str, optional=True),
    "campaign": Key(optional=True),  # a name or a list of names
    "description": Key(str, optional=True),
    "kind": Key(Options(str, ref="damperml.ml.features:FEATURE_KINDS"), optional=True),
    "bins": Node({"width_hz": _pos("Hz", optional=True), "count": Key(_COUNT, optional=True)},
                 optional=True, nullable=True),
    "welch": Node({
        "window": Key(str, optional=True),
        "segment_s": _pos("s", optional=True),
        "overlap": Key(_FRACTION, optional=True),
        "detrend": Key(Options(str, ref="damperml.ml.features:DETRENDS"), optional=True),
    }, optional=True, nullable=True),
    "normalisation": Key(Options(str, ref="damperml.ml.features:NORMALISATIONS"),
                         nullable=True, optional=True),
    "log_psd": Node({
        "floor": _pos("-", optional=True),
        "reference": Key(Options(str, ref="damperml.ml.transmissibility:LOG10_REFERENCES"),
                         optional=True),
    }, optional=True, nullable=True),
    "transmissibility": Node({"coherence": Key(bool, optional=True),
                              "ratios": Key(bool, optional=True)},
                             optional=True, nullable=True),
    "windows": Node({"length_m": _pos("m", nullable=True, optional=True),
                     "overlap": Key(_FRACTION, optional=True)}, optional=True, nullable=True),
    "sections": Key(_INTS, nullable=True, optional=True),
    "min_record_s": _pos("s", optional=True),
})
"""The ``features`` group (:class:`damperml.ml.features.FeatureConfig`)."""

SPLIT_SUBSET = Node({
    "sections": Key(_INTS, nullable=True, optional=True),
    "seeds": Key(_INTS, nullable=True, optional=True),
    "speed_kmh_range": Key(Array(Real, length=2), unit="km/h", nullable=True, optional=True),
    "campaigns": Key(_STRS, nullable=True, optional=True),
})
"""One subset of the ``split`` group (``train``, ``val``, ``test``): filters, each left out or
null selects everything (:func:`damperml.ml.datasets.split_dataset`)."""

SPLIT = Entries(SPLIT_SUBSET)
"""The ``split`` group: subset name -> :data:`SPLIT_SUBSET`."""

SCENARIO = Node({
    "faults": Key(Entries(ANY), nullable=True, optional=True,  # component (or corner) -> fraction
                  hint=" of suspension component (or corner: its primary damper) to "
                       "fraction of nominal, e.g. faults={1L: 0.1}"),
    "category": Key(Integral, optional=True),
    "description": Key(str, optional=True),
})
"""One entry of the ``scenarios`` group (:func:`damperml.scenarios.scenarios_from_config`
checks the component names, fractions and category range)."""

SCENARIOS = Entries(SCENARIO)
"""The ``scenarios`` group: free scenario names -> :data:`SCENARIO`."""


# --------------------------------------------------------------------------------------------
# analysis, robustness (groups composed with +group=...)
# --------------------------------------------------------------------------------------------

ANALYSIS = Node({
    "fault": Key(Entries(ANY)),  # damper -> fraction of c_nom
    "s_curve": Node({
        "track": Key(str), "speed_kmh": _pos("km/h"), "lead_in_m": _pos("m"),
        "flange_angle_deg": Key(Interval(Real, 0, 90, closed="neither"), unit="deg"),
        "mu": Key(_NONNEG, nullable=True),
    }),
    "psd": Node({
        "track": Key(str), "speeds_kmh": Key(Array(_POS), unit="km/h"),
        "sections": Key(_INTS), "channels": Key(_STRS),
        "max_length_m": _pos("m", nullable=True),
    }),
    "modes": Node({"speed_kmh": _pos("km/h")}),
})
"""The ``analysis`` group (``conf/analysis/study.yaml``;
:func:`damperml.analysis.save_study_figures`)."""

ROBUSTNESS = Node({
    "model_uri": Key(str, nullable=True),  # null: apps.robustness says how to name one
    "experiment": Key(str), "detector": Key(bool),
    "detector_sections": Key(_INTS), "output_dir": Key(str),
    "select": Key(_STRS, nullable=True),
    "base": Key(Array(str, min_length=0)),
    "axes": Key(Entries(ANY)),  # axis -> variants, checked by apps.robustness.plan_variants
})
"""The ``robustness`` group (``conf/robustness/default.yaml``; :mod:`damperml.apps.robustness`)."""


# --------------------------------------------------------------------------------------------
# The groups of the apps: key names; their readers check the values
# --------------------------------------------------------------------------------------------

def _open(*names: str, **nodes: Node) -> Node:
    """A group whose listed keys take any value and whose ``nodes`` are mappings or null."""
    return Node({**{n: ANY for n in names}, **nodes})


def _sub(*names: str) -> Node:
    return Node({n: ANY for n in names}, nullable=True)


SIMULATE = Node({
    # checked in the plan, before any work: a value only a worker reads would fail there,
    # after the campaign had run (the lists, speeds and fs_hz are plan_runs' own checks)
    **{n: ANY for n in ("scenarios", "speeds_kmh", "seeds", "fs_hz", "integrator",
                        "payload_kg", "contact_outputs")},
    "campaign": Key(DirectoryName()),
    "substeps": Key(_COUNT),
    "s_start_m": _nonneg("m"),
    "s_end_m": Key(_POS, unit="m", nullable=True),
    "n_jobs": Key(_COUNT, hint=" (worker processes)"),
    "overwrite": Key(bool),
    "speed_sampling": _sub("range_kmh", "per_seed"),
    "sensor_noise": Node({"std_ms2": _nonneg("m/s^2")}, nullable=True),
    "payload_variation": _sub("max_kg"),
    # null leaves the irregularity group's value (apps.simulate.campaign_irregularity)
    "irregularity": Node({k: _with(v, optional=True, nullable=True)
                          for k, v in IRREGULARITY_SYNTHESIS.items()},
                         hints=_N_HARMONICS_HINT, nullable=True),
})
"""The ``simulate`` group (``conf/simulate/*.yaml``; :mod:`damperml.apps.simulate`)."""

GROUPS: dict[str, Node | Entries] = {
    "simulate": SIMULATE,
    "coach_observer": _open(  # damperml.apps.detect
        "campaign", "sections", "hypotheses", "output_dir",
        "bank",  # instantiated: KalmanFilterBank's constructor rejects unknown keys
        mlflow=_sub("log", "run_name")),
    "observer": _open(  # damperml.diagnosis.rail_study.run_from_config
        "cases",  # free names of study cases (notebook 03)
        plant=_sub("coefficients", "initial_state"),
        gain=_sub("kind", "poles", "block_poles"),
        simulation=_sub("duration_s", "dt_s", "noise_std", "seed"),
        faults=_sub("shape", "pulse_width_s", "events"),
        detection=_sub("thresholds", "start_s", "window_s", "merge_gap_s")),
    "tracking": _open(  # damperml.tracking
        "uri", "artifact_location", "experiment_name", "run_name", "log_model",
        "registered_model_name", "registered_model_alias", "metrics_flush_every"),
    "scoring": _open(  # damperml.scoring.score
        "scenario_method", "by_speed",
        cost=_sub("underest", "overest", "scale_with_distance"),
        multi_section=_sub("method", "group_by")),
    "evaluate": _open("model_uri", "data", "subset", "output_dir", "log_to_mlflow"),
    "paths": _open("root_dir", "data_dir", "raw_dir", "features_dir", "figures_dir"),
    "track": _open("name", "length_m", "elements", "sections"),  # sim.track.TrackLayout
    "vehicle": VEHICLE,
    "recipe": _open(  # read through conf/model/*.yaml's interpolations
        "name", "hidden", "dropout", "standardise", "cost_weight", "localisation_weight",
        optimiser=_sub("target", "lr", "weight_decay")),
    "irregularity": IRREGULARITY,
    "features": FEATURES,
    "split": SPLIT,
    "analysis": ANALYSIS,
    "robustness": ROBUSTNESS,
}
"""The schema of every config group the apps check when they start
(:func:`damperml.config_keys.check_groups`). ``trainer`` (:class:`damperml.ml.models.FitSettings`)
and ``model`` (its ``_target_``'s constructor) are checked where they are instantiated;
``scenarios`` entries (:data:`SCENARIO`) by :func:`damperml.scenarios.scenarios_from_config`."""
