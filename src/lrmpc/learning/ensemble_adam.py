"""Adam over the stacked parameters of an ensemble, each member its own learning rate, moments and
step count (:mod:`lrmpc.learning.train` explains why the members stay independent)."""

from __future__ import annotations

import torch


class EnsembleAdam:
    """Adam for stacked ensemble parameters (leading dimension = member), one learning rate per member.

    ``step(active)`` updates only the members where ``active`` ``(E,)`` is True; a frozen member's
    parameters, moments and step count do not change. With one member and all steps active this is
    ``torch.optim.Adam`` (no weight decay, no amsgrad).
    """

    def __init__(self, params, ensemble_size: int, lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params = [p for p in params if p.requires_grad]
        for p in self.params:
            if p.ndim < 1 or p.shape[0] != ensemble_size:
                raise ValueError(f"parameter of shape {tuple(p.shape)} has no leading ensemble dimension")
        self.ensemble_size = ensemble_size
        self.lr = [float(lr)] * ensemble_size
        self.betas = betas
        self.eps = eps
        self.steps = torch.zeros(ensemble_size, dtype=torch.float64)
        self.exp_avg = [torch.zeros_like(p) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in self.params]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self, active: torch.Tensor | None = None) -> None:
        e = self.ensemble_size
        active = torch.ones(e, dtype=torch.bool) if active is None else active.to(torch.bool)
        self.steps += active.to(torch.float64)
        b1, b2 = self.betas
        t = torch.clamp(self.steps, min=1.0)
        on = active.to(torch.float64)
        # per member: step size lr / (1 - b1^t) (0 when frozen), sqrt(1 - b2^t), moment weights
        step_size = torch.tensor(self.lr, dtype=torch.float64) / (1.0 - b1**t) * on
        bc2_sqrt = torch.sqrt(1.0 - b2**t)
        w1 = (1.0 - b1) * on  # exp_avg.lerp_(grad, 1 - b1), as torch.optim.Adam
        keep2 = torch.where(active, torch.tensor(b2, dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64))
        w2 = (1.0 - b2) * on
        for p, m, v in zip(self.params, self.exp_avg, self.exp_avg_sq):
            if p.grad is None:
                continue
            shape = (e,) + (1,) * (p.ndim - 1)

            def per(x, p=p, shape=shape):
                return x.to(p.dtype).view(shape)

            g = p.grad
            m.lerp_(g, per(w1))
            v.mul_(per(keep2)).add_(g * g * per(w2))
            denom = (v.sqrt() / per(bc2_sqrt)).add_(self.eps)
            p.sub_(per(step_size) * m / denom)
