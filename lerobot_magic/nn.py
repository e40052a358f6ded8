"""Small network building blocks shared by the Learner and the Teacher."""

from __future__ import annotations

from contextlib import contextmanager

from torch import nn


def mlp(in_dim: int, hidden_dim: int, out_dim: int, num_layers: int = 2, spectral_norm: bool = False,
        layer_norm: bool = False) -> nn.Sequential:
    """`num_layers` hidden layers of SiLU. spectral_norm wraps every Linear (Miyato et al. 2018), which
    bounds the network's Lipschitz constant: Proposition 1 needs this for the EBM head."""
    wrap = nn.utils.parametrizations.spectral_norm if spectral_norm else (lambda m: m)
    layers: list[nn.Module] = []
    d = in_dim
    for _ in range(num_layers):
        layers.append(wrap(nn.Linear(d, hidden_dim)))
        if layer_norm:
            layers.append(nn.LayerNorm(hidden_dim))
        layers.append(nn.SiLU())
        d = hidden_dim
    layers.append(wrap(nn.Linear(d, out_dim)))
    return nn.Sequential(*layers)


@contextmanager
def frozen(module: nn.Module):
    """Gradients flow through `module` to its inputs but not into its weights (an actor's -Q term must
    move the actor, not raise the critic); the previous requires_grad flags come back afterwards."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield module
    finally:
        for p in params:
            p.requires_grad_(True)
