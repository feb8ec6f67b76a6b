"""The student network: a causal Transformer over H frames of input, conditioned on the object's geometry feature,
with two heads (paper eq. 7).

    net = StudentNet(feature_size(dof, K), dof + 6, K, cfg.model)
    q_res, c_logit = net(x, g)     # x (B, H, F) raw features, g (B, 32) -> (B, H, dof + 6), (B, H, K)

Each token is ``Linear(features) + Linear(g^o) + position``; attention is causal, so the output at position i
depends only on frames <= i. The joint head predicts the residual ``target - reference`` (the teacher's targets
minus the plain reference in the same frame), normalised by training statistics held as buffers, so the module is
self-contained for export (TorchScript, ONNX): raw features in, raw residuals out. Windows that begin before a
stream's first frame repeat that frame, in training as at run time.
"""

from __future__ import annotations

import torch
from torch import nn

from t2r_toolkit.distill.config import ModelConfig


class StudentNet(nn.Module):
    def __init__(self, features: int, outputs: int, regions: int, cfg: ModelConfig):
        super().__init__()
        W, H = cfg.width, cfg.history
        self.history, self.outputs, self.regions = H, outputs, regions
        self.embed = nn.Linear(features, W)
        self.geometry = nn.Linear(cfg.geometry_dim, W)
        self.position = nn.Parameter(0.02 * torch.randn(H, W))
        layer = nn.TransformerEncoderLayer(W, cfg.heads, cfg.feedforward, cfg.dropout, batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(W)
        self.q_head = nn.Linear(W, outputs)
        self.c_head = nn.Linear(W, regions)
        self.register_buffer("mask", nn.Transformer.generate_square_subsequent_mask(H))
        for name, size in (("x_mean", features), ("x_std", features), ("y_mean", outputs), ("y_std", outputs)):
            self.register_buffer(name, torch.zeros(size) if "mean" in name else torch.ones(size))

    def set_statistics(self, x_mean, x_std, y_mean, y_std) -> None:
        """Input and residual normalisation from the training split (std floored so constant inputs stay 0)."""
        for name, value in (("x_mean", x_mean), ("x_std", x_std), ("y_mean", y_mean), ("y_std", y_std)):
            value = torch.as_tensor(value, dtype=torch.float32)
            if "std" in name:
                value = value.clamp_min(1e-3)
            getattr(self, name).copy_(value)

    def forward(self, x: torch.Tensor, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` (B, n, F) raw features, n <= H; ``g`` (B, geometry_dim) -> residuals (B, n, outputs) in raw units
        and contact logits (B, n, K)."""
        n = x.shape[1]
        h = self.embed((x - self.x_mean) / self.x_std) + self.geometry(g)[:, None, :] + self.position[:n]
        h = self.norm(self.encoder(h, mask=self.mask[:n, :n], is_causal=True))
        return self.q_head(h) * self.y_std + self.y_mean, self.c_head(h)

    def normalised_residual(self, residual: torch.Tensor) -> torch.Tensor:
        return (residual - self.y_mean) / self.y_std
