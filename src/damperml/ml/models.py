"""Condition classifiers behind one interface (section 7.1 of the damper study).

The study's networks (section 7.1, formula 16) are multilayer perceptrons on the flattened
91 x 36 = 3276 PSD inputs with 1, 2 or 3 hidden layers of 1638, 410 and 68 ReLU units (formula
17), a softmax output over the five condition categories of Tab. 6 (formula 18), cross-entropy
loss and stochastic gradient descent (formula 19): ``model=mlp1|mlp2|mlp3``, trained by
``experiment=paper``. Beyond the study: the same depths trained so that they learn
(``model=mlp1_adamw|mlp2_adamw|mlp3_adamw``: inputs standardised with training-set statistics
inside the network, AdamW with weight decay, dropout, early stopping on validation with
``trainer=diagnosis``, and an optional cost-sensitive loss, :class:`CostSensitiveLoss`, in
which an underestimate costs more than an overestimate), a 1-D CNN over frequency with the
feature columns as input channels (the study's proposed future work) and scikit-learn
baselines.

Every classifier follows the :class:`Classifier` protocol, so an experiment swaps them by
config alone (``model=mlp1|mlp2|mlp3|cnn1d|svm_linear|knn1|logreg|random_forest``): each
``conf/model/*.yaml`` names its class with ``_target_`` and is built by
:func:`build_classifier` (``hydra.utils.instantiate`` plus the sample shape of the data, which
no model config repeats); this module holds no registry of model names.

All models take samples shaped like a :class:`damperml.ml.datasets.FeatureDataset` (``X`` of shape
``(N, n_bins, n_columns)``, float32: the 91 x 36 PSD, the 20 x 42 transmissibility...) and
return probabilities of shape ``(N, 5)``.

Longer than 1000 lines: one concept, the classifiers behind one interface. The torch networks,
the trainer, the scikit-learn wrapper and the loaded (served) model share the fit settings, the
input standardisation and the contract of :mod:`damperml.ml.served`; each family is a class of
its own.
"""

from __future__ import annotations

import copy
import math
import random
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from hydra.utils import instantiate
from torch import nn
from tqdm import tqdm

from damperml.scenarios import DAMPERS, N_CATEGORIES
from damperml.scoring import location_truth

__all__ = [
    "CNN1D",
    "LOSS_BLOWUP_FACTOR",
    "MLP",
    "STUDY_HIDDEN",
    "STUDY_INPUT_SHAPE",
    "Classifier",
    "CostSensitiveLoss",
    "EpochCallback",
    "FitSettings",
    "LoadedModel",
    "ProbabilityModel",
    "SklearnClassifier",
    "TensorNet",
    "TorchClassifier",
    "TrainingDivergedError",
    "build_classifier",
    "log_served_model",
    "proba_from_estimator",
    "resolve_device",
    "seed_everything",
    "served_signature",
]

STUDY_INPUT_SHAPE: tuple[int, int] = (91, 36)
"""Bins x channels of one PSD matrix (section 7.1)."""
STUDY_HIDDEN: tuple[int, int, int] = (1638, 410, 68)
"""Hidden layer sizes of formula (16): 3276 / 2, 3276 / 8, 3276 / 48 (rounded)."""

EpochCallback = Callable[[int, Mapping[str, float]], None]


LOSS_BLOWUP_FACTOR = 1e6
"""An epoch's training loss above this many times the first epoch's is a divergence, like NaN."""


class TrainingDivergedError(RuntimeError):
    """The training loss became NaN or infinite."""


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (CPU and CUDA) so a run is repeatable on CPU.

    Parameters
    ----------
    seed : int
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"seed = {seed!r} must be an int")  # noqa: TRY004 - a config value
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    torch.manual_seed(int(seed))
    torch.cuda.manual_seed_all(int(seed))
    torch.backends.cudnn.deterministic = True
    torch.backends.cudnn.benchmark = False


def resolve_device(device: str = "auto") -> torch.device:
    """``"auto"`` -> CUDA when present, else CPU; any other value is passed to torch.

    Raises
    ------
    ValueError
        A CUDA device asked for where none is present, or an unknown device string.
    """
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"trainer.device = {device!r} is not a torch device: {exc}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"trainer.device = {device!r} but CUDA is not available")
    return dev


@dataclass(frozen=True)
class FitSettings:
    """How to train (the ``trainer`` config group).

    Parameters
    ----------
    epochs : int
        Maximum number of passes over the training set (the study: 1000).
    batch_size : int
        Samples per gradient step (Keras' default 32 for the study).
    early_stopping_patience : int or None
        Stop after this many epochs without improvement of ``monitor``; None trains all epochs.
    monitor : {"val_loss", "val_accuracy"}
        Validation quantity for early stopping and for picking the best epoch.
    min_delta : float
        Smallest change of ``monitor`` that counts as an improvement.
    restore_best : bool
        Return the weights of the best validation epoch instead of the last.
    seed : int
        Seed of weight initialisation and batch order.
    device : str
        ``"auto"`` (CUDA when present, else CPU), ``"cpu"``, ``"cuda"``, ``"cuda:1"``...
    progress : bool
        Show a progress bar (epoch, losses, ETA) on a terminal; never when stderr is not a
        TTY (logs, CI, DVC).
    """

    epochs: int = 1000
    batch_size: int = 32
    early_stopping_patience: int | None = None
    monitor: str = "val_loss"
    min_delta: float = 0.0
    restore_best: bool = False
    seed: int = 0
    device: str = "auto"
    progress: bool = True

    def __post_init__(self) -> None:
        if int(self.epochs) < 1:
            raise ValueError(f"trainer.epochs = {self.epochs!r} must be >= 1")
        if int(self.batch_size) < 1:
            raise ValueError(f"trainer.batch_size = {self.batch_size!r} must be >= 1")
        if self.early_stopping_patience is not None and int(self.early_stopping_patience) < 1:
            raise ValueError(
                f"trainer.early_stopping_patience = {self.early_stopping_patience!r} "
                "must be >= 1 or null"
            )
        if self.monitor not in ("val_loss", "val_accuracy"):
            raise ValueError(
                f"trainer.monitor = {self.monitor!r}; expected 'val_loss' or 'val_accuracy'"
            )

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], seed: int | None = None) -> FitSettings:
        """Build from the ``trainer`` group; unknown keys raise ValueError naming them."""
        cfg = dict(cfg)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise ValueError(f"trainer config has unknown key(s) {unknown}; known: {sorted(known)}")
        if seed is not None:
            cfg["seed"] = int(seed)
        return cls(**cfg)


@runtime_checkable
class Classifier(Protocol):
    """What every condition classifier offers.

    Attributes
    ----------
    name : str
        Short model name (``mlp1``, ``cnn1d``, ``svm_linear``...).
    history : list of dict
        One entry per epoch (torch) or per hyper-parameter candidate (scikit-learn) with
        ``train_loss``, ``train_accuracy``, ``val_loss``, ``val_accuracy``.
    input_shape : (int, int)
        Bins x channels of the samples the model takes.
    """

    name: str
    history: list[dict[str, float]]
    input_shape: tuple[int, int]

    def check_input(self, ds) -> None:
        """Raise ValueError naming both shapes if ``ds`` samples do not fit the model."""

    def fit(self, train, val=None, *, settings: FitSettings, on_epoch: EpochCallback | None = None):
        """Train on ``train``, using ``val`` for early stopping / selection; returns self."""

    def predict_proba(self, ds) -> np.ndarray:
        """Category probabilities, shape (N, 5)."""

    def predict(self, ds) -> np.ndarray:
        """Most probable category, shape (N,), int64."""

    def log_model(self, name: str, registered_model_name: str | None, input_example: np.ndarray):
        """Log to the active MLflow run (with signature and input example) and register."""


def _labels(ds) -> np.ndarray:
    y = np.array(ds.table["category"].to_numpy(), dtype=np.int64)  # a writable copy
    bad = (y < 0) | (y >= N_CATEGORIES)
    if bad.any():
        raise ValueError(f"dataset holds categories outside 0..{N_CATEGORIES - 1}: {set(y[bad])}")
    return y


def _sample_shape_error(name: str, expected: Sequence[int], ds) -> ValueError:
    got = tuple(np.asarray(ds.X).shape)
    version = getattr(ds, "version", "?")
    return ValueError(
        f"model {name!r} expects samples of shape {tuple(expected)} (bins x channels) but "
        f"dataset version {version!r} has X of shape {got}"
    )


# --------------------------------------------------------------------------- torch networks


class TensorNet(nn.Module):
    """Base of the torch networks: input ``(N, n_bins, n_channels)``, output logits ``(N, 5)``.

    Holds an optional per-input standardisation (``in_mean``, ``in_scale`` buffers, identity by
    default, set from the training set by :class:`TorchClassifier`), so a logged model carries
    its own preprocessing.
    """

    def __init__(self, input_shape: Sequence[int], standardise: bool) -> None:
        super().__init__()
        shape = tuple(int(s) for s in input_shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"input_shape = {input_shape!r}; expected [n_bins, n_channels] > 0")
        self.input_shape = shape
        self.standardise = bool(standardise)
        self.register_buffer("in_mean", torch.zeros(shape))
        self.register_buffer("in_scale", torch.ones(shape))

    def set_standardisation(self, x: torch.Tensor) -> None:
        """Set mean and scale per input from training samples ``x`` (N, n_bins, n_channels)."""
        if not self.standardise:
            return
        mean = x.mean(dim=0)
        std = x.std(dim=0, unbiased=False)
        self.in_mean.copy_(mean)
        self.in_scale.copy_(torch.where(std > 1e-12, std, torch.ones_like(std)))

    def _scaled(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1:] != self.in_mean.shape:
            raise ValueError(
                f"{type(self).__name__} expects input of shape (N, {self.input_shape[0]}, "
                f"{self.input_shape[1]}), got {tuple(x.shape)}"
            )
        return (x - self.in_mean) / self.in_scale


def _activation(name: str) -> nn.Module:
    layer = getattr(nn, str(name), None)
    if not (isinstance(layer, type) and issubclass(layer, nn.Module)):
        raise ValueError(  # noqa: TRY004 - a config value, like every other config error
            f"activation = {name!r} is not a torch.nn module (e.g. 'ReLU', 'Tanh')")
    return layer()


class MLP(TensorNet):
    """Multilayer perceptron of section 7.1 on the flattened PSD matrix.

    Parameters
    ----------
    input_shape : (int, int)
        Bins x channels; 91 x 36 = 3276 inputs in the study.
    hidden : sequence of int
        Hidden layer sizes; the study's nets are ``[1638]``, ``[1638, 410]`` and
        ``[1638, 410, 68]`` (formula 16).
    n_classes : int
        Output units (5 condition categories, Tab. 6); softmax is applied by the loss
        (cross-entropy) and by :class:`ProbabilityModel`.
    activation : str
        A ``torch.nn`` activation class name; ``ReLU`` in the study (formula 17).
    dropout : float
        Dropout after each hidden activation (0 in the study).
    init : {"glorot_uniform", "torch_default"}
        Weight initialisation; Keras' Dense default (Glorot uniform, zero bias) matches the
        study's Keras networks.
    standardise : bool
        Standardise each input with training-set mean and std (not in the study).
    """

    def __init__(
        self,
        input_shape: Sequence[int] = STUDY_INPUT_SHAPE,
        hidden: Sequence[int] = STUDY_HIDDEN[:1],
        n_classes: int = N_CATEGORIES,
        activation: str = "ReLU",
        dropout: float = 0.0,
        init: str = "glorot_uniform",
        standardise: bool = False,
    ) -> None:
        super().__init__(input_shape, standardise)
        hidden = [int(h) for h in hidden]
        if any(h < 1 for h in hidden):
            raise ValueError(f"hidden = {hidden!r}: every layer needs >= 1 unit")
        if not 0.0 <= float(dropout) < 1.0:
            raise ValueError(f"dropout = {dropout!r} must be in [0, 1)")
        if init not in ("glorot_uniform", "torch_default"):
            raise ValueError(f"init = {init!r}; expected 'glorot_uniform' or 'torch_default'")
        self.init = init
        layers: list[nn.Module] = [nn.Flatten()]
        width = math.prod(self.input_shape)
        for h in hidden:
            layers += [nn.Linear(width, h), _activation(activation)]
            if dropout > 0:
                layers.append(nn.Dropout(float(dropout)))
            width = h
        layers.append(nn.Linear(width, int(n_classes)))
        self.layers = nn.Sequential(*layers)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-draw all weights from the current torch RNG state."""
        for m in self.layers:
            if isinstance(m, nn.Linear):
                if self.init == "glorot_uniform":
                    nn.init.xavier_uniform_(m.weight)
                    nn.init.zeros_(m.bias)
                else:
                    m.reset_parameters()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(self._scaled(x))


class CNN1D(TensorNet):
    """1-D convolutional network over frequency, the 36 channels as input channels.

    The study proposes convolutional networks as future work (section 9). Convolution along
    the frequency axis shares weights between neighbouring bins, so a resonance shifted by a
    bin (a damper change moves a mode slightly) activates the same filter; the pooled feature
    maps are flattened (not globally averaged) so the output layer still knows at which
    frequency a pattern sits.

    Parameters
    ----------
    input_shape : (int, int)
        Bins x channels (91 x 36).
    channels : sequence of int
        Output channels of each convolution block (conv -> activation -> max-pool).
    kernel_size : int
        Kernel length in bins (one bin = 0.22 Hz).
    pool : int
        Max-pool factor after each block.
    dropout : float
        Dropout before the linear output layer.
    activation : str
        A ``torch.nn`` activation class name.
    standardise : bool
        Standardise each input with training-set mean and std.
    """

    def __init__(
        self,
        input_shape: Sequence[int] = STUDY_INPUT_SHAPE,
        channels: Sequence[int] = (32, 64),
        kernel_size: int = 5,
        pool: int = 2,
        dropout: float = 0.2,
        n_classes: int = N_CATEGORIES,
        activation: str = "ReLU",
        standardise: bool = True,
    ) -> None:
        super().__init__(input_shape, standardise)
        if int(kernel_size) < 1 or int(pool) < 1:
            raise ValueError(f"kernel_size = {kernel_size!r} and pool = {pool!r} must be >= 1")
        if not channels:
            raise ValueError("channels must name at least one convolution block")
        blocks: list[nn.Module] = []
        c_in = self.input_shape[1]
        length = self.input_shape[0]
        for c in channels:
            blocks += [
                nn.Conv1d(c_in, int(c), int(kernel_size), padding=int(kernel_size) // 2),
                _activation(activation),
            ]
            if pool > 1 and length // pool >= 1:
                blocks.append(nn.MaxPool1d(int(pool)))
                length //= pool
            c_in = int(c)
        # flatten, not global pooling: where along frequency a pattern sits tells the fault
        self.features = nn.Sequential(*blocks, nn.Flatten())
        self.head = nn.Sequential(
            nn.Dropout(float(dropout)), nn.Linear(c_in * length, int(n_classes))
        )
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-draw all weights from the current torch RNG state."""
        for m in self.modules():
            if isinstance(m, (nn.Conv1d, nn.Linear)):
                m.reset_parameters()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # (N, bins, channels) -> (N, channels, bins): convolve along frequency
        return self.head(self.features(self._scaled(x).transpose(1, 2)))


class CostSensitiveLoss(nn.Module):
    """Cross-entropy plus a weight times the expected cost of the predicted category.

    ``loss = CE(logits, y) + cost_weight * mean_n sum_j softmax(logits_n)_j C[y_n, j]``: the
    second term is the cost a classifier drawing its assessment from its own probabilities
    would pay on average, with the cost matrix of :class:`damperml.scoring.CostWeights`
    (Tab. 7-9 tags): ``C[i, j] = overest`` for ``j > i`` (a false alarm), ``underest`` for
    ``j < i`` (a missed fault, the unsafe direction), times ``|j - i|`` when
    ``scale_with_distance``, 0 on the diagonal. With ``underest > overest`` the gradient pushes
    probability from less severe categories harder than from more severe ones, so errors
    that remain tend to be overestimates. ``cost_weight = 0`` is the plain cross-entropy of
    the study (formula 19), bit for bit.

    Parameters
    ----------
    cost_weight : float
        Weight of the expected cost [-], >= 0; 0 switches the cost off.
    underest : float
        Cost of an underestimate per category of error [-], >= 0 (scoring default 5).
    overest : float
        Cost of an overestimate per category of error [-], >= 0 (scoring default 1).
    scale_with_distance : bool
        Multiply by ``|predicted - true|`` categories.
    n_classes : int
        Number of ordered categories (5, Tab. 6).
    """

    def __init__(self, cost_weight: float = 0.0, underest: float = 5.0, overest: float = 1.0,
                 scale_with_distance: bool = True, n_classes: int = N_CATEGORIES) -> None:
        super().__init__()
        for name, value in (("cost_weight", cost_weight), ("underest", underest),
                            ("overest", overest)):
            if not (math.isfinite(float(value)) and float(value) >= 0):
                raise ValueError(f"loss.{name} = {value!r}; expected a finite number >= 0")
        if int(n_classes) < 2:
            raise ValueError(f"loss.n_classes = {n_classes!r}; expected >= 2")
        self.cost_weight = float(cost_weight)
        k = torch.arange(int(n_classes), dtype=torch.float64)
        diff = k[None, :] - k[:, None]  # predicted j minus true i
        size = diff.abs() if scale_with_distance else (diff != 0).double()
        cost = torch.where(diff > 0, float(overest), torch.where(diff < 0, float(underest), 0.0))
        self.register_buffer("cost_matrix", (cost * size).float())

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        ce = nn.functional.cross_entropy(logits, target)
        if self.cost_weight == 0.0:
            return ce
        expected = (torch.softmax(logits, dim=1) * self.cost_matrix[target]).sum(dim=1).mean()
        return ce + self.cost_weight * expected


class ProbabilityModel(nn.Module):
    """A trained :class:`TensorNet` followed by softmax (formula 18): what gets logged.

    With a localisation output (``n_locations`` > 0) the network's last ``n_locations``
    logits are one per damper: their sigmoids follow the five category probabilities, so the
    output is ``(N, 5 + n_locations)``.
    """

    def __init__(self, net: TensorNet, n_locations: int = 0) -> None:
        super().__init__()
        self.net = net
        self.n_locations = int(n_locations)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.net(x)
        proba = torch.softmax(logits[:, :N_CATEGORIES], dim=1)
        if self.n_locations == 0:
            return proba
        return torch.cat([proba, torch.sigmoid(logits[:, N_CATEGORIES:])], dim=1)


class TorchClassifier:
    """Train a :class:`TensorNet` with cross-entropy and a torch optimiser.

    Parameters
    ----------
    net : callable
        ``net(input_shape=...) -> TensorNet``, e.g. a Hydra ``_partial_`` of :class:`MLP` or
        :class:`CNN1D` with its sizes, or ``functools.partial(MLP, hidden=[64])``. The
        classifier builds the network for ``input_shape``, so the sample shape is given once.
    optimiser : callable
        ``optimiser(params) -> torch.optim.Optimizer``, e.g. a Hydra ``_partial_`` of
        ``torch.optim.SGD`` with its ``lr`` (the study: SGD; Keras' default lr 0.01) or of
        ``torch.optim.AdamW`` with its ``lr`` and ``weight_decay``.
    name : str
        Short model name for runs and the registry.
    input_shape : (int, int)
        Bins x channels of one sample, ``FeatureDataset.X.shape[1:]`` (91 x 36 in the
        study); :func:`build_classifier` passes the dataset's.
    loss : CostSensitiveLoss, optional
        The training loss (also the validation loss that early stopping monitors); default
        the study's plain cross-entropy (formula 19).
    localisation_weight : float
        > 0 gives the network a second output: one logit per damper
        (:data:`damperml.scenarios.DAMPERS`), trained with binary cross-entropy against
        "this damper is below c_nom" (:func:`damperml.scoring.location_truth`) and added to
        the loss with this weight [-]; :meth:`predict_location` reads it. 0 (default): the
        five categories only, as in the study.
    """

    def __init__(
        self,
        net: Callable[..., TensorNet],
        optimiser: Callable,
        name: str = "torch",
        *,
        input_shape: Sequence[int],
        loss: CostSensitiveLoss | None = None,
        localisation_weight: float = 0.0,
    ) -> None:
        if not (math.isfinite(float(localisation_weight)) and float(localisation_weight) >= 0):
            raise ValueError(f"localisation_weight = {localisation_weight!r}; expected a finite "
                             "number >= 0")
        self.localisation_weight = float(localisation_weight)
        self.n_locations = len(DAMPERS) if self.localisation_weight > 0 else 0
        if isinstance(net, nn.Module) or not callable(net):
            raise TypeError(
                f"net must be a factory net(input_shape=...) -> TensorNet (a Hydra _partial_ or "
                f"functools.partial of MLP / CNN1D), got {type(net).__name__}"
            )
        if not callable(optimiser):
            raise TypeError(f"optimiser must be callable(params), got {optimiser!r}")
        if loss is not None and not isinstance(loss, CostSensitiveLoss):
            raise TypeError(f"loss must be a damperml.ml.models.CostSensitiveLoss or None, got "
                            f"{type(loss).__name__}")
        shape = tuple(int(s) for s in input_shape)
        built = (net(input_shape=shape, n_classes=N_CATEGORIES + self.n_locations)
                 if self.n_locations else net(input_shape=shape))
        if not isinstance(built, TensorNet):
            raise TypeError(
                f"net(input_shape=...) built a {type(built).__name__}, not a "
                "damperml.ml.models.TensorNet"
            )
        self.net = built
        self.optimiser = optimiser
        self.loss = CostSensitiveLoss() if loss is None else loss
        self.name = str(name)
        self.history: list[dict[str, float]] = []
        self.best_epoch_: int | None = None
        self.device_ = torch.device("cpu")

    @property
    def input_shape(self) -> tuple[int, int]:
        """Bins x channels of the samples the network takes."""
        return self.net.input_shape

    def check_input(self, ds) -> None:
        """Raise ValueError naming both shapes if ``ds`` samples do not fit the network."""
        if tuple(np.asarray(ds.X).shape[1:]) != self.net.input_shape:
            raise _sample_shape_error(self.name, self.net.input_shape, ds)

    def _tensors(self, ds) -> tuple[torch.Tensor, torch.Tensor]:
        """Inputs and targets: the category, and with localisation the eight damper flags."""
        self.check_input(ds)
        x = torch.as_tensor(np.ascontiguousarray(ds.X, dtype=np.float32), device=self.device_)
        y = torch.as_tensor(_labels(ds), device=self.device_)
        if self.n_locations:
            flags = torch.as_tensor(location_truth(ds.table), dtype=torch.float32)
            y = torch.cat([y[:, None].float(), flags.to(self.device_)], dim=1)
        return x, y

    def _loss(self, loss_fn, logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Category loss, plus the weighted localisation loss when there is a second output."""
        if not self.n_locations:
            return loss_fn(logits, y)
        loc = nn.functional.binary_cross_entropy_with_logits(logits[:, N_CATEGORIES:], y[:, 1:])
        return loss_fn(logits[:, :N_CATEGORIES], y[:, 0].long()) + self.localisation_weight * loc

    def _hits(self, logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Per sample: is the most probable category the true one."""
        target = y[:, 0].long() if self.n_locations else y
        return logits[:, :N_CATEGORIES].argmax(1) == target

    def _evaluate(self, x, y, loss_fn) -> tuple[float, float]:
        self.net.eval()
        with torch.no_grad():
            logits = torch.cat([self.net(x[i : i + 4096]) for i in range(0, len(x), 4096)])
            return (float(self._loss(loss_fn, logits, y)),
                    float(self._hits(logits, y).float().mean()))

    def fit(self, train, val=None, *, settings: FitSettings, on_epoch: EpochCallback | None = None):
        """Mini-batch training, one :data:`EpochCallback` call per epoch.

        Parameters
        ----------
        train, val : FeatureDataset
            Training and (optional) validation samples.
        settings : FitSettings
        on_epoch : callable, optional
            ``on_epoch(epoch, metrics)`` after each epoch (1-based), metrics
            ``train_loss``, ``train_accuracy`` and, with ``val``, ``val_loss``,
            ``val_accuracy``.

        Returns
        -------
        TorchClassifier
            self

        Raises
        ------
        TrainingDivergedError
            The training loss became NaN or infinite, or an epoch's loss exceeded
            :data:`LOSS_BLOWUP_FACTOR` times the first epoch's.
        """
        if len(train) == 0:
            raise ValueError("the training set is empty")
        seed_everything(settings.seed)
        self.device_ = resolve_device(settings.device)
        self.net.reset_parameters()
        self.net.to(self.device_)
        x, y = self._tensors(train)
        self.net.set_standardisation(x)
        xv, yv = self._tensors(val) if val is not None and len(val) else (None, None)
        opt = self.optimiser(self.net.parameters())
        loss_fn = self.loss.to(self.device_)
        gen = torch.Generator().manual_seed(int(settings.seed))
        best, best_state, since_best = math.inf, None, 0
        sign = -1.0 if settings.monitor == "val_accuracy" else 1.0
        self.history = []
        first_loss = None
        bar = tqdm(total=int(settings.epochs), desc=f"train {self.name}", unit="epoch",
                   disable=not (settings.progress and sys.stderr.isatty()), leave=False)
        try:
            for epoch in range(1, int(settings.epochs) + 1):
                self.net.train()
                order = torch.randperm(len(x), generator=gen).to(self.device_)
                total, correct = 0.0, 0
                for i in range(0, len(x), int(settings.batch_size)):
                    idx = order[i : i + int(settings.batch_size)]
                    opt.zero_grad(set_to_none=True)
                    logits = self.net(x[idx])
                    loss = self._loss(loss_fn, logits, y[idx])
                    if not torch.isfinite(loss):
                        raise TrainingDivergedError(
                            f"model {self.name!r}: training loss became {loss.item()} "
                            f"at epoch {epoch}"
                        )
                    loss.backward()
                    opt.step()
                    total += loss.item() * len(idx)
                    correct += int(self._hits(logits, y[idx]).sum())
                metrics = {"train_loss": total / len(x), "train_accuracy": correct / len(x)}
                first_loss = metrics["train_loss"] if first_loss is None else first_loss
                if metrics["train_loss"] > LOSS_BLOWUP_FACTOR * max(first_loss, 1e-12):
                    raise TrainingDivergedError(
                        f"model {self.name!r}: training loss {metrics['train_loss']:.3g} at epoch "
                        f"{epoch} is over {LOSS_BLOWUP_FACTOR:g} x the first epoch's "
                        f"({first_loss:.3g}): the optimiser diverged (learning rate too high?)"
                    )
                if xv is not None:
                    metrics["val_loss"], metrics["val_accuracy"] = self._evaluate(xv, yv, loss_fn)
                    value = sign * metrics[settings.monitor]
                    if value < best - settings.min_delta:
                        best, since_best, self.best_epoch_ = value, 0, epoch
                        if settings.restore_best:
                            best_state = copy.deepcopy(self.net.state_dict())
                    else:
                        since_best += 1
                self.history.append({"epoch": float(epoch), **metrics})
                bar.set_postfix({k: f"{v:.4g}" for k, v in metrics.items() if k.endswith("loss")},
                                refresh=False)
                bar.update(1)
                if on_epoch is not None:
                    on_epoch(epoch, metrics)
                patience = settings.early_stopping_patience
                if xv is not None and patience is not None and since_best >= int(patience):
                    break
        finally:
            bar.close()
        if best_state is not None:
            self.net.load_state_dict(best_state)
        self.net.eval()
        return self

    def _outputs(self, ds) -> np.ndarray:
        """:class:`ProbabilityModel` outputs, shape (N, 5 + n_locations), float64."""
        self.check_input(ds)
        x = torch.as_tensor(np.ascontiguousarray(ds.X, dtype=np.float32), device=self.device_)
        model = ProbabilityModel(self.net, self.n_locations).eval()
        with torch.no_grad():
            out = [model(x[i : i + 4096]) for i in range(0, len(x), 4096)]
        width = N_CATEGORIES + self.n_locations
        return torch.cat(out).double().cpu().numpy() if out else np.zeros((0, width))

    def predict_proba(self, ds) -> np.ndarray:
        """Softmax probabilities (formula 18), shape (N, 5), float64."""
        return self._outputs(ds)[:, :N_CATEGORIES]

    def predict_location(self, ds) -> np.ndarray | None:
        """Probability that each damper is degraded, shape (N, 8) (None: no such output)."""
        return self._outputs(ds)[:, N_CATEGORIES:] if self.n_locations else None

    def predict(self, ds) -> np.ndarray:
        """Most probable category, shape (N,)."""
        return self.predict_proba(ds).argmax(axis=1).astype(np.int64)

    def log_model(self, name: str, registered_model_name: str | None, input_example: np.ndarray):
        """Log the softmax model (:class:`ProbabilityModel`) behind the served contract.

        The native model is a ``torch.export`` program (``.pt2``, MLflow's default: it loads
        without damperml); what ``mlflow.pyfunc.load_model`` serves is
        :class:`damperml.ml.served.ServedClassifier` (:func:`log_served_model`).
        """
        import mlflow

        model = ProbabilityModel(copy.deepcopy(self.net).cpu(), self.n_locations).eval()
        example = np.ascontiguousarray(input_example, dtype=np.float32)

        def save_native(path: str) -> None:
            mlflow.pytorch.save_model(model, path, input_example=example,
                                      pip_requirements=[_pinned("torch")])

        return log_served_model(save_native, "pytorch", name, registered_model_name, example,
                                [_pinned("torch")], n_locations=self.n_locations)


# --------------------------------------------------------------------------- scikit-learn


def proba_from_estimator(estimator, x_flat: np.ndarray) -> np.ndarray:
    """Probabilities ``(N, 5)`` from a fitted scikit-learn estimator or pipeline.

    Columns follow ``estimator.classes_`` mapped onto the five categories (a category absent
    from training gets 0). Estimators without ``predict_proba`` (linear SVM) get the softmax
    of their decision function: a score, not a calibrated probability. The one
    implementation is :func:`damperml.ml.served.proba_from_estimator`, which served models
    run too (imported here lazily: that module imports mlflow).
    """
    from damperml.ml.served import proba_from_estimator as served_proba

    return served_proba(estimator, x_flat)


class SklearnClassifier:
    """A scikit-learn estimator on the flattened 3276 inputs behind :class:`Classifier`.

    Parameters
    ----------
    estimator : sklearn estimator
        Unfitted, e.g. ``LinearSVC``, ``KNeighborsClassifier(n_neighbors=1)``.
    name : str
        Short model name.
    standardise : bool
        Put a ``StandardScaler`` before the estimator (distances and margins need it).
    param_grid : mapping of str to list, optional
        Estimator parameters to select on the validation set (validation accuracy, ties to
        the earlier candidate); the chosen one is kept (``best_params_``).
    input_shape : (int, int)
        Bins x channels of one sample, ``FeatureDataset.X.shape[1:]``; :func:`build_classifier`
        passes the dataset's.
    """

    def __init__(
        self,
        estimator,
        name: str = "sklearn",
        standardise: bool = True,
        param_grid: Mapping[str, Sequence] | None = None,
        *,
        input_shape: Sequence[int],
    ) -> None:
        if not hasattr(estimator, "fit"):
            raise ValueError(f"estimator must be a scikit-learn estimator, got {estimator!r}")
        self.estimator = estimator
        self.name = str(name)
        self.standardise = bool(standardise)
        self.param_grid = {k: list(v) for k, v in dict(param_grid or {}).items()}
        self.input_shape = tuple(int(s) for s in input_shape)
        self.history: list[dict[str, float]] = []
        self.best_params_: dict[str, Any] = {}
        self.pipeline_ = None

    def check_input(self, ds) -> None:
        """Raise ValueError naming both shapes if ``ds`` samples do not fit the estimator."""
        if tuple(np.asarray(ds.X).shape[1:]) != self.input_shape:
            raise _sample_shape_error(self.name, self.input_shape, ds)

    def _flat(self, ds) -> np.ndarray:
        self.check_input(ds)
        x = np.asarray(ds.X, dtype=np.float32)
        return x.reshape(len(x), -1)

    def _make(self, params: Mapping[str, Any], seed: int):
        from sklearn.base import clone
        from sklearn.pipeline import Pipeline
        from sklearn.preprocessing import StandardScaler

        est = clone(self.estimator)
        est.set_params(**params)
        if "random_state" in est.get_params():
            est.set_params(random_state=int(seed))
        steps = [("scale", StandardScaler())] if self.standardise else []
        return Pipeline([*steps, ("clf", est)])

    def fit(self, train, val=None, *, settings: FitSettings, on_epoch: EpochCallback | None = None):
        """Fit each ``param_grid`` candidate on ``train``, keep the best on ``val``.

        ``on_epoch(k, metrics)`` is called once per candidate (k = 1, 2, ...).
        """
        from sklearn.model_selection import ParameterGrid

        def log_loss(y_true, p, labels=None):  # cross-entropy [nats], as the torch models report
            return -np.mean(np.log(np.clip(p[np.arange(len(y_true)), y_true], 1e-15, 1.0)))

        if len(train) == 0:
            raise ValueError("the training set is empty")
        seed_everything(settings.seed)
        x, y = self._flat(train), _labels(train)
        have_val = val is not None and len(val) > 0
        xv, yv = (self._flat(val), _labels(val)) if have_val else (None, None)
        candidates = list(ParameterGrid(self.param_grid)) if self.param_grid else [{}]
        if not have_val:
            candidates = candidates[:1]
        self.history, best = [], -math.inf
        for k, params in enumerate(candidates, start=1):
            pipe = self._make(params, settings.seed).fit(x, y)
            p = proba_from_estimator(pipe, x)
            metrics = {
                "train_loss": float(log_loss(y, p, labels=range(N_CATEGORIES))),
                "train_accuracy": float(np.mean(p.argmax(1) == y)),
            }
            if have_val:
                pv = proba_from_estimator(pipe, xv)
                metrics["val_loss"] = float(log_loss(yv, pv, labels=range(N_CATEGORIES)))
                metrics["val_accuracy"] = float(np.mean(pv.argmax(1) == yv))
            score = metrics.get("val_accuracy", 0.0)
            if score > best:
                best, self.pipeline_, self.best_params_ = score, pipe, dict(params)
            self.history.append({"epoch": float(k), **metrics})
            if on_epoch is not None:
                on_epoch(k, metrics)
        return self

    def predict_proba(self, ds) -> np.ndarray:
        """Probabilities, shape (N, 5); see :func:`proba_from_estimator`."""
        if self.pipeline_ is None:
            raise RuntimeError(f"model {self.name!r} is not fitted")
        return proba_from_estimator(self.pipeline_, self._flat(ds))

    def predict(self, ds) -> np.ndarray:
        """Most probable category, shape (N,)."""
        return self.predict_proba(ds).argmax(axis=1).astype(np.int64)

    def log_model(self, name: str, registered_model_name: str | None, input_example: np.ndarray):
        """Log the fitted pipeline behind the served contract (:func:`log_served_model`).

        The native model is the pipeline on the flattened ``bins * channels`` inputs, saved
        by ``mlflow.sklearn`` (skops); the served model takes ``(N, bins, channels)`` like
        every other family and returns probabilities, not labels.
        """
        import mlflow
        import skops.io

        example = np.ascontiguousarray(input_example, dtype=np.float32)
        flat = example.reshape(len(example), -1)
        # mlflow 3 saves sklearn models with skops, which refuses types outside its default
        # trust list (e.g. sklearn.tree._tree.Tree of every random forest) unless named. The
        # pipeline was built and fitted here, so the types it holds are the ones we trust.
        trusted = skops.io.get_untrusted_types(data=skops.io.dumps(self.pipeline_))
        requirements = [_pinned("scikit-learn"), _pinned("skops")]

        def save_native(path: str) -> None:
            mlflow.sklearn.save_model(self.pipeline_, path, input_example=flat,
                                      pip_requirements=requirements,
                                      skops_trusted_types=trusted or None)

        return log_served_model(save_native, "sklearn", name, registered_model_name, example,
                                requirements)


def _pinned(package: str) -> str:
    """``package==<installed version>`` (a local build suffix such as ``+cpu`` dropped)."""
    from importlib.metadata import version

    return f"{package}=={version(package).split('+')[0]}"


def served_signature(bins: int, channels: int, n_locations: int = 0):
    """The signature of the served contract (:mod:`damperml.ml.served`).

    Input ``TensorSpec(float64, (-1, bins, channels))`` (the model computes in float32, the
    training precision; MLflow's schema check casts no tensor, so float32 samples are refused:
    ``x.astype(np.float64)`` is lossless), output one ``double`` column per category, then,
    for a model with a localisation output (``n_locations`` = 8), one per damper
    (:data:`damperml.ml.served.LOCATION_COLUMNS`).
    """
    from mlflow.models import ModelSignature
    from mlflow.types import ColSpec, Schema, TensorSpec

    from damperml.ml import served

    return ModelSignature(
        inputs=Schema([TensorSpec(np.dtype(np.float64), (-1, int(bins), int(channels)))]),
        outputs=Schema([ColSpec("double", c) for c in
                        served.output_columns(N_CATEGORIES + int(n_locations))]),
    )


def log_served_model(save_native: Callable[[str], None], flavor: str, name: str,
                     registered_model_name: str | None, input_example: np.ndarray,
                     pip_requirements: Sequence[str], n_locations: int = 0):
    """Log a fitted model so that ``mlflow.pyfunc`` serves the one contract of every family.

    The logged model is :class:`damperml.ml.served.ServedClassifier` (its file logged as the
    model's code, "models from code") with the native model as artifact
    :data:`damperml.ml.served.NATIVE_ARTIFACT`: input ``(N, bins, channels)`` float32 or
    float64, output a DataFrame of probabilities ``p_0`` .. ``p_4`` (docs/models.md,
    "Serving"). Its requirements are pinned to the installed versions and do not name
    damperml, which the served code does not import.

    Parameters
    ----------
    save_native : callable
        ``save_native(path)`` saves the fitted model at ``path`` with its MLflow flavour.
    flavor : {"pytorch", "sklearn"}
        That flavour (how the served model loads it).
    name : str
        Artifact name of the model in the active run.
    registered_model_name : str or None
        Register the model under this name (None: do not register).
    input_example : ndarray
        A few samples ``(n, bins, channels)``; logged as the example (float64).
    pip_requirements : sequence of str
        The flavour's pinned requirements; mlflow, numpy and pandas are added.
    n_locations : int
        0, or 8 for a model whose output carries the localisation after the categories.

    Returns
    -------
    mlflow.models.model.ModelInfo
    """
    import tempfile
    from pathlib import Path

    import mlflow

    from damperml.ml import served
    from damperml.scenarios import CATEGORY_LABELS

    example = np.asarray(input_example, dtype=np.float64)
    if example.ndim != 3:
        raise ValueError(f"input_example of shape {example.shape}; expected (n, bins, channels)")
    bins, channels = (int(v) for v in example.shape[1:])
    requirements = sorted({*pip_requirements, _pinned("mlflow"), _pinned("numpy"),
                           _pinned("pandas")})
    with tempfile.TemporaryDirectory() as tmp:
        native = Path(tmp) / served.NATIVE_ARTIFACT
        save_native(str(native))
        return mlflow.pyfunc.log_model(
            name=name,
            python_model=served.__file__,
            artifacts={served.NATIVE_ARTIFACT: str(native)},
            model_config={"flavor": flavor, "bins": bins, "channels": channels},
            signature=served_signature(bins, channels, n_locations),
            input_example=example,
            registered_model_name=registered_model_name,
            pip_requirements=requirements,
            metadata={"damperml.contract": served.CONTRACT,
                      "category_labels": {str(k): v for k, v in CATEGORY_LABELS.items()}},
        )


# --------------------------------------------------------------------------- building


def build_classifier(model_cfg: Mapping[str, Any] | None, input_shape: Sequence[int]) -> Classifier:
    """Build a ``conf/model/*.yaml`` entry for samples of shape ``input_shape``.

    The one place where the sample shape reaches a model: the model configs hold no shape,
    the caller passes the data's (``FeatureDataset.X.shape[1:]``, bins x channels), and
    both classifier kinds take it as ``input_shape``.

    Parameters
    ----------
    model_cfg : mapping
        The ``model`` group (``_target_``, ``name``, the model's own keys).
    input_shape : (int, int)
        Bins x channels of one sample (91 x 36 for the study's features, section 7.1).

    Returns
    -------
    Classifier

    Raises
    ------
    ValueError
        No model config, or a config that cannot be built (the message names the model and
        the cause).
    TypeError
        The config builds something that is not a :class:`Classifier`.
    """
    if model_cfg is None or "_target_" not in model_cfg:
        raise ValueError("config has no model (choose one: model=mlp1|mlp2|mlp3|cnn1d|...)")
    name = model_cfg.get("name", model_cfg["_target_"])
    shape = [int(s) for s in input_shape]
    try:
        model = instantiate(model_cfg, input_shape=shape)
    except Exception as exc:
        cause = exc.__cause__ or exc
        raise ValueError(f"model {name!r} could not be built from its config: {cause}") from exc
    if not isinstance(model, Classifier):
        raise TypeError(f"model {name!r}: {model_cfg['_target_']} is not a damperml Classifier")
    return model


# --------------------------------------------------------------------------- loading


class LoadedModel:
    """A model loaded back from MLflow (``runs:/<id>/model`` or ``models:/<name>/<version>``).

    Parameters
    ----------
    model_uri : str

    Raises
    ------
    ValueError
        The URI names no model, or a flavour other than pytorch / sklearn / the served
        contract (:mod:`damperml.ml.served`, loaded with ``mlflow.pyfunc``).
    """

    def __init__(self, model_uri: str) -> None:
        import mlflow
        from mlflow.exceptions import MlflowException

        try:
            info = mlflow.models.get_model_info(model_uri)
        except (MlflowException, OSError) as exc:
            raise ValueError(f"model_uri = {model_uri!r} names no logged model: {exc}") from None
        self.model_uri = model_uri
        self.flavor = (
            "pytorch"
            if "pytorch" in info.flavors
            else ("sklearn" if "sklearn" in info.flavors else None)
        )
        from damperml.ml import served

        if (info.metadata or {}).get("damperml.contract") == served.CONTRACT:
            self.flavor = "served"  # every family logs what is served: load that
        if self.flavor is None:
            raise ValueError(
                f"model_uri = {model_uri!r} has flavours {sorted(info.flavors)}; "
                "expected pytorch or sklearn"
            )
        shape = None
        if info.signature is not None and info.signature.inputs is not None:
            spec = info.signature.inputs.inputs[0]
            shape = tuple(int(s) for s in getattr(spec, "shape", ()) or ())[1:]
        self.input_shape = shape
        if self.flavor == "served":
            self.model = mlflow.pyfunc.load_model(model_uri)
        elif self.flavor == "pytorch":
            model = mlflow.pytorch.load_model(model_uri, map_location="cpu")
            if hasattr(model, "module") and not isinstance(model, nn.Module):
                model = model.module()  # a torch.export program
            try:
                model.eval()
            except NotImplementedError:
                pass  # MLflow's default "pt2" format: exported in eval mode, cannot switch
            self.model = model
        else:
            self.model = mlflow.sklearn.load_model(model_uri)
        self.name = model_uri

    def check_input(self, ds) -> None:
        """Raise ValueError if ``ds`` samples do not fit the logged signature."""
        got = tuple(np.asarray(ds.X).shape[1:])
        if self.input_shape is None:
            return
        want = self.input_shape
        if (self.flavor in ("pytorch", "served") and got != want) or (
            self.flavor == "sklearn" and (math.prod(got),) != want
        ):
            raise ValueError(
                f"model {self.model_uri!r} expects samples of shape {want} but dataset version "
                f"{getattr(ds, 'version', '?')!r} has X of shape {tuple(np.asarray(ds.X).shape)}"
            )

    def _outputs(self, ds) -> np.ndarray:
        self.check_input(ds)
        if self.flavor == "served":
            # the signature's dtype (MLflow casts no tensor); float32 -> float64 is lossless
            x64 = np.asarray(ds.X, dtype=np.float64)
            return self.model.predict(x64).to_numpy(dtype=np.float64)
        x = np.ascontiguousarray(ds.X, dtype=np.float32)
        if self.flavor == "sklearn":
            return proba_from_estimator(self.model, x.reshape(len(x), -1))
        with torch.no_grad():
            return self.model(torch.as_tensor(x)).double().numpy()

    def predict_proba(self, ds) -> np.ndarray:
        """Probabilities, shape (N, 5)."""
        return self._outputs(ds)[:, :N_CATEGORIES]

    def predict_location(self, ds) -> np.ndarray | None:
        """Per damper, the probability it is degraded, (N, 8); None for a model without it."""
        out = self._outputs(ds)
        return out[:, N_CATEGORIES:] if out.shape[1] > N_CATEGORIES else None

    def predict(self, ds) -> np.ndarray:
        """Most probable category, shape (N,)."""
        return self.predict_proba(ds).argmax(axis=1).astype(np.int64)
