"""Fault scenarios (Tab. 5) and condition categories (Tab. 6) of the damper study.

A scenario scales any suspension component (:data:`damperml.components.COMPONENTS`) to a
fraction of its nominal value and carries the condition category that Tab. 6 attributes to it;
a bare corner name (``1L`` ... ``4R``) is the primary vertical damper there, so the study's
scenarios read as in Tab. 5. The study's eight scenarios live in ``conf/scenarios/study.yaml``;
a user adds a scenario there (or in a new file of that group) without code, e.g. a weak
primary spring: ``Sp1: {category: 0, faults: {primary.k_vertical.1L: 0.7}}``.

:class:`ComponentFaults` is the one form of a fault vector, built (and validated) once where a
fault enters the package - a scenario, a call of the simulator or the coach model, a run
file's meta - and trusted by everything downstream. :class:`DamperFractions` is the study's
view of it: the eight primary vertical dampers alone, what the categories of Tab. 6 are about.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from damperml.channels import WHEELS
from damperml.components import COMPONENTS, PRIMARY_DAMPERS, component_name
from damperml.schema import SCENARIO, validate

__all__ = [
    "CATEGORY_LABELS",
    "ComponentFaults",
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
"""Allowed fraction of a component's nominal value (a stiffened damper up to 150 % is
allowed)."""


def _checked_fraction(value: Any, key: str, owner: str) -> float:
    """``value`` as a float in :data:`FRACTION_RANGE`; the error names ``owner`` and ``key``."""
    prop = component_name(key, owner).split(".")[1]  # k_vertical, c_lateral, k, c, ...
    kind = "damping" if prop.split("_")[0] == "c" else "stiffness"
    try:
        fraction = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {kind} fraction of {key} = {value!r} is not a number") from None
    lo, hi = FRACTION_RANGE
    if not (math.isfinite(fraction) and lo <= fraction <= hi):
        raise ValueError(f"{owner}: {kind} fraction of {key} = {fraction!r} is outside "
                         f"[{lo}, {hi}] of its nominal value")
    return fraction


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
        if isinstance(fractions, ComponentFaults):
            return fractions.damper_fractions
        if fractions is None:
            values = [1.0] * len(DAMPERS)
        elif isinstance(fractions, Mapping):
            values = [1.0] * len(DAMPERS)
            for damper, fraction in fractions.items():
                if damper in PRIMARY_DAMPERS:  # the canonical name of a corner's damper
                    damper = DAMPERS[PRIMARY_DAMPERS.index(damper)]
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


class ComponentFaults(Mapping):
    """Degraded suspension components as fractions of their nominal value [-].

    An immutable mapping ``{component: fraction}`` over the names of
    :data:`damperml.components.COMPONENTS`, in that order, holding only the components that
    differ from nominal (1.0). Building one validates it; building one from a
    ``ComponentFaults`` returns that object unchanged.

    Parameters
    ----------
    faults : None, ComponentFaults, DamperFractions, mapping or sequence of 8 float
        None: all nominal. A mapping names the degraded components by their name or, for the
        primary vertical dampers, by their corner (``{"1L": 0.1}``, as in Tab. 5); a
        :class:`DamperFractions` or a sequence of 8 fractions gives the eight primary vertical
        dampers in :data:`DAMPERS` order.
    owner : str, optional
        What the faults belong to, at the start of every error message.

    Raises
    ------
    ValueError
        Unknown component, a component named twice (``1L`` and ``primary.c_vertical.1L``),
        or a fraction that is not finite or lies outside :data:`FRACTION_RANGE`.

    Examples
    --------
    >>> f = ComponentFaults({"1L": 0.1, "primary.k_vertical.2R": 0.7})
    >>> dict(f)
    {'primary.k_vertical.2R': 0.7, 'primary.c_vertical.1L': 0.1}
    >>> f.damper_fractions[0], f.others
    (0.1, {'primary.k_vertical.2R': 0.7})
    """

    __slots__ = ("_faults", "_dampers")

    def __new__(cls, faults: Any = None, *, owner: str = "faults") -> Self:
        if isinstance(faults, cls):
            return faults
        named: dict[str, float] = {}
        if faults is None:
            pass
        elif isinstance(faults, Mapping):
            for key, value in faults.items():
                name = component_name(str(key), owner)
                if name in named:
                    raise ValueError(f"{owner}: {name} is named twice (as {key!r} and before)")
                named[name] = _checked_fraction(value, str(key), owner)
        elif isinstance(faults, str):  # "1L:abc": Hydra's reading of an unbraced mapping
            raise ValueError(f"{owner}: {faults!r} is not a mapping of suspension component to "
                             f"fraction of nominal; write e.g. {{1L: 0.1}}")
        else:
            dampers = DamperFractions(faults, owner=owner)
            named = dict(zip(PRIMARY_DAMPERS, dampers))
        self = super().__new__(cls)
        object.__setattr__(self, "_faults", {c: named[c] for c in COMPONENTS
                                             if c in named and named[c] != 1.0})
        # built once: the layers downstream receive this very object and never check it again
        object.__setattr__(self, "_dampers", DamperFractions(
            [self._faults.get(d, 1.0) for d in PRIMARY_DAMPERS]))
        return self

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("ComponentFaults is immutable")

    def __reduce__(self):  # crosses worker processes
        return (ComponentFaults, (dict(self._faults),))

    def __getitem__(self, name: str) -> float:
        return self._faults[name]

    def __iter__(self):
        return iter(self._faults)

    def __len__(self) -> int:
        return len(self._faults)

    def __hash__(self) -> int:
        return hash(tuple(self._faults.items()))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, ComponentFaults):
            return self._faults == other._faults
        return NotImplemented

    def fraction(self, name: str) -> float:
        """The fraction of nominal of component ``name`` (1.0 when it is not degraded)."""
        return self._faults.get(name, 1.0)

    @property
    def damper_fractions(self) -> DamperFractions:
        """The study's view: the eight primary vertical dampers (:class:`DamperFractions`)."""
        return self._dampers

    @property
    def others(self) -> dict[str, float]:
        """The degraded components other than the primary vertical dampers."""
        return {c: f for c, f in self._faults.items() if c not in PRIMARY_DAMPERS}

    def __repr__(self) -> str:
        return f"ComponentFaults({self._faults!r})"


@dataclass(frozen=True)
class Scenario:
    """A fault scenario.

    Parameters
    ----------
    name : str
        Scenario name, e.g. ``"Sc4"``.
    faults : mapping of str to float
        Fraction of nominal [-] for each degraded suspension component, named as in
        :data:`damperml.components.COMPONENTS` or, for a primary vertical damper, by its
        corner (``1L``: Tab. 5's form); components not named are nominal (1.0).
    category : int
        Condition category of Tab. 6 (0-4).
    description : str, optional
        Free text.

    Raises
    ------
    ValueError
        Unknown component, fraction outside [0, 1.5] or unknown category.
    """

    name: str
    faults: Mapping[str, float] = field(default_factory=dict)
    category: int = 0
    description: str = ""
    _faults: ComponentFaults = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.faults, Mapping):  # e.g. faults=1L:abc, a string to Hydra
            raise ValueError(
                f"scenario {self.name!r}: faults = {self.faults!r} is not a mapping of damper to "
                f"fraction of c_nom; write e.g. faults={{1L: 0.1}} (on the command line: "
                f"'scenarios.{self.name}.faults={{1L:0.1}}')"
            )
        faults = ComponentFaults(dict(self.faults), owner=f"scenario {self.name!r}")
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
        object.__setattr__(self, "faults", {k: faults.fraction(component_name(k))
                                            for k in self.faults})
        object.__setattr__(self, "category", int(self.category))
        object.__setattr__(self, "_faults", faults)

    def fractions(self) -> DamperFractions:
        """Damping fraction of ``c_nom`` for all eight dampers, in :data:`DAMPERS` order."""
        return self._faults.damper_fractions

    def component_faults(self) -> ComponentFaults:
        """Every degraded component of the scenario (:class:`ComponentFaults`)."""
        return self._faults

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
