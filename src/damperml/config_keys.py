"""Unknown keys in the config groups: the check every app runs before any work.

Hydra accepts ``+coach_observer.window=50`` or ``+simulate.sensor_nosie={std_ms2: 0.05}`` (its
own error hint even suggests the ``+``) and the code then silently ignores the key. Every app
therefore checks, before any work starts, the groups it reads
(:data:`damperml.apps.usage.APP_GROUPS`) against their schemas with :func:`check_groups`.

The schemas live in :mod:`damperml.schema` (one per group, :data:`damperml.schema.GROUPS`),
which also checks the values it declares constraints for; this module keeps the names the
apps and :mod:`damperml.diagnosis.rail_study` import. ``trainer`` and ``model`` are checked
where they are instantiated (:class:`damperml.ml.models.FitSettings`, the ``_target_``'s
constructor).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from typing import Any, Union

from damperml import schema as _schema

__all__ = ["GROUP_KEYS", "Schema", "check_groups", "check_keys"]

Schema = Union[_schema.Node, _schema.Entries,
               Mapping[str, Union["Schema", Collection[str], None]]]
"""A :class:`damperml.schema.Node` (or :class:`~damperml.schema.Entries`), or the older plain
form: key -> None (any value), key names of a mapping value, or a nested plain schema."""

GROUP_KEYS: dict[str, _schema.Node | _schema.Entries] = _schema.GROUPS
"""The schema of each config group (:data:`damperml.schema.GROUPS`; a :class:`Node` is a
mapping of its key names)."""


class _NotAMapping:
    """Any value but a mapping: the plain form never descended into a list, null or scalar."""

    def is_satisfied_by(self, value: Any) -> bool:
        return not isinstance(value, Mapping)

    def __str__(self) -> str:
        return "any value"


def _as_node(schema: Schema) -> _schema.Node | _schema.Entries:
    """The plain form as a :class:`damperml.schema.Node` (every key optional, as it was)."""
    if isinstance(schema, (_schema.Node, _schema.Entries)):
        return schema
    keys = {}
    for key, sub in schema.items():
        if sub is None:
            keys[key] = _schema.Key(optional=True)
        else:
            node = _as_node(sub if isinstance(sub, Mapping) else dict.fromkeys(sub))
            keys[key] = _schema.Key(node, _NotAMapping(), optional=True)
    return _schema.Node(keys)


def check_keys(node: Any, schema: Schema, path: str) -> None:
    """Raise ValueError naming the first unknown key of ``node`` (depth first), or a bad value.

    Parameters
    ----------
    node : mapping
        A config node (``DictConfig`` or dict); a value that is not a mapping (null, a
        list) is not checked.
    schema : Schema
        Its schema (:class:`damperml.schema.Node`, or the plain form of :data:`Schema`).
    path : str
        The node's dotted name in the root config, for the message (``coach_observer``).

    Raises
    ------
    damperml.schema.ConfigError
        A ValueError: ``"<path>: unknown key(s) [...]; known: [...]"``, or the message of
        the first value the schema refuses (:func:`damperml.schema.validate`).
    """
    if not isinstance(node, Mapping):  # DictConfig is a Mapping, ListConfig is not
        return
    _schema.validate(node, _as_node(schema), path)


def check_groups(cfg: Any, groups: Iterable[str],
                 schemas: Mapping[str, Schema] | None = None) -> None:
    """Check the named groups of a composed root config against their schemas.

    Parameters
    ----------
    cfg : mapping
        The composed root config.
    groups : iterable of str
        The groups the caller reads (e.g. :data:`damperml.apps.usage.APP_GROUPS`). A group
        that is absent from ``cfg``, or has no schema (its reader checks it), is skipped.
    schemas : mapping, optional
        Schemas that take precedence over :data:`GROUP_KEYS` (a caller's own).

    Raises
    ------
    damperml.schema.ConfigError
        A ValueError naming the first unknown or missing key, or bad value, with its path.
    """
    known = {**GROUP_KEYS, **(schemas or {})}
    for group in groups:
        if group in known and group in cfg and cfg[group] is not None:
            check_keys(cfg[group], known[group], group)
