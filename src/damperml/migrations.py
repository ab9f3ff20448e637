"""How data written under an older identity scheme is recognised: the one home of that history.

A run file's ``input_hash`` is the hash of every input that defines the run
(:func:`damperml.runs.run_input_hash`), so that a campaign resumes where it stopped and refuses
a changed input. The hash schema (:data:`damperml.runs.HASH_SCHEMA`) says what those inputs
are:

* **schema 1** (files without ``hash_schema`` in their meta, written before the sensor layout
  became data): the vehicle's ``sensors`` node held four numbers (``axlebox_y_m``,
  ``frame_y_m``, ``frame_z_m``, ``carbody_z_m``) from which the code built the study's 36
  channels; ``integrator`` was left out for ``etd2`` (the runs simulated before etd3 existed);
  only the eight primary vertical dampers could be faulted.
* **schema 2**: ``vehicle.sensors`` is the sensor layout itself, ``integrator`` is always an
  input, and a fault on any suspension component is an input (``component_faults``, present
  only when a component other than the primary vertical dampers is degraded, so the study's
  scenarios keep one form).

A schema-1 file records no layout; it holds the study's 36 channels, read with
:func:`damperml.channels.study_layout`. Nothing is rewritten: a schema-1 file stays as it is (its bytes, its content hash and every
dataset built from it), and a campaign planned now recognises it as the same run when its
stored hash is the hash of :func:`inputs_v1` of the inputs planned now
(``damperml.apps.simulate``). New files are written under schema 2. CHANGELOG.md lists the
changes.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from damperml.channels import CHANNELS, DIRECTIONS, WHEELS, SensorLayout

__all__ = ["inputs_v1", "study_layout_v1"]


def study_layout_v1(axlebox_y_m: float, frame_y_m: float, frame_z_m: float,
                    carbody_z_m: float, axle_height_m: float) -> SensorLayout:
    """The 36-channel layout schema-1 code built from the four ``vehicle.sensors`` numbers.

    Axlebox ``w`` on wheelset ``i`` at ``(x_i, +-axlebox_y_m, axle_height_m)``; the bogie
    frame above it at ``(x_i, +-frame_y_m, frame_z_m)``; the carbody above bogie ``k``'s
    centre at ``(x_bogie_k, 0, carbody_z_m)``; vertical before lateral, in
    :data:`damperml.channels.CHANNELS` order.
    """
    spec: dict[str, dict[str, Any]] = {}
    for loc in ("axlebox", "frame"):
        for w in WHEELS:
            i, sy = int(w[0]), (1.0 if w[1] == "L" else -1.0)
            for d in DIRECTIONS:
                if loc == "axlebox":
                    entry = {"body": f"ws{i}", "point_m": [0.0, sy * axlebox_y_m, axle_height_m]}
                else:
                    entry = {"body": "bogie1" if i <= 2 else "bogie2", "x_from": f"ws{i}",
                             "point_m": [0.0, sy * frame_y_m, frame_z_m]}
                spec[f"{loc}_{w}_{d}"] = {**entry, "axis": d,
                                          "tags": {"kind": loc, "corner": w}}
    for k in ("1", "2"):
        for d in DIRECTIONS:
            spec[f"carbody_{k}_{d}"] = {"body": "carbody", "x_from": f"bogie{k}",
                                        "point_m": [0.0, 0.0, carbody_z_m], "axis": d,
                                        "tags": {"kind": "carbody", "bogie": k}}
    layout = SensorLayout.from_config(spec)
    assert layout.names == CHANNELS
    return layout


def _sensors_v1(vehicle: Mapping) -> dict[str, float] | None:
    """The schema-1 ``sensors`` node equivalent to ``vehicle``'s layout, or None if none is."""
    try:
        layout = SensorLayout.from_config(vehicle["sensors"])
        axle_z = float(vehicle["geometry"]["axle_height_m"])
        numbers = {
            "axlebox_y_m": layout[layout.index("axlebox_1L_z")].point_m[1],
            "frame_y_m": layout[layout.index("frame_1L_z")].point_m[1],
            "frame_z_m": layout[layout.index("frame_1L_z")].point_m[2],
            "carbody_z_m": layout[layout.index("carbody_1_z")].point_m[2],
        }
    except (KeyError, TypeError, ValueError):
        return None
    if study_layout_v1(**numbers, axle_height_m=axle_z) != layout:
        return None
    return numbers


def inputs_v1(inputs: Mapping[str, Any]) -> dict[str, Any] | None:
    """What schema 1 hashed for a run planned now, or None if schema 1 could not express it.

    Parameters
    ----------
    inputs : mapping
        The schema-2 inputs of one run (what ``damperml.apps.simulate.plan_runs`` hashes with
        :func:`damperml.runs.run_input_hash`).

    Returns
    -------
    dict or None
        The schema-1 inputs (hash them with :func:`damperml.runs.run_input_hash`); None when
        the run has an input schema 1 did not have: a sensor layout other than the study's,
        or a fault on a component other than the primary vertical dampers.
    """
    old = copy.deepcopy(dict(inputs))
    old.pop("hash_schema", None)
    if old.pop("component_faults", None):
        return None
    if old.get("integrator") == "etd2":
        old.pop("integrator")
    vehicle = old.get("vehicle")
    if isinstance(vehicle, Mapping) and "sensors" in vehicle:
        sensors = _sensors_v1(vehicle)
        if sensors is None:
            return None
        old["vehicle"] = {**vehicle, "sensors": sensors}
    return old
