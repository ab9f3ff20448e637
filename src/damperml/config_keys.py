"""Unknown keys in the config groups: one check for every group the code reads (issue 10, 5).

Hydra accepts ``+coach_observer.window=50`` or ``+simulate.sensor_nosie={std_ms2: 0.05}`` (its
own error hint even suggests the ``+``) and the code then silently ignores the key. Every app
therefore checks, before any work starts, the groups it reads against their schemas:
:data:`GROUP_KEYS` here for the groups whose keys no other module lists, the owner's list for
the others (passed to :func:`check_groups`: ``irregularity`` from
:data:`damperml.sim.irregularity.IRREGULARITY_KEYS`). Groups with a check of their own where
they are read are not listed again: ``features`` (:class:`damperml.ml.features.FeatureConfig`),
``trainer`` (:class:`damperml.ml.models.FitSettings`), ``model`` (its ``_target_``'s
constructor), ``split`` (:data:`damperml.ml.datasets.SPLIT_KEYS`), ``analysis``
(:data:`damperml.analysis.STUDY_SETTINGS`) and ``scenarios`` (free names, checked by
:func:`damperml.scenarios.scenarios_from_config`).

A schema maps each known key to ``None`` (any value), to a collection of the key names a
mapping value may hold, or to a nested schema. The schemas cover the keys of every file in
``conf/`` (``tests/test_config_keys.py`` composes them all).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from typing import Any, Union

__all__ = ["GROUP_KEYS", "Schema", "check_groups", "check_keys"]

Schema = Mapping[str, Union["Schema", Collection[str], None]]
"""Known keys of a config node: key -> None (any value), key names of a mapping value, or a
nested schema."""

GROUP_KEYS: dict[str, Schema] = {
    "simulate": {  # conf/simulate/*.yaml, damperml.apps.simulate
        "campaign": None, "scenarios": None, "speeds_kmh": None,
        "speed_sampling": ("range_kmh", "per_seed"), "seeds": None, "fs_hz": None,
        "substeps": None, "integrator": None, "s_start_m": None, "s_end_m": None,
        "sensor_noise": ("std_ms2",),
        "payload_kg": None, "payload_variation": ("max_kg",), "n_jobs": None,
        "overwrite": None, "contact_outputs": None,
        "irregularity": None,  # its keys are checked by apps.simulate.campaign_irregularity
    },
    "coach_observer": {  # conf/coach_observer/*.yaml, damperml.apps.detect
        "campaign": None, "sections": None, "hypotheses": None,
        "mlflow": ("log", "run_name"), "output_dir": None,
        "bank": None,  # instantiated: KalmanFilterBank's constructor rejects unknown keys
    },
    "observer": {  # conf/observer/default.yaml, damperml.diagnosis.rail_study.run_from_config
        "plant": ("coefficients", "initial_state"),
        "gain": ("kind", "poles", "block_poles"),
        "simulation": ("duration_s", "dt_s", "noise_std", "seed"),
        "faults": ("shape", "pulse_width_s", "events"),
        "detection": ("thresholds", "start_s", "window_s", "merge_gap_s"),
        "cases": None,  # free names of study cases (notebook 03)
    },
    "tracking": {  # conf/tracking/default.yaml, damperml.tracking
        "uri": None, "artifact_location": None, "experiment_name": None, "run_name": None,
        "log_model": None, "registered_model_name": None, "registered_model_alias": None,
        "metrics_flush_every": None,
    },
    "scoring": {  # conf/scoring/default.yaml, damperml.scoring.score
        "cost": ("underest", "overest", "scale_with_distance"),
        "scenario_method": None, "by_speed": None,
        "multi_section": ("method", "group_by"),
    },
    "evaluate": {  # conf/evaluate/default.yaml, damperml.apps.evaluate
        "model_uri": None, "data": None, "subset": None, "output_dir": None,
        "log_to_mlflow": None,
    },
    "paths": {  # conf/paths/default.yaml
        "root_dir": None, "data_dir": None, "raw_dir": None, "features_dir": None,
        "figures_dir": None,
    },
    "track": {  # conf/track/*.yaml, damperml.sim.track.TrackLayout.from_config
        "name": None, "length_m": None, "elements": None, "sections": None,
    },
    "vehicle": {  # conf/vehicle/*.yaml (top-level keys), damperml.sim.vehicle.CoachModel
        "name": None, "geometry": None, "mass": None, "inertia": None, "primary": None,
        "secondary": None, "traction_rod": None, "bump_stop": None, "contact": None,
        "gravity_m_s2": None, "sensors": None,
    },
    "recipe": {  # conf/recipe/*.yaml, read through conf/model/*.yaml's interpolations
        "name": None, "hidden": None, "dropout": None, "standardise": None,
        "optimiser": ("target", "lr", "weight_decay"), "cost_weight": None,
        "localisation_weight": None,
        "localisation_weight": None,
    },
}
"""Schemas of the config groups whose keys no other module lists (see the module docstring)."""


def check_keys(node: Any, schema: Schema, path: str) -> None:
    """Raise ValueError naming the first unknown key of ``node`` (depth first) and the known ones.

    Parameters
    ----------
    node : mapping
        A config node (``DictConfig`` or dict); a value that is not a mapping (null, a
        list, an interpolation's result) is not descended into.
    schema : Schema
        Its known keys (:data:`Schema`).
    path : str
        The node's dotted name in the root config, for the message (``coach_observer``).

    Raises
    ------
    ValueError
        ``"<path>: unknown key(s) [...]; known: [...]"``.
    """
    if not isinstance(node, Mapping):  # DictConfig is a Mapping, ListConfig is not
        return
    keys = [str(k) for k in node]
    unknown = sorted(set(keys) - set(schema))
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; known: {list(schema)}")
    for key, sub in schema.items():
        if sub is None or key not in keys:
            continue
        check_keys(node[key], sub if isinstance(sub, Mapping) else dict.fromkeys(sub),
                   f"{path}.{key}")


def check_groups(cfg: Any, groups: Iterable[str],
                 schemas: Mapping[str, Schema] | None = None) -> None:
    """Check the named groups of a composed root config for unknown keys.

    Parameters
    ----------
    cfg : mapping
        The composed root config.
    groups : iterable of str
        The groups the caller reads (e.g. :data:`damperml.apps.usage.APP_GROUPS`). A group
        that is absent from ``cfg``, or has no schema (its reader checks it), is skipped.
    schemas : mapping, optional
        Schemas of groups whose owner lists their keys; they take precedence over
        :data:`GROUP_KEYS`.

    Raises
    ------
    ValueError
        Naming the first unknown key and the known keys of its node (:func:`check_keys`).
    """
    known = {**GROUP_KEYS, **(schemas or {})}
    for group in groups:
        if group in known and group in cfg and cfg[group] is not None:
            check_keys(cfg[group], known[group], group)
