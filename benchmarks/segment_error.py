"""How well a MAGIC checkpoint reproduces the demos' segments, in centimetres.

    .venv/bin/python benchmarks/segment_error.py --checkpoint outputs/demo/train/checkpoints/last/pretrained_model

Samples `--num_samples` frames of a LeRobotDataset and reports, as mean TCP-target position errors:
  brain_subgoal_cm   the Brain's sampled subgoal vs the demo's (last pose of the demo segment)
  muscle_cm          the Muscle's segment given the demo's subgoal vs the demo segment
  policy_step_cm     Eye -> Brain -> Muscle -> actions vs the demo actions, per step of the segment
  gripper_agreement  fraction of steps whose open/closed command matches the demo
Writes the figures to `--output` (JSON) next to the command that produced them.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import torch

from lerobot_magic.scripts.cli import parse_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class SegmentErrorConfig:
    checkpoint: Path | None = None  # a MAGIC pretrained_model folder
    dataset_root: Path = REPO_ROOT / "datasets" / "pickcube_state"
    repo_id: str = "local/pickcube_state"
    num_samples: int = 256
    seed: int = 0
    output: Path | None = None  # results JSON (default: <checkpoint>/../segment_error.json)


def main() -> None:
    args = parse_config(SegmentErrorConfig, "benchmarks/segment_error.py")
    if args.checkpoint is None:
        raise SystemExit("benchmarks/segment_error.py: --checkpoint=<pretrained_model folder> is required")

    import lerobot_policy_magic  # noqa: F401
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot_magic.runtime import video_backend
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    from lerobot_magic.envs.maniskill import OBS_TCP_POSE
    from lerobot_magic.segments import actions_to_segment, subgoal_of

    policy = MagicPolicy.from_pretrained(args.checkpoint)
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=args.checkpoint)
    meta = LeRobotDatasetMetadata(args.repo_id, root=args.dataset_root)
    ds = LeRobotDataset(args.repo_id, root=args.dataset_root, video_backend=video_backend(), delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    loader = torch.utils.data.DataLoader(ds, batch_size=args.num_samples, shuffle=True,
                                         generator=torch.Generator().manual_seed(args.seed))
    batch = pre(next(iter(loader)))
    H, scale = policy.config.horizon, policy.config.position_scale
    obs = {k: v[:, 0] for k, v in batch.items() if k.startswith("observation.") and not k.endswith("_is_pad")}
    demo_actions = batch["action"][:, :H]
    tcp = obs[OBS_TCP_POSE]
    torch.manual_seed(args.seed)
    with torch.no_grad():
        s = policy.eye(*policy.eye_inputs(obs))
        tau_demo = actions_to_segment(demo_actions, tcp, scale)
        g_demo = subgoal_of(tau_demo)
        g = policy.brain.sample(s)
        tau_muscle = policy.muscle.sample(s, g_demo, tcp)
        actions = policy.predict_action_chunk(obs)
    step_err = (actions[..., :3] - demo_actions[..., :3]).norm(dim=-1).mean(0) * 100
    results = {
        "checkpoint": str(args.checkpoint),
        "num_samples": args.num_samples,
        "brain_subgoal_cm": ((g[:, :3] - g_demo[:, :3]).norm(dim=-1) * scale * 100).mean().item(),
        "muscle_cm": ((tau_muscle[..., :3] - tau_demo[..., :3]).norm(dim=-1) * scale * 100).mean().item(),
        "policy_step_cm": [round(x, 3) for x in step_err.tolist()],
        "gripper_agreement": ((actions[..., 6] >= 0) == (demo_actions[..., 6] >= 0)).float().mean().item(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    out = Path(args.output) if args.output else Path(args.checkpoint).parent / "segment_error.json"
    out.write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
