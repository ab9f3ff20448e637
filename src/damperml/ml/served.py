"""What a logged damperml classifier serves: one contract for every model family.

``mlflow.pyfunc.load_model(uri).predict(x)`` on any model that ``damperml-train`` logs
(:meth:`damperml.ml.models.TorchClassifier.log_model`,
:meth:`damperml.ml.models.SklearnClassifier.log_model`):

* input: ``x`` of shape ``(N, bins, channels)`` (91 x 36 for the study's PSDs, section 7.1),
  float64, numpy's and JSON's default, cast to float32 (the training precision) inside; the
  signature says ``TensorSpec(float64, (-1, bins, channels))`` and MLflow refuses any other
  shape or dtype before the model runs (it casts no tensor: pass float32 samples as
  ``x.astype(np.float64)``, which is lossless);
* output: a ``pandas.DataFrame`` of the class probabilities, columns :data:`COLUMNS`
  (``p_0`` .. ``p_4``: category k of Tab. 6, labels in the model's metadata
  ``category_labels``), one row per sample, rows summing to 1 (a scikit-learn estimator
  without ``predict_proba``, e.g. a linear SVM, gets the softmax of its decision function: a
  score, not a calibrated probability); a torch model trained with a localisation output
  (``recipe.localisation_weight`` > 0) adds :data:`LOCATION_COLUMNS` (``loc_1L`` ..
  ``loc_4R``: probability that the damper is below c_nom).

This file is logged with each model as its code (MLflow "models from code"); the fitted
model itself is the artifact :data:`NATIVE_ARTIFACT`, saved with its own MLflow flavour (a
``torch.export`` program, ``.pt2``, or a skops-saved scikit-learn pipeline). The file imports
only numpy, pandas and mlflow (torch or scikit-learn through mlflow's loaders), never
damperml: a served model needs no damperml package, which its requirements therefore do not
list (an unpinned name there would be a dependency-confusion risk under
``mlflow models serve``).
"""

from __future__ import annotations

from typing import Any

import mlflow
import numpy as np
import pandas as pd
from mlflow.pyfunc import PythonModel

__all__ = ["COLUMNS", "CONTRACT", "LOCATION_COLUMNS", "NATIVE_ARTIFACT", "ServedClassifier",
           "output_columns", "proba_from_estimator"]

N_CLASSES = 5
"""Condition categories (Tab. 6); equals ``damperml.scenarios.N_CATEGORIES`` (tested), kept
here so that this file imports no damperml."""

COLUMNS: tuple[str, ...] = tuple(f"p_{k}" for k in range(N_CLASSES))
"""Output columns: probability of category k."""

LOCATION_COLUMNS: tuple[str, ...] = tuple(f"loc_{d}" for d in
                                          ("1L", "1R", "2L", "2R", "3L", "3R", "4L", "4R"))
"""Output columns of a model with a localisation output, after :data:`COLUMNS`: probability
that damper d is degraded (``damperml.scenarios.DAMPERS`` order, tested)."""


def output_columns(width: int) -> list[str]:
    """The output columns of a model whose native output has ``width`` columns (5 or 13)."""
    if width == N_CLASSES:
        return list(COLUMNS)
    if width == N_CLASSES + len(LOCATION_COLUMNS):
        return [*COLUMNS, *LOCATION_COLUMNS]
    raise ValueError(f"model output has {width} columns; expected {N_CLASSES} (categories) or "
                     f"{N_CLASSES + len(LOCATION_COLUMNS)} (categories and dampers)")

CONTRACT = "damperml-classifier-v1"
"""Value of the model metadata key ``damperml.contract`` of a model that serves this contract."""

NATIVE_ARTIFACT = "native"
"""Artifact key (and directory name) of the fitted model in its own MLflow flavour."""

_BATCH = 4096
"""Samples per forward pass of a torch model."""


def proba_from_estimator(estimator: Any, x_flat: np.ndarray) -> np.ndarray:
    """Probabilities ``(N, 5)`` from a fitted scikit-learn estimator or pipeline.

    Columns follow ``estimator.classes_`` mapped onto the five categories (a category absent
    from training gets 0). Estimators without ``predict_proba`` (linear SVM) get the softmax
    of their decision function: a score, not a calibrated probability.
    """
    classes = np.asarray(estimator.classes_, dtype=np.int64)
    if hasattr(estimator, "predict_proba"):
        p = np.asarray(estimator.predict_proba(x_flat), dtype=np.float64)
    else:
        d = np.asarray(estimator.decision_function(x_flat), dtype=np.float64)
        if d.ndim == 1:  # binary problem: one score for classes_[1]
            d = np.stack([-d, d], axis=1) / 2.0
        d = d - d.max(axis=1, keepdims=True)
        p = np.exp(d) / np.exp(d).sum(axis=1, keepdims=True)
    out = np.zeros((len(x_flat), N_CLASSES))
    out[:, classes] = p
    return out


class ServedClassifier(PythonModel):
    """The pyfunc model of every damperml classifier (the contract of the module docstring).

    ``context.model_config`` holds ``flavor`` (``pytorch`` or ``sklearn``: how
    :data:`NATIVE_ARTIFACT` loads), ``bins`` and ``channels`` (the sample shape).
    """

    def load_context(self, context: Any) -> None:
        """Load the native model from the artifact :data:`NATIVE_ARTIFACT`."""
        cfg = dict(context.model_config or {})
        self.flavor = str(cfg.get("flavor"))
        self.shape = (int(cfg["bins"]), int(cfg["channels"]))
        path = context.artifacts[NATIVE_ARTIFACT]
        if self.flavor == "pytorch":
            import mlflow.pytorch
            import torch

            model = mlflow.pytorch.load_model(path, map_location="cpu")
            if hasattr(model, "module") and not isinstance(model, torch.nn.Module):
                model = model.module()  # a torch.export program (.pt2), exported in eval mode
            self.native = model
        elif self.flavor == "sklearn":
            import mlflow.sklearn

            self.native = mlflow.sklearn.load_model(path)
        else:
            raise ValueError(f"model_config flavor = {self.flavor!r}; expected pytorch or sklearn")

    def predict_proba(self, x: Any) -> np.ndarray:
        """Class probabilities ``(N, 5)`` of samples ``(N, bins, channels)`` (float64), then
        the eight damper probabilities for a model that localises (``(N, 13)``)."""
        x = np.asarray(x)
        if x.ndim != 3 or tuple(x.shape[1:]) != self.shape:
            raise ValueError(f"input of shape {x.shape}; expected (N, {self.shape[0]}, "
                             f"{self.shape[1]}) (samples, bins, channels)")
        x = np.ascontiguousarray(x, dtype=np.float32)
        if self.flavor == "sklearn":
            return proba_from_estimator(self.native, x.reshape(len(x), -1))
        import torch

        with torch.no_grad():
            out = [self.native(torch.as_tensor(x[i:i + _BATCH])).double().numpy()
                   for i in range(0, len(x), _BATCH)]
        return np.concatenate(out) if out else np.zeros((0, N_CLASSES))

    def predict(self, context, model_input, params=None):  # noqa: ANN001 - no type hints: MLflow
        """The probabilities as a DataFrame with columns :data:`COLUMNS` (and
        :data:`LOCATION_COLUMNS` for a model that localises)."""  # would infer a schema
        out = self.predict_proba(model_input)
        return pd.DataFrame(out, columns=output_columns(out.shape[1]))


mlflow.models.set_model(ServedClassifier())  # models from code: the object MLflow loads
