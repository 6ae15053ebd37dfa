"""PENN: the probabilistic ensemble network of the risk model (paper Sec. III.B, IV.A).

``E = ensemble_size`` members (3), each a Gaussian regressor of the (scalar) risk: ``n_layers``
(5) fully connected layers with ReLU between them, ``D -> H -> H -> H -> H -> 2``, the last layer
giving the mean and the log-variance. All members live in *one* stack of :class:`EnsembleLinear`
layers whose weights are ``E x in x out`` and are applied with one batched matmul
(``torch.baddbmm``), not a Python list of networks.

Shapes: inputs ``E x B x D`` (or ``B x D``, then shared by all members), outputs ``E x B``.

Log-variance bounds (mbrl-lib's soft clamp), in normalised target units::

    logvar = max_lv - softplus(max_lv - logvar)
    logvar = min_lv + softplus(logvar - min_lv)

(the lower clamp comes last, so ``max_lv`` can be exceeded by at most ``softplus(min_lv - max_lv)``,
3e-4 with the defaults). ``min_lv``/``max_lv`` are per-member ``E x 1`` tensors. They are *fixed* buffers by default
(``learn_logvar_bounds=False``): ``min_lv = -6`` (sigma >= 0.05 target std) is the variance floor
that keeps the Jensen-Renyi divergence meaningful (it compares mean spread with sigma, so sigma
must not collapse on near-deterministic labels), ``max_lv = 2``. With
``learn_logvar_bounds=True`` they are parameters and the training loss adds
``0.01 * (max_lv - min_lv).sum()`` (as in mbrl-lib/PETS) so the bounds tighten to the data.

Scalers: the input mean/std ``(D,)`` and target mean/std are buffers of the model, fitted by
:meth:`PENN.fit_scalers` on the *training split only* and saved with it. A constant input column
(std < 1e-8, e.g. a never-used padding slot) gets std 1.

:meth:`PENN.predict` maps raw features ``(M, D)`` to ``mu (E, M)`` and ``var (E, M)`` in original
target units, without autograd, in float32. :meth:`PENN.numpy_predictor` gives a torch-free copy
(:class:`NumpyPENN`) with the same numbers, for control loops where torch's per-call overhead
matters (``benchmarks/studies/penn_latency.py`` times both).

Checkpoints (:func:`save_checkpoint` / :func:`load_checkpoint`): ``torch.save`` of a plain dict
``{"header": <JSON string>, "state_dict": {name: tensor}}`` written atomically, read back with
``torch.load(weights_only=True)`` (a pickle with anything else in it is refused). The header holds
the format version, the feature schema, the architecture (:class:`PENNConfig`), the package and
torch versions and whatever the trainer adds (training config, per-member summary).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from lrmpc.learning.features import FEATURE_SCHEMA, compatible_schema_mismatch

CHECKPOINT_FORMAT = "lrmpc-penn"
CHECKPOINT_FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class PENNConfig:
    """Architecture. ``n_layers`` counts the linear layers (5: input, 3 hidden-to-hidden, output);
    ``hidden``: their width (the paper gives none; how 64 was chosen is in ``docs/performance.md``)."""

    in_dim: int
    hidden: int = 64
    n_layers: int = 5
    ensemble_size: int = 3
    min_logvar: float = -6.0
    max_logvar: float = 2.0
    learn_logvar_bounds: bool = False

    def __post_init__(self):
        if self.in_dim < 1 or self.hidden < 1 or self.ensemble_size < 1:
            raise ValueError(f"in_dim, hidden and ensemble_size must be >= 1: {self}")
        if self.n_layers < 2:
            raise ValueError(f"n_layers must be >= 2 (input and output layers), got {self.n_layers}")
        if not self.min_logvar < self.max_logvar:
            raise ValueError(f"min_logvar {self.min_logvar} must be < max_logvar {self.max_logvar}")


class EnsembleLinear(nn.Module):
    """``E`` independent affine maps in one tensor: ``y[e] = x[e] @ weight[e] + bias[e]``.

    ``weight`` is ``E x in x out``, ``bias`` ``E x 1 x out``; input ``E x B x in`` -> ``E x B x out``.
    Initialised like ``nn.Linear`` (uniform in ``+-1/sqrt(in)``), each member with its own draw.
    """

    def __init__(self, ensemble_size: int, in_features: int, out_features: int, generator=None):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        w = (torch.rand(ensemble_size, in_features, out_features, generator=generator) * 2 - 1) * bound
        b = (torch.rand(ensemble_size, 1, out_features, generator=generator) * 2 - 1) * bound
        self.weight = nn.Parameter(w)
        self.bias = nn.Parameter(b)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)

    def extra_repr(self) -> str:
        e, i, o = self.weight.shape
        return f"ensemble_size={e}, in_features={i}, out_features={o}"


def gaussian_nll(
    mean: torch.Tensor, logvar: torch.Tensor, y: torch.Tensor, y_var: torch.Tensor | None = None, beta: float = 0.0
) -> torch.Tensor:
    """Per-member Gaussian NLL ``(E,)`` of predictions ``mean, logvar`` ``E x B`` (:meth:`PENN.nll`)."""
    if y.ndim == 1:
        y = y.unsqueeze(0)
    sq = (y - mean) ** 2
    if y_var is not None:
        sq = sq + (y_var.unsqueeze(0) if y_var.ndim == 1 else y_var)
    per_sample = 0.5 * (logvar + sq * torch.exp(-logvar))
    if beta:
        per_sample = per_sample * torch.exp(beta * logvar.detach())
    return per_sample.mean(dim=-1)


def soft_bound(logvar, min_lv, max_lv):
    """The soft log-variance clamp (module docstring); works on tensors."""
    f = nn.functional.softplus
    logvar = max_lv - f(max_lv - logvar)
    return min_lv + f(logvar - min_lv)


class PENN(nn.Module):
    """The ensemble (module docstring). ``forward`` works in normalised units, ``predict`` in raw ones."""

    def __init__(self, config: PENNConfig, *, seed: int | None = None):
        super().__init__()
        self.config = config
        c = config
        g = torch.Generator().manual_seed(int(seed)) if seed is not None else None
        dims = [c.in_dim] + [c.hidden] * (c.n_layers - 1) + [2]
        self.layers = nn.ModuleList(
            EnsembleLinear(c.ensemble_size, a, b, generator=g) for a, b in zip(dims[:-1], dims[1:])
        )
        lo = torch.full((c.ensemble_size, 1), float(c.min_logvar))
        hi = torch.full((c.ensemble_size, 1), float(c.max_logvar))
        if c.learn_logvar_bounds:
            self.min_logvar = nn.Parameter(lo)
            self.max_logvar = nn.Parameter(hi)
        else:
            self.register_buffer("min_logvar", lo)
            self.register_buffer("max_logvar", hi)
        self.register_buffer("in_mean", torch.zeros(c.in_dim))
        self.register_buffer("in_std", torch.ones(c.in_dim))
        self.register_buffer("target_mean", torch.zeros(()))
        self.register_buffer("target_std", torch.ones(()))

    @property
    def ensemble_size(self) -> int:
        return self.config.ensemble_size

    # ------------------------------------------------------------------ scalers
    def fit_scalers(self, x_train, y_train) -> None:
        """Fit the input ``(D,)`` and target scalers on the training split ``x (S, D)``, ``y (S,)``."""
        x = torch.as_tensor(np.asarray(x_train, np.float64))
        y = torch.as_tensor(np.asarray(y_train, np.float64)).reshape(-1)
        if x.ndim != 2 or x.shape[1] != self.config.in_dim or len(y) != len(x) or len(x) < 2:
            raise ValueError(f"fit_scalers needs x (S>=2, {self.config.in_dim}) and y (S,), got {tuple(x.shape)}")
        self.set_scalers(x.mean(dim=0), x.std(dim=0, unbiased=False), y.mean(), y.std(unbiased=False))

    def set_scalers(self, in_mean, in_std, target_mean, target_std) -> None:
        """Set the scalers from the training split's moments: per-feature mean and (population) std
        ``(D,)``, the target's mean and std (float64); a std below 1e-8 (a constant) counts as 1."""
        std = torch.as_tensor(np.asarray(in_std, np.float64))
        self.in_mean.copy_(torch.as_tensor(np.asarray(in_mean, np.float64)).float())
        self.in_std.copy_(torch.where(std < 1e-8, torch.ones_like(std), std).float())
        ys = torch.as_tensor(np.asarray(target_std, np.float64))
        self.target_mean.copy_(torch.as_tensor(np.asarray(target_mean, np.float64)).float())
        self.target_std.copy_((ys if ys >= 1e-8 else torch.ones_like(ys)).float())

    def normalize_inputs(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.in_mean) / self.in_std

    def normalize_targets(self, y: torch.Tensor) -> torch.Tensor:
        return (y - self.target_mean) / self.target_std

    # ------------------------------------------------------------------ model
    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised inputs ``E x B x D`` (or ``B x D``) -> normalised ``mean, logvar``, each ``E x B``."""
        if x.ndim == 2:
            x = x.unsqueeze(0).expand(self.ensemble_size, -1, -1)
        h = x
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            h = layer(h)
            if i < last:
                h = torch.relu(h)
        mean, logvar = h[..., 0], h[..., 1]
        return mean, soft_bound(logvar, self.min_logvar, self.max_logvar)

    def nll(
        self, x: torch.Tensor, y: torch.Tensor, y_var: torch.Tensor | None = None, beta: float = 0.0
    ) -> torch.Tensor:
        """Per-member Gaussian NLL ``(E,)`` (mean over the batch, constant dropped) in normalised units.

        ``x`` ``E x B x D`` or ``B x D`` normalised, ``y`` ``E x B`` or ``B`` normalised. ``y_var``
        (same shape as ``y``, normalised units): when each target is the mean of samples with this
        variance (e.g. the outcome label's rollouts), the NLL is its expectation over those samples,
        ``0.5 (log s^2 + ((y - mu)^2 + y_var) / s^2)``, so the predicted variance learns their spread.
        ``beta`` > 0: the beta-NLL of Seitzer et al. (ICLR 2022), each sample's NLL weighted by its
        predicted variance ``s^(2 beta)`` held constant in the gradient; the plain NLL (``beta = 0``)
        scales the mean's gradient by ``1 / s^2``, so it neglects the mean where the variance is large
        (the risky candidates), ``beta = 1`` gives the mean the gradient of the squared error."""
        mean, logvar = self(x)
        return gaussian_nll(mean, logvar, y, y_var, beta)

    def bound_penalty(self) -> torch.Tensor:
        """``0.01 * (max_lv - min_lv)`` per member ``(E,)``; zero unless the bounds are learnable."""
        if not self.config.learn_logvar_bounds:
            return torch.zeros(self.ensemble_size)
        return 0.01 * (self.max_logvar - self.min_logvar).reshape(-1)

    @torch.inference_mode()
    def predict(self, features) -> tuple[np.ndarray, np.ndarray]:
        """Raw features ``(M, D)`` -> ``mu (E, M)``, ``var (E, M)`` float32 numpy, original target units."""
        x = torch.as_tensor(np.asarray(features, np.float32))
        if x.ndim != 2 or x.shape[1] != self.config.in_dim:
            raise ValueError(f"features must be (M, {self.config.in_dim}), got {tuple(x.shape)}")
        mean, logvar = self(self.normalize_inputs(x))
        mu = mean * self.target_std + self.target_mean
        var = torch.exp(logvar) * self.target_std**2
        return mu.numpy(), var.numpy()

    def numpy_predictor(self) -> NumpyPENN:
        """A torch-free *copy* of the current weights and scalers with the same ``predict`` (make a new
        one after changing the model)."""
        return NumpyPENN.from_model(self)


class NumpyPENN:
    """The trained ensemble as plain float32 numpy arrays: ``predict`` equals :meth:`PENN.predict`."""

    def __init__(self, weights, biases, min_lv, max_lv, in_mean, in_std, target_mean, target_std):
        self.weights = [np.ascontiguousarray(w, np.float32) for w in weights]  # (E, in, out)
        self.biases = [np.ascontiguousarray(b, np.float32) for b in biases]  # (E, 1, out)
        self.min_lv = np.asarray(min_lv, np.float32)  # (E, 1)
        self.max_lv = np.asarray(max_lv, np.float32)
        self.in_mean = np.asarray(in_mean, np.float32)
        self.inv_std = (1.0 / np.asarray(in_std, np.float32)).astype(np.float32)
        self.target_mean = np.float32(target_mean)
        self.target_std = np.float32(target_std)

    @classmethod
    def from_model(cls, model: PENN) -> NumpyPENN:
        with torch.no_grad():
            return cls(
                [layer.weight.detach().numpy().copy() for layer in model.layers],
                [layer.bias.detach().numpy().copy() for layer in model.layers],
                model.min_logvar.detach().numpy().copy(),
                model.max_logvar.detach().numpy().copy(),
                model.in_mean.numpy().copy(),
                model.in_std.numpy().copy(),
                float(model.target_mean),
                float(model.target_std),
            )

    def predict(self, features) -> tuple[np.ndarray, np.ndarray]:
        """Raw features ``(M, D)`` -> ``mu (E, M)``, ``var (E, M)`` float32, original target units."""
        h = (np.asarray(features, np.float32) - self.in_mean) * self.inv_std
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = np.matmul(h, w)  # (M, in) @ (E, in, out) -> (E, M, out), then E x M x out
            h += b
            if i < last:
                np.maximum(h, 0, out=h)
        mean, logvar = h[..., 0], h[..., 1]
        logvar = self.max_lv - np.logaddexp(0, self.max_lv - logvar)
        logvar = self.min_lv + np.logaddexp(0, logvar - self.min_lv)
        mu = mean * self.target_std + self.target_mean
        var = np.exp(logvar) * self.target_std**2
        return mu.astype(np.float32, copy=False), var.astype(np.float32, copy=False)


# ---------------------------------------------------------------------- checkpoints
def save_checkpoint(path, model: PENN, header: dict | None = None, *, schema: dict | None = None) -> Path:
    """Write ``model`` and a JSON header atomically; returns the path. ``header`` adds keys (training
    config, summary, thresholds); ``schema`` defaults to :data:`~lrmpc.learning.features.FEATURE_SCHEMA`."""
    from lrmpc import __version__
    from lrmpc.io import write_atomic

    schema = dict(schema if schema is not None else FEATURE_SCHEMA)
    if schema["dim"] != model.config.in_dim:
        raise CheckpointError(f"model input dim {model.config.in_dim} != feature schema dim {schema['dim']}")
    head = dict(header or {})
    head.update(
        format=CHECKPOINT_FORMAT,
        format_version=CHECKPOINT_FORMAT_VERSION,
        feature_schema=schema,
        architecture=dataclasses.asdict(model.config),
        package_version=__version__,
        torch_version=torch.__version__,
    )
    state = {k: v.detach().clone().contiguous() for k, v in model.state_dict().items()}
    blob = {"header": json.dumps(head), "state_dict": state}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, lambda f: torch.save(blob, f))


def load_checkpoint(path, expect_schema: dict | None = FEATURE_SCHEMA) -> tuple[PENN, dict]:
    """Load ``(model, header)``; the model is in eval mode without gradients.

    Refuses (with :class:`CheckpointError`) files that are not plain tensors and data (``torch.load``
    with ``weights_only=True``), corrupt files, other formats, another feature schema (unless
    ``expect_schema=None``) and weights that do not fit the architecture in the header.
    """
    path = Path(path)

    def fail(why: str):
        raise CheckpointError(f"{path}: {why}")

    if not path.is_file():
        fail("no such file")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        fail(f"refused: the file holds objects other than tensors and plain data ({first})")
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        fail(f"corrupt or truncated checkpoint ({type(exc).__name__}: {exc})")
    if (
        not isinstance(blob, dict)
        or not isinstance(blob.get("header"), str)
        or not isinstance(blob.get("state_dict"), dict)
    ):
        fail("not an lrmpc PENN checkpoint (expected a dict with 'header' and 'state_dict')")
    try:
        header = json.loads(blob["header"])
    except json.JSONDecodeError as exc:
        fail(f"header is not valid JSON ({exc})")
    if not isinstance(header, dict) or header.get("format") != CHECKPOINT_FORMAT:
        fail(f"not an lrmpc PENN checkpoint (format {header.get('format') if isinstance(header, dict) else None!r})")
    if header.get("format_version") != CHECKPOINT_FORMAT_VERSION:
        fail(
            f"checkpoint format version {header.get('format_version')!r}, this lrmpc reads {CHECKPOINT_FORMAT_VERSION}"
        )
    if expect_schema is not None:
        why = compatible_schema_mismatch(header.get("feature_schema"), expect_schema)
        if why is not None:
            fail(
                f"{why} (the model was trained on other features: re-collect the data with lrmpc collect "
                "and retrain it with lrmpc train-risk)"
            )
    try:
        config = PENNConfig(**header["architecture"])
    except (KeyError, TypeError, ValueError) as exc:
        fail(f"invalid architecture in the header ({exc})")
    model = PENN(config)
    try:
        model.load_state_dict(blob["state_dict"], strict=True)
    except RuntimeError as exc:
        detail = " ".join(str(exc).split())[:300]
        fail(f"weights do not match the architecture {dataclasses.asdict(config)} ({detail})")
    model.eval()
    model.requires_grad_(False)
    return model, header
