"""The VC-1 visual encoder (Majumdar et al. 2023): an MAE-pretrained ViT-B/16 at 224x224.

The module and parameter names follow the MAE / timm `VisionTransformer` that VC-1's checkpoints
were saved from (`patch_embed.proj`, `cls_token`, `pos_embed`, `blocks.<i>.attn.qkv`, `norm`, ...),
so an official checkpoint (`vc1_vitb.pth`, or the Hub repo `facebook/vc1-base`) loads with
`load_vc1_weights` without renaming. VC-1 uses the CLS token of the final LayerNorm as its embedding.
timm is not a dependency of this project; the ~80 lines below are the whole architecture.
"""

from __future__ import annotations

import os

import torch
from torch import Tensor, nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class PatchEmbed(nn.Module):
    def __init__(self, img_size: int, patch_size: int, embed_dim: int):
        super().__init__()
        self.num_patches = (img_size // patch_size) ** 2
        self.proj = nn.Conv2d(3, embed_dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: Tensor) -> Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor) -> Tensor:
        B, N, C = x.shape
        q, k, v = self.qkv(x).reshape(B, N, 3, self.num_heads, C // self.num_heads).permute(2, 0, 3, 1, 4)
        x = nn.functional.scaled_dot_product_attention(q, k, v)
        return self.proj(x.transpose(1, 2).reshape(B, N, C))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1, self.act, self.fc2 = nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    def __init__(self, dim: int, num_heads: int, mlp_ratio: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, num_heads)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(self, x: Tensor) -> Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class VC1(nn.Module):
    """Defaults are VC-1 Base (ViT-B/16); tests build the same architecture with tiny sizes."""

    def __init__(self, img_size: int = 224, patch_size: int = 16, embed_dim: int = 768, depth: int = 12,
                 num_heads: int = 12, mlp_ratio: float = 4.0):
        super().__init__()
        if img_size % patch_size:
            raise ValueError(f"img_size {img_size} must be a multiple of patch_size {patch_size}")
        self.img_size, self.embed_dim = img_size, embed_dim
        self.patch_embed = PatchEmbed(img_size, patch_size, embed_dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, embed_dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, self.patch_embed.num_patches + 1, embed_dim))
        self.blocks = nn.ModuleList([Block(embed_dim, num_heads, mlp_ratio) for _ in range(depth)])
        self.norm = nn.LayerNorm(embed_dim, eps=1e-6)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.trunc_normal_(self.cls_token, std=0.02)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: Tensor) -> Tensor:
        """images (B, 3, H, W) float in [0, 1] -> CLS embedding (B, embed_dim)."""
        x = nn.functional.interpolate(images, size=(self.img_size, self.img_size), mode="bilinear",
                                      align_corners=False, antialias=True)
        x = self.patch_embed((x - self.mean) / self.std)
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], dim=1) + self.pos_embed
        for block in self.blocks:
            x = block(x)
        return self.norm(x)[:, 0]


def load_vc1_weights(model: VC1, path_or_repo: str, filename: str = "pytorch_model.bin") -> None:
    """Load VC-1 weights from a local file or a Hub repo id (downloaded with huggingface_hub).

    Accepts the layouts VC-1 checkpoints come in: {"model": sd}, {"state_dict": sd} or sd itself, with
    optional "module."/"backbone." prefixes. The MAE decoder and head are ignored; a missing encoder
    key is an error naming the key.
    """
    if os.path.exists(path_or_repo):
        path = path_or_repo
    else:
        from huggingface_hub import hf_hub_download

        path = hf_hub_download(repo_id=path_or_repo, filename=filename)
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    state = ckpt.get("model", ckpt.get("state_dict", ckpt)) if isinstance(ckpt, dict) else ckpt
    cleaned = {}
    for key, value in state.items():
        for prefix in ("module.", "backbone.", "encoder."):
            key = key.removeprefix(prefix)
        cleaned[key] = value
    wanted = model.state_dict()
    missing = [k for k in wanted if k not in cleaned]
    if missing:
        raise KeyError(f"VC-1 checkpoint {path} lacks encoder keys, e.g. {missing[:3]} ({len(missing)} missing)")
    for k in wanted:
        if cleaned[k].shape != wanted[k].shape:
            raise ValueError(f"VC-1 checkpoint {path}: {k} has shape {tuple(cleaned[k].shape)}, "
                             f"the model expects {tuple(wanted[k].shape)}")
    model.load_state_dict({k: cleaned[k] for k in wanted})
