"""Eye (phi): observations -> state features s_t.

Backbones:
- "state": an MLP over proprioception, TCP pose and object state (privileged sim state).
- "cnn":   a small conv net trained from scratch, shared across camera views, plus proprioception.
- "vc1":   the VC-1 ViT-B/16 (frozen by default), shared across views, plus proprioception.
Every backbone fuses proprioception (observation.state + observation.tcp_pose): the Muscle needs to
know where the hand is even when the scene comes from pixels.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic.learner.vc1 import VC1, load_vc1_weights
from lerobot_magic.nn import mlp


class ConvEncoder(nn.Module):
    """Four stride-2 convs and a spatial softmax-free global pool: small enough for CPU training."""

    def __init__(self, out_dim: int, channels: int = 32):
        super().__init__()
        c = channels
        self.net = nn.Sequential(
            nn.Conv2d(3, c, 5, stride=2, padding=2), nn.GroupNorm(4, c), nn.SiLU(),
            nn.Conv2d(c, c, 3, stride=2, padding=1), nn.GroupNorm(4, c), nn.SiLU(),
            nn.Conv2d(c, 2 * c, 3, stride=2, padding=1), nn.GroupNorm(4, 2 * c), nn.SiLU(),
            nn.Conv2d(2 * c, 2 * c, 3, stride=2, padding=1), nn.GroupNorm(4, 2 * c), nn.SiLU(),
            nn.AdaptiveAvgPool2d(4), nn.Flatten(), nn.Linear(2 * c * 16, out_dim),
        )

    def forward(self, images: Tensor) -> Tensor:
        return self.net(images * 2 - 1)


class Eye(nn.Module):
    def __init__(
        self,
        backbone: str,
        proprio_dim: int,
        env_state_dim: int,
        image_keys: list[str],
        feature_dim: int,
        hidden_dim: int,
        vc1_kwargs: dict | None = None,
        vc1_weights: str | None = None,
        vc1_freeze: bool = True,
    ):
        super().__init__()
        if backbone not in ("state", "cnn", "vc1"):
            raise ValueError(f"Eye backbone must be 'state', 'cnn' or 'vc1'; got {backbone!r}")
        if backbone != "state" and not image_keys:
            raise ValueError(f"Eye backbone {backbone!r} needs camera features (observation.images.*); none given")
        self.backbone = backbone
        self.image_keys = list(image_keys) if backbone != "state" else []
        self.use_env_state = env_state_dim > 0
        self.vc1_freeze = vc1_freeze
        view_dim = 0
        if backbone == "cnn":
            view_dim = feature_dim
            self.visual = ConvEncoder(view_dim)
        elif backbone == "vc1":
            self.visual = VC1(**(vc1_kwargs or {}))
            if vc1_weights:
                load_vc1_weights(self.visual, vc1_weights)
            if vc1_freeze:
                self.visual.requires_grad_(False)
            view_dim = self.visual.embed_dim
        in_dim = proprio_dim + env_state_dim + view_dim * len(self.image_keys)
        self.fuse = mlp(in_dim, hidden_dim, feature_dim, num_layers=2, layer_norm=True)
        self.feature_dim = feature_dim

    def train(self, mode: bool = True):
        super().train(mode)
        if self.backbone == "vc1" and self.vc1_freeze:
            self.visual.eval()  # frozen pretrained encoder: keep it deterministic
        return self

    def forward(self, proprio: Tensor, env_state: Tensor | None, images: dict[str, Tensor]) -> Tensor:
        parts = [proprio]
        if self.use_env_state:
            if env_state is None:
                raise KeyError("Eye was built with observation.environment_state but the batch lacks it")
            parts.append(env_state)
        for key in self.image_keys:
            if key not in images:
                raise KeyError(f"Eye expects camera {key!r}; batch has {sorted(images)}")
            if self.backbone == "vc1" and self.vc1_freeze:
                with torch.no_grad():
                    parts.append(self.visual(images[key]))
            else:
                parts.append(self.visual(images[key]))
        return self.fuse(torch.cat(parts, dim=-1))
