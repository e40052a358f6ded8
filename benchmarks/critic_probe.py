"""What makes grad_g Q_task informative? Fresh task critics trained on a finished game's replay (issue 10).

    .venv/bin/python benchmarks/critic_probe.py --games='[outputs/frames/tune/A1_dec_u2,outputs/frames/tune/A1_frames_u2]' \\
        --heldout_root=outputs/datasets/pickcube_200 --heldout_repo_id=local/pickcube_200 --heldout_from=100

The agreement coupling compares the Teacher's direction with grad_g Q_task, and so far that gradient has had
cosine about 0 with the expert's direction on the Learner's states (DESIGN.md): the coupling then compares the
Teacher with noise. This probe separates the critic from the game. It loads a game's last checkpoint (its
policy frozen, and both replay buffers: D_E and the online rows), trains fresh twin Q_task critics by TD on the
game's own batch mix (`demo_fraction` from D_E, the rest online; g' from the frozen acting Brain, time-outs
ending the value as the game's default), and after each of `updates` asks, on states of held-out expert demos
(episodes `heldout_from`... of `heldout_root`, never in D_E):
  cos_position   cos(grad_x Q_task(s, g_L), x_E - x_L): does the gradient at the Learner's own subgoal g_L
                 point at the expert's subgoal position? (0 for an uninformative critic)
  cos_tangent    the same in the 7-D tangent chart (translation, rotation, gripper; segments.tangent_covector)
  ranks_expert   Q_task(s, g_E) > Q_task(s, g_L)
each over all held-out states and over those "off plan" (|x_E - x_L| > 2 cm). Critic inputs:
  eye            (s, g), as the game's critics (s the Eye's features)
  eye+frames     (s, g, g's position relative to every object and goal of the task): the subgoal in the scene's
                 frames, so that "close the hand 3 cm from the cube" is one input, not a difference the MLP must
                 learn from a few hundred rows
Writes docs/results/<name>.json.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor, nn
from tqdm import tqdm

from lerobot_magic.scripts.cli import parse_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class CriticProbeConfig:
    games: list[str] = field(default_factory=list)  # finished magic-finetune output dirs
    heldout_root: Path | None = None
    heldout_repo_id: str = "local/pickcube_200"
    heldout_from: int = 100  # held-out episodes start here
    inputs: list[str] = field(default_factory=lambda: ["eye", "eye+frames"])
    updates: list[int] = field(default_factory=lambda: [1250, 5000, 20000])
    batch_size: int = 128
    lr: float = 3e-4
    seeds: list[int] = field(default_factory=lambda: [0, 1])
    num_threads: int = 1
    output_dir: Path = REPO_ROOT / "docs" / "results"
    name: str = "critic_probe"
    progress: bool = True


def anchors_of(policy, obs: dict[str, Tensor]) -> Tensor:
    """(B, K, 3): every positional object or goal of the task's layout relative to the TCP, in the segment
    encoding's units (a subgoal's position minus one of these is the subgoal relative to that object)."""
    from lerobot_magic.envs.maniskill import ENV_STATE_KINDS, OBS_ENV_STATE, OBS_TCP_POSE
    from lerobot_magic.observation import POSITIONAL

    tcp, env_state = obs[OBS_TCP_POSE][:, :3], obs[OBS_ENV_STATE]
    out, col = [], 0
    for _, kind in policy.env_state_layout:
        if kind in POSITIONAL:
            out.append((env_state[:, col : col + 3] - tcp) / policy.config.position_scale)
        col += ENV_STATE_KINDS[kind]
    return torch.stack(out, 1)


class ProbeCritic(nn.Module):
    """A twin Q_task over (s, g), or over (s, g, g - anchors) with `frames`."""

    def __init__(self, state_dim: int, num_anchors: int, hidden_dim: int, frames: bool):
        super().__init__()
        from lerobot_magic.learner.critics import TwinQ

        self.frames = frames
        self.twin = TwinQ(state_dim + (3 * num_anchors if frames else 0), hidden_dim)

    def forward(self, s: Tensor, anchors: Tensor, g: Tensor) -> Tensor:
        if self.frames:
            s = torch.cat([s, (g[:, None, :3] - anchors).flatten(1)], -1)
        return self.twin(s, g)


def probe_game(cfg: CriticProbeConfig, game_dir: Path, heldout: dict) -> dict:
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_magic import se3
    from lerobot_magic.game.checkpoint import load_game_state
    from lerobot_magic.game.config import GameConfig
    from lerobot_magic.game.players import Players
    from lerobot_magic.learner.objective import SegmentBatch, bootstrap_discount
    from lerobot_magic.segments import canonical_subgoal, tangent_covector
    from lerobot_policy_magic import MagicPolicy

    ckpt = game_dir / "checkpoints" / "last"
    model_dir = ckpt / "pretrained_model"
    policy = MagicPolicy.from_pretrained(str(model_dir)).eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(model_dir))
    saved = load_game_state(ckpt)
    game_cfg = saved["config"]
    players = Players(policy, pre, GameConfig(teacher="none"))  # for its observation pipeline (policy_obs)

    def rows_of(state: dict) -> dict:
        return {k: v[: state["size"]] for k, v in state["storage"].items()}

    def encoded(rows: dict) -> dict:
        batch = SegmentBatch.from_replay(rows, players.policy_obs, timeout_bootstraps=game_cfg["timeout_bootstraps"])
        with torch.no_grad():
            s, s_next = policy.encode(batch.obs), policy.encode(batch.next_obs)
            g_next = policy.choose_subgoal(s_next)
        return {"s": s, "s_next": s_next, "anchors": anchors_of(policy, batch.obs),
                "anchors_next": anchors_of(policy, batch.next_obs), "g": canonical_subgoal(batch.subgoal),
                "g_next": g_next, "reward": batch.reward,
                "discount": bootstrap_discount(batch.num_steps, batch.terminated, policy.config.gamma)}

    expert, online = encoded(rows_of(saved["expert_buffer"])), encoded(rows_of(saved["online"]))
    held = encoded(heldout)
    with torch.no_grad():
        g_learner = policy.choose_subgoal(held["s"])
    g_expert = held["g"]
    to_expert = g_expert[:, :3] - g_learner[:, :3]
    R_l, R_e = (se3.rotation_6d_to_matrix(g[:, 3:9]) for g in (g_learner, g_expert))
    tangent_to_expert = torch.cat([to_expert, se3.matrix_to_axis_angle(R_l.transpose(-1, -2) @ R_e),
                                   g_expert[:, 9:10] - g_learner[:, 9:10]], -1)
    off_plan = to_expert.norm(dim=-1) * policy.config.position_scale > 0.02
    n_demo = int(round(cfg.batch_size * game_cfg["demo_fraction"]))
    result = {"game": str(game_dir), "online_rows": game_cfg.get("online_rows", "decisions"),
              "expert_rows": len(expert["reward"]), "online_rows_stored": len(online["reward"]),
              "heldout_states": len(g_expert), "off_plan_states": int(off_plan.sum()),
              "learner_subgoal_error_m_median": float(to_expert.norm(dim=-1).median() * policy.config.position_scale),
              "runs": {}}

    def evaluate(critic: ProbeCritic) -> dict:
        g = g_learner.detach().requires_grad_(True)
        with torch.enable_grad():
            q = critic(held["s"], held["anchors"], g).min(0).values
            (grad,) = torch.autograd.grad(q.sum(), g)
        with torch.no_grad():
            q_expert = critic(held["s"], held["anchors"], g_expert).min(0).values
        cos_pos = torch.nn.functional.cosine_similarity(grad[:, :3], to_expert, dim=-1, eps=1e-12)
        cos_tan = torch.nn.functional.cosine_similarity(tangent_covector(g_learner, grad), tangent_to_expert, dim=-1,
                                                        eps=1e-12)
        ranks = (q_expert > q.detach()).float()
        out = {}
        for part, mask in (("all", torch.ones_like(off_plan)), ("off_plan", off_plan)):
            out[part] = {"cos_position": round(float(cos_pos[mask].mean()), 4),
                         "cos_tangent": round(float(cos_tan[mask].mean()), 4),
                         "ranks_expert": round(float(ranks[mask].mean()), 4)}
        return out

    for inputs in cfg.inputs:
        for seed in cfg.seeds:
            torch.manual_seed(seed)
            gen = torch.Generator().manual_seed(seed)
            critic = ProbeCritic(expert["s"].shape[-1], held["anchors"].shape[1], policy.config.hidden_dim,
                                 frames=inputs == "eye+frames")
            target = ProbeCritic(expert["s"].shape[-1], held["anchors"].shape[1], policy.config.hidden_dim,
                                 frames=inputs == "eye+frames")
            target.load_state_dict(critic.state_dict())
            target.requires_grad_(False)
            opt = torch.optim.AdamW(critic.parameters(), lr=cfg.lr)
            curve, done, started = [], 0, time.time()
            for stop in tqdm(sorted(cfg.updates), desc=f"{game_dir.name} {inputs} seed {seed}", disable=not cfg.progress):
                for _ in range(stop - done):
                    parts = [(expert, torch.randint(0, len(expert["reward"]), (n_demo,), generator=gen)),
                             (online, torch.randint(0, len(online["reward"]), (cfg.batch_size - n_demo,), generator=gen))]
                    b = {k: torch.cat([src[k][idx] for src, idx in parts]) for k in expert}
                    with torch.no_grad():
                        y = b["reward"] + b["discount"] * target(b["s_next"], b["anchors_next"], b["g_next"]).min(0).values
                    q = critic(b["s"], b["anchors"], b["g"])
                    loss = (q - y[None]).pow(2).mean(1).sum()
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    with torch.no_grad():
                        for p, p_t in zip(critic.parameters(), target.parameters()):
                            p_t.lerp_(p, policy.config.target_tau)
                done = stop
                curve.append({"updates": stop, "td_loss": round(loss.item(), 5), **evaluate(critic)})
            result["runs"][f"{inputs} seed {seed}"] = {"inputs": inputs, "seed": seed, "curve": curve,
                                                       "train_s": round(time.time() - started, 1)}
            print(json.dumps({"game": game_dir.name, "inputs": inputs, "seed": seed, "last": curve[-1]}), flush=True)
    return result


def heldout_rows(cfg: CriticProbeConfig, policy_config) -> dict:
    """Every frame of the held-out episodes as a segment row (the demos' own frame_transitions)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_magic.data.recorder import NEXT_SUCCESS
    from lerobot_magic.envs.maniskill import ACTION
    from lerobot_magic.game.replay import frame_transitions
    from lerobot_magic.runtime import video_backend

    c = policy_config
    dataset = LeRobotDataset(cfg.heldout_repo_id, root=cfg.heldout_root, video_backend=video_backend())
    columns = dataset.hf_dataset.with_format("torch")[:]
    episodes = columns["episode_index"].reshape(-1)
    keep = episodes >= cfg.heldout_from
    if not keep.any():
        raise ValueError(f"--heldout_from={cfg.heldout_from}: {str(cfg.heldout_root)!r} has episodes up to "
                         f"{int(episodes.max())}")
    obs_keys = ["observation.state", "observation.tcp_pose", "observation.environment_state"]
    obs = {k: columns[k][keep].float() for k in obs_keys}
    return frame_transitions(obs, columns[ACTION][keep], columns[NEXT_SUCCESS][keep], episodes[keep], c.horizon,
                             c.time_shift, c.gamma, c.position_scale, c.n_action_steps)


def main() -> None:
    from lerobot_policy_magic import MagicPolicy

    cfg = parse_config(CriticProbeConfig, "benchmarks/critic_probe.py")
    if not cfg.games or cfg.heldout_root is None:
        raise SystemExit("--games and --heldout_root are required")
    torch.set_num_threads(cfg.num_threads)
    first = MagicPolicy.from_pretrained(str(Path(cfg.games[0]) / "checkpoints" / "last" / "pretrained_model"))
    heldout = heldout_rows(cfg, first.config)
    out = {"what": __doc__.split("\n\n")[0].strip(), "config": json.loads(json.dumps(vars(cfg), default=str)),
           "machine": "2 CPU cores, no GPU", "games": [probe_game(cfg, Path(g), heldout) for g in cfg.games]}
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    path = cfg.output_dir / f"{cfg.name}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2))
    tmp.replace(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
