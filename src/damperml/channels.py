"""Acceleration channels: the sensor layout as data, and the study's 36 channels.

A vehicle's sensors are data (``vehicle.sensors`` of ``conf/vehicle/<name>.yaml``): each has a
name, the body it sits on, a point, an axis and tags (:class:`Sensor`), and a
:class:`SensorLayout` is their ordered set, built once by the coach model
(:class:`damperml.sim.vehicle.CoachModel`), recorded in every run file and read back from it.
Consumers select sensors by tag (``layout.select(kind="axlebox", corner="1L", axis="z")``),
never by parsing names.

The default layout (``conf/vehicle/manchester_coach.yaml``) is the study's (section 6.2 of
Melnik et al.): measured, as in the railway standard the study cites, vertically (``z``) and
laterally (``y``) at

* the 8 axleboxes (wheelset 1-4 counted from the front, ``L``/``R`` = left/right in the
  direction of travel),
* the 8 points of the bogie frames directly above the wheels,
* the 2 points of the carbody above the bogie centres (``1`` = leading bogie).

Names are ``<location>_<point>_<direction>``, e.g. ``axlebox_1L_z``, ``frame_3R_y``,
``carbody_1_z``, tagged ``kind`` (``axlebox``, ``frame``, ``carbody``) and ``corner`` (``1L``
...) or ``bogie`` (``1``, ``2``). :data:`CHANNELS` names them in their order, which every run
file of that layout, feature tensor and model input uses, so a column index means the same
signal everywhere.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from damperml.io import load_config_group
from damperml.schema import SENSORS, validate

__all__ = [
    "AXES",
    "WHEELS",
    "DIRECTIONS",
    "CARBODY_POINTS",
    "Sensor",
    "SensorLayout",
    "channel_difference",
    "channel_names",
    "study_layout",
    "CHANNELS",
    "N_CHANNELS",
]

WHEELS: tuple[str, ...] = ("1L", "1R", "2L", "2R", "3L", "3R", "4L", "4R")
"""Wheel positions, front to back; also the names of the eight primary vertical dampers."""

DIRECTIONS: tuple[str, ...] = ("z", "y")
"""Vertical first, then lateral."""

CARBODY_POINTS: tuple[str, ...] = ("1", "2")
"""Carbody points above the centres of the leading (1) and trailing (2) bogie."""


def channel_names() -> tuple[str, ...]:
    """Return the 36 channel names in their fixed order.

    Returns
    -------
    tuple of str
        16 axlebox channels, then 16 bogie-frame channels, then 4 carbody channels; within
        each location wheel by wheel (1L, 1R, 2L, ...), vertical before lateral.

    Examples
    --------
    >>> names = channel_names()
    >>> len(names), names[0], names[-1]
    (36, 'axlebox_1L_z', 'carbody_2_y')
    """
    names = [f"{loc}_{w}_{d}" for loc in ("axlebox", "frame") for w in WHEELS for d in DIRECTIONS]
    names += [f"carbody_{p}_{d}" for p in CARBODY_POINTS for d in DIRECTIONS]
    return tuple(names)


CHANNELS: tuple[str, ...] = channel_names()
N_CHANNELS: int = len(CHANNELS)


AXES: tuple[str, ...] = ("x", "y", "z")
"""Measuring axes of a sensor: longitudinal, lateral, vertical (track-following frame)."""

@dataclass(frozen=True)
class Sensor:
    """One accelerometer: where it sits and what it measures.

    Parameters
    ----------
    name : str
        The channel's name (the column of every run file and feature tensor).
    body : str
        The body it is fixed to (``carbody``, ``bogie1``, ``bogie2``, ``ws1`` ... ``ws4``;
        checked by the coach model, which knows its bodies).
    point_m : tuple of 3 float
        ``(dx, y, z)`` [m]: ``dx`` forward of the reference x of body ``x_from``, ``y`` left
        of the track centreline, ``z`` above the rail. Measuring x from a body keeps a sensor
        above its wheel when the wheelbase or the pivot spacing changes.
    axis : str
        ``x``, ``y`` or ``z`` (:data:`AXES`): the component of the specific force measured,
        in the body's track-following frame.
    x_from : str
        The body whose reference x ``dx`` is measured from (default: ``body``).
    tags : mapping of str to str
        What consumers select by: ``kind`` (``axlebox``, ``frame``, ``carbody``, ...),
        ``corner`` (``1L`` ...), ``bogie`` (``1``, ``2``), or anything a user adds.
    """

    name: str
    body: str
    point_m: tuple[float, float, float]
    axis: str
    x_from: str = ""
    tags: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # the values were checked at the boundary (SensorLayout.from_config): one form here
        object.__setattr__(self, "point_m", tuple(float(v) for v in self.point_m))
        object.__setattr__(self, "x_from", str(self.x_from or self.body))
        object.__setattr__(self, "tags", {str(k): str(v) for k, v in self.tags.items()})

    def matches(self, **criteria: str) -> bool:
        """True if every criterion holds: ``axis``/``body`` compare the attribute, any other
        key the tag of that name."""
        for key, value in criteria.items():
            have = getattr(self, key) if key in ("axis", "body") else self.tags.get(key)
            if have != str(value):
                return False
        return True

    def as_dict(self) -> dict[str, Any]:
        """The entry of ``vehicle.sensors`` (and of a run file's ``sensors`` meta)."""
        return {"body": self.body, "point_m": list(self.point_m), "axis": self.axis,
                "x_from": self.x_from, "tags": dict(self.tags)}


class SensorLayout(Sequence):
    """The ordered sensors of a vehicle: the columns of its acceleration arrays.

    Parameters
    ----------
    sensors : sequence of Sensor
        In channel order; names must be unique.

    Examples
    --------
    >>> layout = SensorLayout.from_config({
    ...     "axlebox_1L_z": {"body": "ws1", "point_m": [0, 1.0, 0.46], "axis": "z",
    ...                      "tags": {"kind": "axlebox", "corner": "1L"}},
    ...     "carbody_1_z": {"body": "carbody", "x_from": "bogie1", "point_m": [0, 0, 1.2],
    ...                     "axis": "z", "tags": {"kind": "carbody", "bogie": "1"}}})
    >>> layout.names
    ('axlebox_1L_z', 'carbody_1_z')
    >>> layout.one(kind="axlebox", corner="1L", axis="z")
    0
    """

    def __init__(self, sensors: Sequence[Sensor]) -> None:
        self._sensors = tuple(sensors)
        self.names: tuple[str, ...] = tuple(s.name for s in self._sensors)
        if not self._sensors:
            raise ValueError("vehicle.sensors is empty: a vehicle needs at least one sensor")
        seen: set[str] = set()
        for n in self.names:
            if n in seen:
                raise ValueError(f"vehicle.sensors: sensor {n!r} appears twice")
            seen.add(n)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Mapping], *, checked: bool = False) -> SensorLayout:
        """Build from ``vehicle.sensors``: ``{name: {body, point_m, axis, x_from, tags}}``.

        Raises
        ------
        ValueError
            (:class:`damperml.schema.ConfigError`) Not a mapping, an unknown or missing key or
            a bad value (:data:`damperml.schema.SENSOR`); the message names the sensor and
            the key.
        """
        if not checked:  # checked already: a vehicle node the coach validated whole
            validate(cfg, SENSORS, "vehicle.sensors")
        return cls([Sensor(str(name), spec["body"], spec["point_m"], spec["axis"],
                           spec.get("x_from") or "", spec.get("tags") or {})
                    for name, spec in cfg.items()])

    @classmethod
    def from_meta(cls, entries: Sequence[Mapping], *, checked: bool = False) -> SensorLayout:
        """Read back :meth:`to_meta` (a run file's ``sensors``; ``checked`` as
        :meth:`from_config`)."""
        return cls.from_config({e["name"]: {k: v for k, v in e.items() if k != "name"}
                                for e in entries}, checked=checked)

    def to_meta(self) -> list[dict[str, Any]]:
        """The layout as JSON-ready data: one ``{name, body, point_m, axis, x_from, tags}``
        per sensor, in channel order."""
        return [{"name": s.name, **s.as_dict()} for s in self._sensors]

    def __getitem__(self, i):
        return self._sensors[i]

    def __len__(self) -> int:
        return len(self._sensors)

    def __iter__(self) -> Iterator[Sensor]:
        return iter(self._sensors)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SensorLayout):
            return NotImplemented
        return self._sensors == other._sensors

    def __hash__(self) -> int:
        return hash(self.names)

    def __repr__(self) -> str:
        return f"SensorLayout({len(self)} sensors: {', '.join(self.names[:4])}{', ...' if len(self) > 4 else ''})"

    def index(self, name: str, *args: Any) -> int:  # noqa: D102 - Sequence.index, clearer error
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"sensor {name!r} is not in the layout ({len(self)} sensors: "
                             f"{', '.join(self.names)})") from None

    def select(self, **criteria: str) -> tuple[int, ...]:
        """Column indices of the sensors matching every criterion (:meth:`Sensor.matches`),
        in channel order."""
        return tuple(i for i, s in enumerate(self._sensors) if s.matches(**criteria))

    def one(self, **criteria: str) -> int:
        """The column index of the one sensor matching ``criteria``.

        Raises
        ------
        ValueError
            None or several match (the message names the criteria).
        """
        found = self.select(**criteria)
        if len(found) != 1:
            what = ", ".join(f"{k}={v}" for k, v in criteria.items())
            raise ValueError(f"sensor layout: {len(found)} sensors match {what} "
                             f"({[self.names[i] for i in found]}); expected exactly one")
        return found[0]


def channel_difference(channels: Sequence[str], expected: Sequence[str]) -> str:
    """How two channel lists differ, for a message: ``"differing names [...]"`` or
    ``"order differs"`` (empty when they are equal).

    Examples
    --------
    >>> channel_difference(["a", "b"], ["b", "a"]), channel_difference(["a", "c"], ["a"])
    ('order differs', "differing names ['c']")
    """
    if tuple(channels) == tuple(expected):
        return ""
    wrong = sorted(set(channels) ^ set(expected))
    return f"differing names {wrong}" if wrong else "order differs"


@functools.lru_cache(maxsize=1)
def study_layout() -> SensorLayout:
    """The study's 36-channel layout, as the default vehicle defines it.

    ``vehicle.sensors`` of ``conf/vehicle/manchester_coach.yaml``: the layout of a run file that
    records none (written before the layout was data) and of a bare 36-column array.

    Raises
    ------
    ValueError
        That layout is no longer the 36 channels of :data:`CHANNELS`.
    """
    layout = SensorLayout.from_config(load_config_group("vehicle", "manchester_coach")["sensors"])
    if layout.names != CHANNELS:
        raise ValueError("conf/vehicle/manchester_coach.yaml: its sensors are no longer the "
                         "study's 36 channels (damperml.channels.CHANNELS)")
    return layout
