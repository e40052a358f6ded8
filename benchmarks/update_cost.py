"""What one offline MAGIC update costs beside a plain SAC update of the same widths, timed in one run.

    .venv/bin/python benchmarks/update_cost.py --batch_size=256 --repeats=30

MAGIC: `MagicPolicy.forward` + backward + optimiser step + `update()` on in-memory batches of the
shipped PickCube demos, with the coupling on (past its warm-up). SAC: CleanRL's continuous SAC
update (Gaussian tanh actor, twin Q with Polyak targets, learned entropy temperature), with MAGIC's
observation width as input, its 10-D subgoal as action and the same hidden width and depth (3 x 256).
The two are timed alternately, so machine load hits both alike; the figure is the ratio of medians.
The coupling's share is the time of `objective.coupling_weights` (the Muscle VJP, the Teacher direction,
grad_g Q_task from the TD loss's own Q_task pass) inside MAGIC's forward; `terms_ms` times each term of
the update the same way (R_T inside the critic term, the coupling inside it too), so the rest of the
ratio can be read off. Beside the times, the floating-point operations of one update of
each (torch's FlopCounterMode: matrix products, forward and backward) and their trainable parameters:
the work a ratio of times cannot go below on any machine. Writes `<results_dir>/<name>.json`.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

import lerobot_policy_magic  # noqa: F401
from lerobot_policy_magic import MagicConfig

from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class CostConfig:
    dataset_root: Path = REPO_ROOT / "datasets" / "pickcube_state"
    batch_size: int = 256
    repeats: int = 30
    warmup: int = 5
    num_threads: int = 2
    results_dir: Path = REPO_ROOT / "docs" / "results"
    name: str = "update_cost"  # results file stem
    fused_optimizer: bool = True  # MagicAdamWConfig.fused (false: torch's loop over parameter tensors)
    # MAGIC's config (the coupling is on from the first update); e.g. --policy.teacher_batch_size=64
    policy: MagicConfig = field(default_factory=lambda: MagicConfig(device="cpu", push_to_hub=False, warmup_steps=0))


def mlp(i, h, o, layers=3):
    mods, d = [], i
    for _ in range(layers):
        mods += [nn.Linear(d, h), nn.ReLU()]
        d = h
    return nn.Sequential(*mods, nn.Linear(d, o))


class SAC:
    """CleanRL sac_continuous_action.py's update, batch in, nothing else."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, layers: int):
        self.actor = mlp(obs_dim, hidden, 2 * act_dim, layers)
        self.qf1, self.qf2 = mlp(obs_dim + act_dim, hidden, 1, layers), mlp(obs_dim + act_dim, hidden, 1, layers)
        self.qf1_target, self.qf2_target = mlp(obs_dim + act_dim, hidden, 1, layers), mlp(obs_dim + act_dim, hidden, 1, layers)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.q_opt = torch.optim.Adam([*self.qf1.parameters(), *self.qf2.parameters()], lr=1e-3)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=1e-3)
        self.target_entropy = -act_dim

    def action(self, obs):
        mean, log_std = self.actor(obs).chunk(2, -1)
        std = log_std.clamp(-5, 2).exp()
        x = mean + std * torch.randn_like(mean)
        a = torch.tanh(x)
        log_prob = (torch.distributions.Normal(mean, std).log_prob(x) - torch.log(1 - a.pow(2) + 1e-6)).sum(-1)
        return a, log_prob

    def update(self, obs, act, rew, next_obs, done, gamma=0.99, tau=0.005):
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_a, next_logp = self.action(next_obs)
            x = torch.cat([next_obs, next_a], -1)
            min_q_next = torch.min(self.qf1_target(x), self.qf2_target(x)).squeeze(-1) - alpha * next_logp
            target = rew + gamma * (1 - done) * min_q_next
        x = torch.cat([obs, act], -1)
        qf_loss = (self.qf1(x).squeeze(-1) - target).pow(2).mean() + (self.qf2(x).squeeze(-1) - target).pow(2).mean()
        self.q_opt.zero_grad(); qf_loss.backward(); self.q_opt.step()
        a, logp = self.action(obs)
        x = torch.cat([obs, a], -1)
        actor_loss = (alpha * logp - torch.min(self.qf1(x), self.qf2(x)).squeeze(-1)).mean()
        self.actor_opt.zero_grad(); actor_loss.backward(); self.actor_opt.step()
        alpha_loss = (-self.log_alpha.exp() * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(); alpha_loss.backward(); self.alpha_opt.step()
        with torch.no_grad():
            for net, tgt in ((self.qf1, self.qf1_target), (self.qf2, self.qf2_target)):
                for p, p_t in zip(net.parameters(), tgt.parameters()):
                    p_t.lerp_(p, tau)


def count_flops(step) -> int:
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
        step()
    return int(sum(event.flops for event in prof.key_averages() if event.flops))


def main() -> None:
    cfg = parse_config(CostConfig, "benchmarks/update_cost.py")
    save_config(cfg, Path("outputs/benchmarks") / f"{cfg.name}_config.json")
    torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(0)
    cfg.policy.warmup_steps = 0  # the coupling decides from the first update: its full cost is timed
    cfg.policy.device, cfg.policy.push_to_hub = "cpu", False
    from lerobot_magic.scripts.train import TrainConfig, build

    policy, _, _, batches = build(TrainConfig(dataset_root=cfg.dataset_root, output_dir=Path("/tmp/unused"),
                                              policy=cfg.policy))
    policy.train()
    preset = policy.config.get_optimizer_preset()
    preset.fused = cfg.fused_optimizer
    optimizer = preset.build(policy.get_optim_params())
    c = policy.config
    obs_dim = policy.eye.fuse[0].in_features
    sac = SAC(obs_dim, 10, c.hidden_dim, c.num_layers)
    sac_batch = [torch.randn(cfg.batch_size, obs_dim), torch.rand(cfg.batch_size, 10) * 2 - 1,
                 torch.randn(cfg.batch_size), torch.randn(cfg.batch_size, obs_dim), torch.zeros(cfg.batch_size)]

    from lerobot_magic.learner import objective
    import lerobot_policy_magic.modeling_magic as modeling

    term_times: dict[str, list[float]] = {}

    def timed(module, name: str, label: str) -> None:
        original = getattr(module, name)

        def wrapper(*args, **kwargs):
            t = time.perf_counter()
            out = original(*args, **kwargs)
            term_times.setdefault(label, []).append(time.perf_counter() - t)
            return out

        setattr(module, name, wrapper)  # callers look these names up in their module at each call

    timed(objective, "coupling_weights", "coupling")
    for name in ("critic_loss", "actor_loss", "muscle_loss"):
        timed(objective, name, name)
    timed(modeling, "teacher_loss", "teacher_loss")

    def magic_step():
        loss, _ = policy.forward(batches.sample(cfg.batch_size))
        t = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        term_times.setdefault("backward", []).append(time.perf_counter() - t)
        t = time.perf_counter()
        optimizer.step()
        policy.update()
        term_times.setdefault("optimizer_step", []).append(time.perf_counter() - t)

    magic_t, sac_t = [], []
    for i in range(cfg.warmup + cfg.repeats):
        t = time.perf_counter(); magic_step(); dt_magic = time.perf_counter() - t
        t = time.perf_counter(); sac.update(*sac_batch); dt_sac = time.perf_counter() - t
        if i >= cfg.warmup:
            magic_t.append(dt_magic)
            sac_t.append(dt_sac)
    coupling = term_times["coupling"][cfg.warmup:]
    terms_ms = {k: round(statistics.median(v[cfg.warmup:cfg.warmup + cfg.repeats]) * 1000, 1) for k, v in term_times.items()}
    # The work itself, independent of the machine: floating-point operations of one update (matrix
    # products of forward and backward, as torch's profiler counts them; FlopCounterMode cannot watch
    # the coupling's autograd.grad) and the trainable parameters each update touches.
    magic_flops, sac_flops = count_flops(magic_step), count_flops(lambda: sac.update(*sac_batch))
    magic_params = sum(p.numel() for p in policy.parameters() if p.requires_grad)
    sac_params = sum(p.numel() for net in (sac.actor, sac.qf1, sac.qf2) for p in net.parameters())
    result = {
        "batch_size": cfg.batch_size, "num_threads": cfg.num_threads, "repeats": cfg.repeats,
        "hidden_dim": c.hidden_dim, "num_layers": c.num_layers, "obs_dim": obs_dim,
        "magic_ms": round(statistics.median(magic_t) * 1000, 1), "sac_ms": round(statistics.median(sac_t) * 1000, 1),
        "ratio": round(statistics.median(magic_t) / statistics.median(sac_t), 2),
        "coupling_ms": round(statistics.median(coupling) * 1000, 1),
        "coupling_share": round(statistics.median(coupling) / statistics.median(magic_t), 3),
        "terms_ms": terms_ms,
        "magic_gflop": round(magic_flops / 1e9, 3), "sac_gflop": round(sac_flops / 1e9, 3),
        "flop_ratio": round(magic_flops / sac_flops, 2),
        "magic_params": magic_params, "sac_params": sac_params,
        "teacher_batch_size": c.teacher_batch_size, "distill_batch_size": c.distill_batch_size,
        "coupling_flow_steps": c.coupling_flow_steps, "fused_optimizer": cfg.fused_optimizer,
        "muscle_flow_steps": c.muscle_flow_steps,
        "machine": f"{os.cpu_count()} CPU cores, no GPU",
        "command": "python benchmarks/update_cost.py " + " ".join(__import__("sys").argv[1:]),
    }
    print(json.dumps(result, indent=2))
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    (cfg.results_dir / f"{cfg.name}.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
