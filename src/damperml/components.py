"""The coach's suspension components, each addressable by one name.

Every spring and damper of the benchmark coach (:mod:`damperml.sim.vehicle` builds them) has a
name ``<stage>.<property>.<place>``:

* primary suspension, one element set per axlebox (corners ``1L`` ... ``4R`` of
  :data:`damperml.channels.WHEELS`): ``primary.k_vertical.1L``, ``primary.c_vertical.1L``
  (the damper the study degrades, Tab. 5), ``primary.k_lateral``, ``primary.c_lateral``,
  ``primary.k_longitudinal``, ``primary.c_longitudinal``;
* secondary suspension, one set per bogie side (``bogie1.left`` ... ``bogie2.right``):
  ``secondary.k_vertical``, ``secondary.c_vertical``, ``secondary.k_lateral``,
  ``secondary.k_longitudinal``;
* one per bogie (``bogie1``, ``bogie2``): ``secondary.c_lateral`` (the lateral damper at the
  bogie centre), ``secondary.k_yaw_bending``, ``secondary.k_anti_roll`` (the anti-roll bar),
  ``traction_rod.k``, ``traction_rod.c``.

A fault scales a component to a fraction of its nominal value. A bare corner name (``1L``)
stays what it is in the study: the primary vertical damper at that corner
(:func:`component_name`).
"""

from __future__ import annotations

import difflib
import re

from damperml.channels import WHEELS

__all__ = [
    "BOGIE_SIDES",
    "BOGIES",
    "COMPONENTS",
    "CORNERS",
    "PER_BOGIE",
    "PER_CORNER",
    "PER_SIDE",
    "PRIMARY_DAMPERS",
    "component_name",
    "corner_wheelset",
    "side_of_corner",
]

CORNERS: tuple[str, ...] = WHEELS
"""The eight axlebox corners ``1L`` ... ``4R`` (wheelset 1 leads, L/R in the direction of
travel): the places of the primary suspension."""

BOGIES: tuple[str, ...] = ("bogie1", "bogie2")
"""The leading (wheelsets 1, 2) and trailing (3, 4) bogie."""

BOGIE_SIDES: tuple[str, ...] = tuple(f"{b}.{s}" for b in BOGIES for s in ("left", "right"))
"""The four places of the per-side secondary elements."""

PER_CORNER: tuple[str, ...] = (
    "primary.k_longitudinal", "primary.c_longitudinal", "primary.k_lateral",
    "primary.c_lateral", "primary.k_vertical", "primary.c_vertical",
)
"""Component kinds with one element per corner."""

PER_SIDE: tuple[str, ...] = (
    "secondary.k_longitudinal", "secondary.k_lateral", "secondary.k_vertical",
    "secondary.c_vertical",
)
"""Component kinds with one element per bogie side."""

PER_BOGIE: tuple[str, ...] = (
    "secondary.c_lateral", "secondary.k_yaw_bending", "secondary.k_anti_roll",
    "traction_rod.k", "traction_rod.c",
)
"""Component kinds with one element per bogie."""

COMPONENTS: tuple[str, ...] = (
    tuple(f"{kind}.{c}" for kind in PER_CORNER for c in CORNERS)
    + tuple(f"{kind}.{s}" for kind in PER_SIDE for s in BOGIE_SIDES)
    + tuple(f"{kind}.{b}" for kind in PER_BOGIE for b in BOGIES)
)
"""Every addressable suspension component, in a fixed order (the order of a fault vector)."""

PRIMARY_DAMPERS: tuple[str, ...] = tuple(f"primary.c_vertical.{c}" for c in CORNERS)
"""The study's eight primary vertical dampers (Tab. 5), in :data:`CORNERS` order."""


def component_name(name: str, owner: str = "faults") -> str:
    """The canonical component name of ``name``.

    Parameters
    ----------
    name : str
        A name of :data:`COMPONENTS`, or a bare corner (``"1L"``), which names the primary
        vertical damper at that corner, as in Tab. 5 of the damper study.
    owner : str
        What the name belongs to, at the start of an error message.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        Not a component name; the message suggests the closest ones.

    Examples
    --------
    >>> component_name("1L")
    'primary.c_vertical.1L'
    >>> component_name("secondary.c_lateral.bogie2")
    'secondary.c_lateral.bogie2'
    """
    key = str(name)
    if key in CORNERS:
        return f"primary.c_vertical.{key}"
    if key in COMPONENTS:
        return key
    if re.fullmatch(r"\d[LR]", key):  # a corner that the coach does not have
        raise ValueError(f"{owner}: unknown damper {key!r}; expected one of {CORNERS}")
    close = difflib.get_close_matches(key, COMPONENTS, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else (
        f"; expected a corner {CORNERS} (the primary vertical damper) or "
        f"<stage>.<property>.<place>, e.g. primary.k_vertical.1L, "
        f"secondary.c_vertical.bogie1.left, secondary.c_lateral.bogie2")
    raise ValueError(f"{owner}: unknown suspension component {key!r}{hint}")


def corner_wheelset(corner: str) -> int:
    """The wheelset (1-4) of a corner ``1L`` ... ``4R``.

    Examples
    --------
    >>> corner_wheelset("3R")
    3
    """
    if corner not in CORNERS:
        raise ValueError(f"corner = {corner!r}; expected one of {CORNERS}")
    return CORNERS.index(corner) // 2 + 1


def side_of_corner(corner: str) -> str:
    """``"left"`` or ``"right"`` for a corner ``1L`` ... ``4R``."""
    if corner not in CORNERS:
        raise ValueError(f"corner = {corner!r}; expected one of {CORNERS}")
    return "left" if corner.endswith("L") else "right"
