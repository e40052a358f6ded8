"""Is a Teacher trained on an imperfect teacher's demos measurably worse? (noisy-teacher experiments)

    .venv/bin/python benchmarks/teacher_quality.py --task=PickCube-v1 --num_demos=50 --steps=2000

For each teacher variant (experts/variants.py) the script collects `--num_demos` demos with
`magic-collect`'s machinery (seeds 0.., cached under `--work_dir`), trains the Teacher alone on them with
the policy's default configuration (same steps, batch and seeds for every variant), and scores it on
held-out *clean* expert demos (seeds from 100000) against the four structured negatives:

  ranking_accuracy  fraction of held-out expert segments the EBM scores above all four negatives
  win_<negative>    the same against each negative kind alone
  reward_gap        mean R_T(expert segment) - mean R_T(negative), clipped reward units
  fm_loss           the FM head's flow-matching loss on the held-out expert segments (lower: the
                    Teacher's direction field models the true expert better)

Every figure is the mean over `--train_seeds` training seeds, with the spread. Writes
`<name>.json` and `<name>.png` to `--output_dir`.

LIBERO-Object (issue 12): `--task=libero_object/<i>` takes the scripted stand-ins recorded by
`magic-collect --task=libero_object/<i> --num_demos=50 --variant=<v> --output=<work_dir>/task<i>_<v>` (collected
here when missing). LIBERO has 50 init states per task: a Teacher trains on the first `--num_demos` episodes of
a variant's dataset and is scored on the last `--test_demos` episodes of the clean one (held-out init states).
Segments come from `magic.tcp_pose` / `magic.ee_target`; the observation is the gripper's two qpos, the TCP and
the privileged object / basket state, in the representation of lerobot_magic/observation.py.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_magic.scripts.cli import parse_config, save_config
from lerobot_magic.envs.libero import libero_task_id

REPO_ROOT = Path(__file__).resolve().parents[1]
TEST_SEED = 100_000
LIBERO_INIT_STATES = 50  # per libero_object task
# observation.environment_state of a LIBERO-Object dataset (data/collect_libero.py): the object's pose, the basket.
LIBERO_LAYOUT = [("obj_pose", "pose"), ("basket_pos", "position")]
LIBERO_STATE_COLUMNS = [6, 7]  # the gripper's qpos: the TCP pose enters through tcp_pose, without axis-angle flips


def load_episodes(root: Path, repo_id: str, libero: bool = False) -> list[dict[str, np.ndarray]]:
    """Per episode: state (T, S), tcp_pose (T, 7), env_state (T, D), action (T, 7) as pd_ee_pose targets
    (LIBERO: derived from the state and LeRobot's delta commands by `convert_libero.ee_columns`, as
    `magic-convert libero_magic` derives them, whatever magic.* columns an older collection stored)."""
    from lerobot_magic.data.convert_libero import ee_columns
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_magic.runtime import video_backend

    table = LeRobotDataset(repo_id, root=root, video_backend=video_backend()).hf_dataset.with_format("numpy")
    episode = np.asarray(table["episode_index"]).reshape(-1)
    columns = {"state": np.stack(table["observation.state"]), "env_state": np.stack(table["observation.environment_state"]),
               "action": np.stack(table["action"])}
    if not libero:
        columns["tcp_pose"] = np.stack(table["observation.tcp_pose"])
    episodes = [{k: v[episode == e] for k, v in columns.items()} for e in np.unique(episode)]
    for ep in episodes if libero else ():
        ep["tcp_pose"], ep["action"] = ee_columns(ep["state"][:, :6], ep["action"])
    return episodes


class SegmentSampler:
    """(teacher obs, tau, tau_shifted) batches from whole episodes held in memory. Actions past an
    episode's end repeat its last action, as LeRobot pads delta-indexed frames."""

    def __init__(self, episodes, horizon: int, time_shift: int, position_scale: float, obs_stats=None,
                 layout: list | None = None, state_columns: list[int] | None = None):
        from lerobot_magic.envs.maniskill import TASKS
        from lerobot_magic.observation import observation_features

        layout = list(TASKS["PickCube-v1"].env_state) if layout is None else layout
        state_columns = list(range(9)) if state_columns is None else state_columns  # qpos: the policy's default
        self.horizon, self.time_shift, self.scale = horizon, time_shift, position_scale
        span = time_shift + horizon
        state, env, tcp, actions = [], [], [], []
        for ep in episodes:
            T = len(ep["action"])
            index = np.minimum(np.arange(T)[:, None] + np.arange(span)[None], T - 1)  # (T, span)
            state.append(ep["state"][:, state_columns])
            env.append(ep["env_state"])
            tcp.append(ep["tcp_pose"])
            actions.append(ep["action"][index])
        self.tcp = torch.as_tensor(np.concatenate(tcp), dtype=torch.float32)
        raw = torch.as_tensor(np.concatenate(state), dtype=torch.float32)
        # MEAN_STD on the state as the policy's processor; the TCP's mean is the workspace centre.
        self.stats = obs_stats or (raw.mean(0), raw.std(0).clamp_min(1e-3), self.tcp[:, :3].mean(0))
        mean, std, centre = self.stats
        # Same representation as MagicPolicy.observation_features (lerobot_magic/observation.py).
        self.obs = observation_features((raw - mean) / std, self.tcp, torch.as_tensor(np.concatenate(env)),
                                        layout, centre, position_scale)
        self.actions = torch.as_tensor(np.concatenate(actions), dtype=torch.float32)

    def __len__(self) -> int:
        return len(self.obs)

    def batch(self, index: torch.Tensor):
        from lerobot_magic.segments import actions_to_segment

        H, k = self.horizon, self.time_shift
        tcp = self.tcp[index]
        tau = actions_to_segment(self.actions[index, :H], tcp, self.scale)
        tau_shifted = actions_to_segment(self.actions[index, k:k + H], tcp, self.scale)
        return self.obs[index], tau, tau_shifted


def make_teacher(obs_dim: int):
    from lerobot_policy_magic.configuration_magic import MagicConfig

    from lerobot_magic.teacher.reward_field import Teacher, TeacherWeights

    c = MagicConfig()
    weights = TeacherWeights(c.lambda_ebm, c.lambda_fm, c.reward_clip, c.teacher_negatives)
    return Teacher(obs_dim, c.horizon, c.hidden_dim, c.teacher_state_dim, c.position_scale, weights, c.num_layers), c


def train_teacher(train: SegmentSampler, obs_dim: int, steps: int, batch_size: int, seed: int):
    torch.manual_seed(seed)
    teacher, config = make_teacher(obs_dim)
    optimizer = torch.optim.Adam(teacher.parameters(), lr=config.teacher_lr)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        index = torch.randint(len(train), (batch_size,), generator=generator)
        loss, _ = teacher.loss(*train.batch(index))
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(teacher.parameters(), config.optimizer_grad_clip_norm)
        optimizer.step()
    return teacher.eval()


@torch.no_grad()
def score_teacher(teacher, test: SegmentSampler, seed: int = 0) -> dict[str, float]:
    from lerobot_magic.teacher.negatives import NEGATIVE_NAMES, structured_negatives

    generator = torch.Generator().manual_seed(seed)
    obs, tau, tau_shifted = test.batch(torch.arange(len(test)))
    negatives = structured_negatives(tau, tau_shifted, test.scale, generator)  # (N, 4, H, 10)
    s = teacher.encoder(obs)
    energy_pos, energy_neg = teacher.ebm(s, tau), teacher.ebm(s, negatives)
    wins = energy_neg > energy_pos[:, None]  # lower energy = more expert-like
    r_pos = teacher.reward_from_features(s, tau)
    n, k = negatives.shape[:2]
    r_neg = teacher.reward_from_features(s.repeat_interleave(k, 0), negatives.reshape(n * k, *tau.shape[1:]))
    torch.manual_seed(seed)
    fm_loss, _ = teacher.fm.loss(s, tau)
    out = {
        "ranking_accuracy": wins.all(dim=1).float().mean().item(),
        "reward_gap": (r_pos.mean() - r_neg.mean()).item(),
        "fm_loss": fm_loss.item(),
    }
    for j, name in enumerate(NEGATIVE_NAMES["structured"]):
        out[f"win_{name}"] = wins[:, j].float().mean().item()
    return out


def ensure_dataset(task: str, variant: str, num_demos: int, seed: int, root: Path, progress: bool,
                   hold_steps: int = 5) -> Path:
    from lerobot_magic.data.collection import CollectionPlan, collect_demos

    if not root.exists() and libero_task_id(task) is not None:
        from lerobot_magic.data.collect_libero import collect_libero_object

        collect_libero_object(libero_task_id(task), num_demos, root, f"local/libero_{root.name}", variant, progress=progress)
    elif not root.exists():
        plan = CollectionPlan(task, num_demos, "state", f"local/{root.name}", seed=seed, variant=variant,
                              hold_steps=hold_steps, max_attempts=6 * num_demos + 10)
        collect_demos(plan, root, resume=True, progress=progress)
    return root


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results["variants"])
    metrics = [("ranking_accuracy", "ranking accuracy (higher is better)"), ("reward_gap", "R_T gap expert - negative"),
               ("fm_loss", "FM loss on clean demos (lower is better)")]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6))
    for ax, (key, title) in zip(axes, metrics):
        means = [results["variants"][n][key]["mean"] for n in names]
        stds = [results["variants"][n][key]["std"] for n in names]
        ax.bar(names, means, yerr=stds, color=["tab:green"] + ["tab:orange"] * (len(names) - 1), capsize=3)
        ax.set_title(title, fontsize=10)
        ax.tick_params(axis="x", rotation=30)
    fig.suptitle(f"Teacher trained on {results['num_demos']} demos of each variant, {results['task']}, "
                 f"scored on {results['test_demos']} held-out clean demos", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


@dataclass
class TeacherQualityConfig:
    task: str = "PickCube-v1"
    variants: list[str] = field(default_factory=lambda: ["clean", "noisy_low", "noisy_high", "suboptimal", "adversarial"])
    num_demos: int = 50
    test_demos: int = 20
    steps: int = 2000
    batch_size: int = 128
    train_seeds: int = 3
    work_dir: Path = REPO_ROOT / "outputs" / "teacher_quality"
    output_dir: Path | None = None  # default: the work dir
    name: str = "teacher_quality"  # <output_dir>/<name>.json and .png
    progress: bool = True


def main() -> None:
    args = parse_config(TeacherQualityConfig, "benchmarks/teacher_quality.py")
    save_config(args, Path(args.work_dir) / "teacher_quality_config.json")

    from tqdm import tqdm

    import lerobot_policy_magic  # noqa: F401  (registers the policy)
    from lerobot_policy_magic.configuration_magic import MagicConfig

    torch.set_num_threads(1)  # small MLPs: more threads only contend (measured 10x slower with 2 under load)
    work = Path(args.work_dir)
    out_dir = Path(args.output_dir or work)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = MagicConfig()
    libero = libero_task_id(args.task) is not None
    if libero:  # LIBERO-Object: 50 init states; train on the first, score on the clean demos of the last
        if args.num_demos + args.test_demos > LIBERO_INIT_STATES:
            raise SystemExit(f"--num_demos + --test_demos must be <= {LIBERO_INIT_STATES} (LIBERO's init states)")
        slug = f"task{libero_task_id(args.task)}"
        test_root = ensure_dataset(args.task, "clean", LIBERO_INIT_STATES, 0, work / f"{slug}_clean", args.progress)
        test_episodes = load_episodes(test_root, f"local/libero_{test_root.name}", libero=True)[-args.test_demos:]
        sampler = dict(layout=LIBERO_LAYOUT, state_columns=LIBERO_STATE_COLUMNS)
    else:
        slug = args.task.split("-")[0].lower()
        test_root = ensure_dataset(args.task, "clean", args.test_demos, TEST_SEED, work / f"{slug}_test_clean",
                                   args.progress)
        test_episodes = load_episodes(test_root, f"local/{test_root.name}")
        sampler = {}
    results = {"task": args.task, "num_demos": args.num_demos, "test_demos": args.test_demos, "steps": args.steps,
               "batch_size": args.batch_size, "train_seeds": args.train_seeds, "variants": {}}
    started = time.time()
    for variant in args.variants:
        # Training demos end at the first success for every variant: a noisy arm never comes to rest, so
        # "success held 5 more steps" would keep only the luckiest noisy demos (16 % of seeds, measured).
        if libero:
            root = ensure_dataset(args.task, variant, LIBERO_INIT_STATES, 0, work / f"{slug}_{variant}", args.progress)
            episodes = load_episodes(root, f"local/libero_{root.name}", libero=True)[:args.num_demos]
        else:
            root = ensure_dataset(args.task, variant, args.num_demos, 0, work / f"{slug}_{variant}", args.progress,
                                  hold_steps=0)
            episodes = load_episodes(root, f"local/{root.name}")
        train = SegmentSampler(episodes, config.horizon, config.time_shift, config.position_scale, **sampler)
        # Held-out data is normalised with the training set's statistics, as a deployed policy would be.
        test = SegmentSampler(test_episodes, config.horizon, config.time_shift, config.position_scale, train.stats,
                              **sampler)
        runs = []
        for seed in tqdm(range(args.train_seeds), desc=f"teacher on {variant}", disable=not args.progress):
            teacher = train_teacher(train, train.obs.shape[-1], args.steps, args.batch_size, seed)
            runs.append(score_teacher(teacher, test))
        results["variants"][variant] = {
            key: {"mean": float(np.mean([r[key] for r in runs])), "std": float(np.std([r[key] for r in runs])),
                  "runs": [r[key] for r in runs]}
            for key in runs[0]
        }
        results["variants"][variant]["train_frames"] = len(train)
        summary = {k: round(v["mean"], 3) for k, v in results["variants"][variant].items() if isinstance(v, dict)}
        print(variant, json.dumps(summary), flush=True)
    results["seconds"] = time.time() - started
    results["command"] = " ".join([Path(sys.executable).name, *sys.argv])
    (out_dir / f"{args.name}.json").write_text(json.dumps(results, indent=2))
    plot(results, out_dir / f"{args.name}.png")
    print(f"wrote {out_dir / args.name}.json and .png")


if __name__ == "__main__":
    main()
