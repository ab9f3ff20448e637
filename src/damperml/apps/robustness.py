"""``damperml-robustness``: how a trained diagnosis model holds up when one condition changes.

Accuracy against speed, payload, sensor noise, the shortest irregularity
wavelength, the track spectrum and a coach whose nominal parameters differ from the training
coach's by +-10 %. Each variant of ``conf/robustness/default.yaml`` is the held-out test
campaign (``robustness.base``) with its own overrides, simulated into a campaign of its own
(``robust-<hash of the overrides>``: identical variants share their runs, and a rerun skips the
runs that exist), scored by the model (as ``damperml-evaluate ... features.campaign=<campaign>``
does: the features the model was trained on, built from the campaign's runs) and, with
``robustness.detector``, by the Kalman-filter bank (as ``damperml-detect``) on the same runs.
Writes ``robustness.csv``, ``robustness.md`` and ``robustness.png`` to
``robustness.output_dir`` and logs them as one MLflow run (``damperml.kind=robustness``).

The variant's overrides reach only the simulation: the model scores with the features it was
trained on, and the bank keeps the nominal coach and track spectrum it was built for, so a
+-10 % coach or ``german_low`` is news to both, as a fleet's coaches and tracks would be.
Nothing here is used for a choice: the model is whatever ``robustness.model_uri`` names (the
champion chosen on validation), the variants use held-out seeds.

Examples
--------
::

    damperml-robustness robustness.select=[speed_kmh,coach]
    damperml-robustness robustness.model_uri=models:/damperml-diagnosis@challenger robustness.detector=false

Arguments are Hydra overrides: ``robustness.*`` keys set the study, every other override goes
to each variant's config (e.g. ``simulate.n_jobs=1``).
"""

from __future__ import annotations

import hashlib
import logging
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from damperml import io, tracking
from damperml.apps.interrupts import handle_interrupts
from damperml.apps.usage import print_usage_if_asked
from damperml.schema import ROBUSTNESS, validate

__all__ = ["RESULT_COLUMNS", "ROBUSTNESS_KEYS", "Variant", "main", "plan_variants",
           "plot_robustness", "run_robustness", "variant_campaign"]

log = logging.getLogger("damperml.robustness")

RESULT_COLUMNS: tuple[str, ...] = (
    "axis", "value", "method", "campaign", "n_runs", "passage_accuracy", "section_accuracy",
    "window_accuracy", "n_passages", "n_windows", "passage_n_underest", "passage_n_overest",
    "cell_accuracy", "underestimated_cells", "overestimated_cells",
)
"""Columns of ``robustness.csv``: one row per (axis, value, method)."""

METHODS = ("classifier", "kalman_bank")

ROBUSTNESS_KEYS = ROBUSTNESS
"""Schema of ``conf/robustness/*.yaml`` (:data:`damperml.schema.ROBUSTNESS`, a mapping of its
keys)."""


class Variant:
    """One condition of one axis: the campaign it is simulated into and its overrides.

    Parameters
    ----------
    axis : str
        The axis, e.g. ``speed_kmh``.
    value : Any
        Its label on that axis (a number or a name).
    overrides : sequence of str
        Hydra overrides added to the base campaign's.
    base : sequence of str
        The base campaign's overrides (``robustness.base``).
    """

    def __init__(self, axis: str, value: Any, overrides: Sequence[str], base: Sequence[str]):
        for o in overrides:
            if not isinstance(o, str) or "=" not in o:
                raise ValueError(f"robustness.axes.{axis}: override {o!r} of value {value!r} is "
                                 "not a Hydra override key=value")
        self.axis, self.value = str(axis), value
        self.overrides = [str(o) for o in (*base, *overrides)]
        self.campaign = variant_campaign(self.overrides)


def variant_campaign(overrides: Sequence[str]) -> str:
    """Campaign name of a variant: ``robust-`` and 10 hex digits of its sorted overrides.

    >>> variant_campaign(["b=1", "a=2"]) == variant_campaign(["a=2", "b=1"])
    True
    """
    digest = hashlib.sha256("\n".join(sorted(overrides)).encode()).hexdigest()
    return f"robust-{digest[:10]}"


def plan_variants(settings: Mapping[str, Any]) -> list[Variant]:
    """The variants of ``settings["axes"]``, in order (see conf/robustness/default.yaml).

    Raises
    ------
    ValueError
        An empty axes mapping, an axis without variants, a variant without ``value``, a
        ``select`` naming an axis that does not exist.
    """
    axes = settings.get("axes") or {}
    if not axes:
        raise ValueError("robustness.axes is empty: give at least one axis with variants")
    select = settings.get("select")
    if select is not None:
        unknown = sorted(set(select) - set(axes))
        if unknown or not select:
            raise ValueError(f"robustness.select = {list(select)!r}: unknown axis {unknown}; "
                             f"the axes are {list(axes)}")
        axes = {name: axes[name] for name in select}
    base = list(settings.get("base") or [])
    out = []
    for axis, variants in axes.items():
        if not variants:
            raise ValueError(f"robustness.axes.{axis} has no variants")
        for v in variants:
            if "value" not in v:
                raise ValueError(f"robustness.axes.{axis}: variant {dict(v)!r} has no `value`")
            out.append(Variant(axis, v["value"], list(v.get("overrides") or []), base))
    return out


def _row(variant: Variant, method: str, metrics: Mapping[str, Any], n_runs: int) -> dict:
    return {"axis": variant.axis, "value": variant.value, "method": method,
            "campaign": variant.campaign, "n_runs": n_runs,
            **{k: metrics.get(k) for k in RESULT_COLUMNS[5:]}}


def _score_variant(variant: Variant, settings: Mapping[str, Any], extra: Sequence[str],
                   out_dir: Path, cache: dict) -> list[dict]:
    """Simulate the variant's campaign (skipping existing runs), score it with both methods."""
    # imported here: the apps pull in torch, MLflow and numba, which --help does not need
    from damperml.apps.detect import detect
    from damperml.apps.evaluate import evaluate
    from damperml.apps.simulate import simulate_campaign

    if variant.campaign in cache:  # the shared reference condition
        return [{**row, "axis": variant.axis, "value": variant.value}
                for row in cache[variant.campaign]]
    exp = f"experiment={settings['experiment']}"
    campaign = f"simulate.campaign={variant.campaign}"
    sim_cfg = io.compose_config(exp, *variant.overrides, campaign, *extra)
    files = simulate_campaign(sim_cfg)
    where = out_dir / "variants" / variant.campaign
    # The scorers get none of the variant's overrides: the model carries its features, and
    # the bank keeps the nominal coach and spectrum it was built for (a +-10 % coach or
    # german_low must be news to both, as in a fleet).
    ecfg = io.compose_config(
        exp, campaign, *extra,
        f"evaluate.model_uri={settings['model_uri']}", f"features.campaign=[{variant.campaign}]",
        "evaluate.subset=all", "evaluate.data=campaign", "evaluate.log_to_mlflow=false",
        f"evaluate.output_dir={where / 'classifier'}")
    rows = [_row(variant, "classifier", evaluate(ecfg)["report"].headline_metrics(), len(files))]
    if settings.get("detector", True):
        sections = ",".join(str(int(s)) for s in settings.get("detector_sections") or [5])
        dcfg = io.compose_config(
            exp, campaign, *extra, f"coach_observer.campaign={variant.campaign}",
            f"coach_observer.sections=[{sections}]", "coach_observer.mlflow.log=false",
            f"coach_observer.output_dir={where / 'kalman_bank'}")
        rows.append(_row(variant, "kalman_bank", detect(dcfg)["report"].headline_metrics(),
                         len(files)))
    cache[variant.campaign] = rows
    return rows


def plot_robustness(table: pd.DataFrame, path: Path) -> Path:
    """One panel per axis: passage accuracy of each method, window accuracy of the classifier."""
    axes_names = list(dict.fromkeys(table["axis"]))
    fig, axs = plt.subplots(1, len(axes_names), figsize=(3.2 * len(axes_names), 3.2),
                            sharey=True, squeeze=False)
    for ax, name in zip(axs[0], axes_names, strict=True):
        part = table[table["axis"] == name]
        labels = [str(v) for v in dict.fromkeys(part["value"])]
        x = range(len(labels))
        for method, style in (("classifier", "o-"), ("kalman_bank", "s--")):
            sub = part[part["method"] == method]
            if len(sub):
                ax.plot(x, 100 * sub["passage_accuracy"].astype(float), style,
                        label=f"{method}: passages")
        clf = part[part["method"] == "classifier"]
        ax.plot(x, 100 * clf["window_accuracy"].astype(float), "o:", alpha=0.6,
                label="classifier: windows")
        ax.set_xticks(list(x), labels)
        ax.set_xlabel(name)
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
    axs[0][0].set_ylabel("Match [%]")
    axs[0][-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    io.atomic_savefig(fig, path, dpi=120)
    plt.close(fig)
    return path


def run_robustness(overrides: Sequence[str] = ()) -> pd.DataFrame:
    """Every variant simulated and scored; the table written and logged.

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides: ``robustness.*`` keys set the study, the rest go to each variant.

    Returns
    -------
    pandas.DataFrame
        One row per (axis, value, method), columns :data:`RESULT_COLUMNS`.
    """
    own = [o for o in overrides if o.lstrip("+~").startswith("robustness.")]
    extra = [o for o in overrides if o not in own]
    cfg = io.compose_config("+robustness=default", *own, *extra)
    validate(cfg.robustness, ROBUSTNESS, "robustness")
    settings = io.to_plain(cfg.robustness)
    if not settings.get("model_uri"):
        raise ValueError("robustness.model_uri is empty: name a logged model, e.g. "
                         "models:/damperml-diagnosis@champion")
    variants = plan_variants(settings)
    # resolved once: an alias moved while the study runs (a promotion) does not switch models
    resolved = tracking.resolve_model(str(settings["model_uri"]), tracking.tracking_uri(cfg))
    settings["model_uri"] = resolved.load_uri
    print(f"model {resolved.uri} -> {resolved.load_uri}", flush=True)
    out_dir = Path(settings["output_dir"]).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    cache: dict = {}
    t0 = time.perf_counter()
    for i, variant in enumerate(variants, 1):
        print(f"[{i}/{len(variants)}] {variant.axis} = {variant.value} ({variant.campaign})",
              flush=True)
        rows += _score_variant(variant, settings, extra, out_dir, cache)
    table = pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
    files = [io.atomic_write_text(out_dir / "robustness.csv", table.to_csv(index=False)),
             io.atomic_write_text(out_dir / "robustness.md",
                                  tracking.markdown_table(table.drop(columns=["campaign"]))),
             plot_robustness(table, out_dir / "robustness.png")]
    import mlflow

    with tracking.MLflowRun(cfg, run_name="robustness",
                            tags={"damperml.kind": "robustness", **resolved.tags()}) as run:
        for row in rows:  # e.g. robust_speed_kmh_80_classifier_passage_accuracy
            key = f"robust_{row['axis']}_{row['value']}_{row['method']}".replace(".", "p")
            run.log_metrics({f"{key}_passage_accuracy": row["passage_accuracy"],
                             f"{key}_window_accuracy": row["window_accuracy"]})
        for path in files:
            tracking.with_retry(lambda p=path: mlflow.log_artifact(str(p), "robustness"))
    print(f"{len(variants)} variants in {time.perf_counter() - t0:.0f} s; wrote "
          + ", ".join(str(p) for p in files))
    return table


def main() -> None:
    """Console entry point of ``damperml-robustness``."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = sys.argv[1:]
    if print_usage_if_asked("robustness", args):
        return
    with handle_interrupts("damperml-robustness"):
        table = run_robustness(args)
    print(table.drop(columns=["campaign"]).to_string(index=False))


if __name__ == "__main__":
    main()
