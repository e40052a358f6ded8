"""How well a short Muscle unroll stands in for the full one in the coupling's VJP.

    .venv/bin/python benchmarks/coupling_vjp.py --checkpoint=<pretrained_model> --dataset_root=<demos>

For 256 demo states of a trained checkpoint, v_T = J^T v~_T is computed through the Muscle's full
sampler (muscle_flow_steps) and through n = 1, 2, 3, 5 steps (`--policy.coupling_flow_steps`), with
the same noise; reported: the cosine between the two and the change in beta_t = max(0, cos(grad_g
Q_task, v_T)). Writes `<results_dir>/coupling_vjp.json`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class VJPConfig:
    checkpoint: Path = Path("outputs/peers/magic_s0/checkpoints/last/pretrained_model")
    dataset_root: Path = Path("outputs/datasets/pickcube_200")
    num_samples: int = 256
    seed: int = 0
    results_dir: Path = REPO_ROOT / "docs" / "results"


def main() -> None:
    cfg = parse_config(VJPConfig, "benchmarks/coupling_vjp.py")
    save_config(cfg, Path("outputs/benchmarks") / "coupling_vjp_config.json")
    import lerobot_policy_magic  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    from lerobot_magic.data.in_memory import InMemoryBatches, load_dataset
    from lerobot_magic.segments import actions_to_segment, subgoal_of

    torch.manual_seed(cfg.seed)
    policy = MagicPolicy.from_pretrained(cfg.checkpoint)
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(cfg.checkpoint))
    c = policy.config
    delta = {k: c.observation_delta_indices for k in c.input_features}
    delta.update({"action": c.action_delta_indices, "next.reward": c.reward_delta_indices})
    batch = InMemoryBatches(load_dataset(cfg.dataset_root), delta, pre).sample(
        cfg.num_samples, torch.Generator().manual_seed(cfg.seed))
    obs = policy._at_time(batch, 0)
    tcp = obs["observation.tcp_pose"]
    s = policy.encode(obs)
    g = subgoal_of(actions_to_segment(batch["action"][:, : c.horizon], tcp, c.position_scale))
    teacher_obs = policy.teacher_obs_of(obs)
    noise = policy.muscle.draw_noise(s)
    direction = lambda tau: policy.teacher.direction(teacher_obs, tau)  # noqa: E731
    grad_q = policy.critic.task_value_gradient(s, g)
    v_full, _ = policy.muscle.pullback(s, g, tcp, direction, noise=noise)
    beta_full = torch.nn.functional.cosine_similarity(grad_q, v_full, dim=-1).clamp_min(0)
    rows = []
    for n in (1, 2, 3, 5):
        v_n, _ = policy.muscle.pullback(s, g, tcp, direction, noise=noise, num_steps=n)
        cos = torch.nn.functional.cosine_similarity(v_n, v_full, dim=-1)
        beta_n = torch.nn.functional.cosine_similarity(grad_q, v_n, dim=-1).clamp_min(0)
        rows.append({"steps": n, "cos_median": cos.median().item(), "cos_mean": cos.mean().item(),
                     "cos_p05": cos.quantile(0.05).item(), "beta_abs_diff_mean": (beta_n - beta_full).abs().mean().item()})
    result = {"checkpoint": str(cfg.checkpoint), "muscle_flow_steps": c.muscle_flow_steps,
              "beta_full_mean": beta_full.mean().item(), "num_samples": cfg.num_samples, "rows": rows}
    print(json.dumps(result, indent=2))
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    (cfg.results_dir / "coupling_vjp.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
