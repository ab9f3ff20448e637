"""Damper fault scenarios (Tab. 5) and condition categories (Tab. 6) of the damper study.

A scenario scales any of the eight primary vertical dampers (``1L`` ... ``4R``, see
:data:`damperml.channels.WHEELS`) to a fraction of the nominal damping ``c_nom`` and carries the
condition category that Tab. 6 attributes to it. The study's eight scenarios live in
``conf/scenarios/study.yaml``; a user adds a scenario there (or in a new file of that group)
without code.

:class:`DamperFractions` is the one form of a fault vector: built (and validated) once where a
fault enters the package - a scenario, a call of the simulator or the coach model with a
mapping, a run file's meta - and trusted by everything downstream.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from damperml.channels import WHEELS
from damperml.schema import SCENARIO, validate

__all__ = [
    "CATEGORY_LABELS",
    "DAMPERS",
    "FRACTION_RANGE",
    "N_CATEGORIES",
    "SCENARIO_KEYS",
    "DamperFractions",
    "Scenario",
    "scenarios_from_config",
    "study_category",
]

DAMPERS: tuple[str, ...] = WHEELS
"""The eight primary vertical dampers, named after the wheel they sit at."""

CATEGORY_LABELS: dict[int, str] = {
    0: "Good condition",
    1: "Minor fault",
    2: "Average condition",
    3: "Poor condition",
    4: "Serious fault",
}
"""Condition categories of Tab. 6, 0 (good) to 4 (serious); higher means more severe."""

N_CATEGORIES: int = len(CATEGORY_LABELS)
"""Number of condition categories: the classes of every classifier and scorer."""

SCENARIO_KEYS: tuple[str, ...] = tuple(SCENARIO)
"""Keys of one scenario of the ``scenarios`` group (``conf/scenarios/study.yaml``;
:data:`damperml.schema.SCENARIO`)."""

FRACTION_RANGE: tuple[float, float] = (0.0, 1.5)
"""Allowed damping fraction of ``c_nom`` (a stiffened damper up to 150 % is allowed)."""


class DamperFractions(tuple):
    """Damping of the eight primary vertical dampers as fractions of ``c_nom`` [-].

    A tuple of eight floats in :data:`DAMPERS` order, each in :data:`FRACTION_RANGE`. Building
    one validates it; building one from a ``DamperFractions`` returns that object unchanged, so
    the layers that receive one (the simulator, the coach model) never check it again.

    Parameters
    ----------
    fractions : None, DamperFractions, mapping of str to float or sequence of 8 float
        None: all nominal (1.0). A mapping names only the degraded dampers (the others are
        nominal), e.g. ``{"1L": 0.1}``. A sequence gives all eight in :data:`DAMPERS` order.
    owner : str, optional
        What the fractions belong to, at the start of every error message (e.g.
        ``"scenario 'Sc4'"``).

    Raises
    ------
    ValueError
        Unknown damper name, not eight values, or a fraction that is not finite or lies
        outside :data:`FRACTION_RANGE`.

    Examples
    --------
    >>> DamperFractions({"1L": 0.1})
    DamperFractions(1L=0.1, 1R=1.0, 2L=1.0, 2R=1.0, 3L=1.0, 3R=1.0, 4L=1.0, 4R=1.0)
    >>> DamperFractions(None) == (1.0,) * 8
    True
    """

    __slots__ = ()

    def __new__(cls, fractions: Any = None, *, owner: str = "damper_fractions") -> Self:
        if isinstance(fractions, cls):
            return fractions
        if fractions is None:
            values = [1.0] * len(DAMPERS)
        elif isinstance(fractions, Mapping):
            values = [1.0] * len(DAMPERS)
            for damper, fraction in fractions.items():
                if damper not in DAMPERS:
                    raise ValueError(
                        f"{owner}: unknown damper {damper!r}; expected one of {DAMPERS}"
                    )
                values[DAMPERS.index(damper)] = fraction
        elif isinstance(fractions, str):  # "1L:abc": Hydra's reading of an unbraced mapping
            raise ValueError(
                f"{owner}: {fractions!r} is neither a mapping of damper to fraction of c_nom "
                f"nor {len(DAMPERS)} fractions; write e.g. {{1L: 0.1}}"
            )
        else:
            values = list(np.ravel(np.asarray(fractions, dtype=object)))
            if len(values) != len(DAMPERS):
                raise ValueError(
                    f"{owner}: {len(values)} damping fractions given; expected {len(DAMPERS)} "
                    f"({', '.join(DAMPERS)})"
                )
        lo, hi = FRACTION_RANGE
        checked = []
        for damper, fraction in zip(DAMPERS, values):
            try:
                value = float(fraction)
            except (TypeError, ValueError):
                raise ValueError(
                    f"{owner}: damping fraction of {damper} = {fraction!r} is not a number"
                ) from None
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(
                    f"{owner}: damping fraction of {damper} = {value!r} "
                    f"is outside [{lo}, {hi}] of c_nom"
                )
            checked.append(value)
        return super().__new__(cls, checked)

    def as_dict(self) -> dict[str, float]:
        """``{damper: fraction}`` for all eight dampers (the run meta's form)."""
        return dict(zip(DAMPERS, self))

    def __repr__(self) -> str:
        inner = ", ".join(f"{d}={f!r}" for d, f in zip(DAMPERS, self))
        return f"DamperFractions({inner})"


@dataclass(frozen=True)
class Scenario:
    """A damper fault scenario.

    Parameters
    ----------
    name : str
        Scenario name, e.g. ``"Sc4"``.
    faults : mapping of str to float
        Damping fraction of ``c_nom`` [-] for each degraded damper; dampers not named are
        nominal (1.0).
    category : int
        Condition category of Tab. 6 (0-4).
    description : str, optional
        Free text.

    Raises
    ------
    ValueError
        Unknown damper name, fraction outside [0, 1.5] or unknown category.
    """

    name: str
    faults: Mapping[str, float] = field(default_factory=dict)
    category: int = 0
    description: str = ""
    _fractions: DamperFractions = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.faults, Mapping):  # e.g. faults=1L:abc, a string to Hydra
            raise ValueError(
                f"scenario {self.name!r}: faults = {self.faults!r} is not a mapping of damper to "
                f"fraction of c_nom; write e.g. faults={{1L: 0.1}} (on the command line: "
                f"'scenarios.{self.name}.faults={{1L:0.1}}')"
            )
        fractions = DamperFractions(dict(self.faults), owner=f"scenario {self.name!r}")
        try:
            category = int(self.category)
        except (TypeError, ValueError):
            category = None
        if category not in CATEGORY_LABELS or (isinstance(self.category, float)
                                               and category != self.category):  # 2.5
            raise ValueError(
                f"scenario {self.name!r}: category = {self.category!r}; "
                f"expected one of {sorted(CATEGORY_LABELS)}"
            )
        object.__setattr__(self, "faults", {d: fractions[DAMPERS.index(d)] for d in self.faults})
        object.__setattr__(self, "category", int(self.category))
        object.__setattr__(self, "_fractions", fractions)

    def fractions(self) -> DamperFractions:
        """Damping fraction of ``c_nom`` for all eight dampers, in :data:`DAMPERS` order."""
        return self._fractions

    @property
    def label(self) -> str:
        """The condition label of Tab. 6 for this scenario's category."""
        return CATEGORY_LABELS[self.category]


def scenarios_from_config(cfg: Mapping[str, Mapping]) -> dict[str, Scenario]:
    """Build scenarios from a ``scenarios`` config group.

    Parameters
    ----------
    cfg : mapping
        ``{name: {faults: {damper: fraction}, category: int, description: str}}``.

    Returns
    -------
    dict of str to Scenario
        In the order of the config.

    Raises
    ------
    ValueError
        A scenario that is not a mapping, an unknown key (:data:`SCENARIO_KEYS`), faults that
        are not a mapping, a bad damper name, fraction or category (the message names the
        scenario, the key and the value).
    """
    out = {}
    for name, spec in cfg.items():
        if not isinstance(spec, Mapping):
            raise ValueError(f"scenario {str(name)!r} = {spec!r} is not a mapping with keys "
                             f"{list(SCENARIO_KEYS)}")
        validate(spec, SCENARIO, f"scenarios.{name}")
        spec = dict(spec)
        out[str(name)] = Scenario(
            name=str(name),
            faults=spec.get("faults") or {},
            category=spec.get("category", 0),
            description=str(spec.get("description", "")),
        )
    return out


def study_category(fractions: Any) -> int:
    """Condition category of a fault vector by the rule Tab. 6 of the damper study follows.

    Tab. 6 attributes categories to the eight scenarios of Tab. 5 only; read off them, the rule
    is: per wheelset, both dampers at <= 10 % ``c_nom`` -> 3 (Sc7), one <= 10 % -> 2 (Sc4), one
    <= 50 % -> 1 (Sc3, Sc6), else 0 (Sc1, Sc2, Sc5); the vehicle takes its worst wheelset, and
    4 (serious, Sc8) when two or more wheelsets are at 2 or worse. It reproduces Tab. 6 for
    Sc1-Sc8 exactly and gives the categories of ``conf/scenarios/fleet.yaml``. A stiffened
    damper (fraction > 1) counts as nominal.

    Parameters
    ----------
    fractions : DamperFractions, mapping or sequence of 8 floats
        Damping fractions of ``c_nom`` [-] (anything :class:`DamperFractions` accepts).

    Returns
    -------
    int
        The category, 0 (good) to 4 (serious).

    Examples
    --------
    >>> study_category({"1L": 0.1, "1R": 0.1})
    3
    >>> study_category({"1L": 0.1, "3R": 0.1})
    4
    """
    f = DamperFractions(fractions)
    per_wheelset = []
    for left, right in zip(f[0::2], f[1::2]):
        if left <= 0.1 and right <= 0.1:
            per_wheelset.append(3)
        elif min(left, right) <= 0.1:
            per_wheelset.append(2)
        elif min(left, right) <= 0.5:
            per_wheelset.append(1)
        else:
            per_wheelset.append(0)
    if sum(c >= 2 for c in per_wheelset) >= 2:
        return 4
    return max(per_wheelset)
