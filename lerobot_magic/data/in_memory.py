"""An in-memory sampler of LeRobot training batches for low-dimensional datasets.

`lerobot-train` reads every sample through the parquet-backed `LeRobotDataset.__getitem__` and a
DataLoader; on 2 CPU cores that, not the model, bounds the step rate of a small policy. A state
dataset of a few hundred demos is a few MB, so `InMemoryBatches` loads its columns once, normalises
them once with the policy's own preprocessor, and cuts batches by indexing. The batches are what
LeRobot would give the policy: each key at the config's delta indices, indices outside the episode
clamped to its first / last frame and flagged in `<key>_is_pad` (LeRobot's `_get_query_indices` and
`_get_padding`), so `MagicPolicy.forward` cannot tell the two apart
(`tests/test_in_memory.py::test_batches_equal_lerobot_dataset_items`).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor

from lerobot_magic.envs.maniskill import ACTION, OBS_IMAGES_PREFIX

REWARD = "next.reward"


class InMemoryBatches:
    def __init__(self, dataset, delta_indices: dict[str, list[int]], preprocessor=None):
        """`dataset`: a LeRobotDataset (state features only); `delta_indices`: key -> frame offsets,
        e.g. {"observation.state": [0, 16], "action": [0, ..., 31]}; `preprocessor`: the policy's
        input pipeline (normalisation), applied once to every frame."""
        images = [k for k in dataset.meta.features if k.startswith(OBS_IMAGES_PREFIX)]
        if images:
            raise ValueError(f"InMemoryBatches holds low-dimensional datasets only; {dataset.root} has cameras "
                             f"{images}: train on it with lerobot-train")
        columns = dataset.hf_dataset.with_format("torch")[:]
        missing = [k for k in [*delta_indices, "episode_index"] if k not in columns]
        if missing:
            raise KeyError(f"dataset {str(dataset.root)!r} lacks {missing}; it has {sorted(columns)}")
        data = {k: columns[k].float().reshape(len(columns[k]), -1) for k in delta_indices}
        for key, value in data.items():
            bad = ~torch.isfinite(value).all(-1)
            if bad.any():
                frame = int(torch.nonzero(bad)[0])
                raise ValueError(f"dataset {str(dataset.root)!r}: feature {key!r} is not finite at frame {frame} "
                                 f"(episode {int(columns['episode_index'][frame])}); fix or drop that episode")
        if preprocessor is not None:
            data = normalise_frames(data, preprocessor)
        self.data = data
        self.delta_indices = {k: torch.as_tensor(v, dtype=torch.long) for k, v in delta_indices.items()}
        episode = columns["episode_index"].long()
        self.num_frames = len(episode)
        # first and last frame of each frame's episode (episodes are contiguous in a LeRobotDataset)
        change = torch.ones(self.num_frames, dtype=torch.bool)
        change[1:] = episode[1:] != episode[:-1]
        starts = torch.nonzero(change).squeeze(-1)
        ends = torch.cat([starts[1:], torch.tensor([self.num_frames])]) - 1
        run = torch.cumsum(change.long(), 0) - 1
        self.first, self.last = starts[run], ends[run]
        self.num_episodes = len(starts)

    def __len__(self) -> int:
        return self.num_frames

    def batch(self, index: Tensor) -> dict[str, Tensor]:
        """The LeRobot batch of the frames `index` (B,)."""
        out = {}
        for key, offsets in self.delta_indices.items():
            query = index[:, None] + offsets[None]
            pad = (query < self.first[index, None]) | (query > self.last[index, None])
            query = torch.maximum(torch.minimum(query, self.last[index, None]), self.first[index, None])
            out[key] = self.data[key][query]
            if key == REWARD:
                out[key] = out[key].squeeze(-1)
            out[f"{key}_is_pad"] = pad
        return out

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        return self.batch(torch.randint(0, self.num_frames, (batch_size,), generator=generator))


def normalise_frames(data: dict[str, Tensor], preprocessor) -> dict[str, Tensor]:
    """Run the policy's preprocessor once over all frames (its normaliser is per-feature affine)."""
    observation = {k: v for k, v in data.items() if k.startswith("observation.")}
    processed = preprocessor({**observation, ACTION: data[ACTION]} if ACTION in data else observation)
    out = dict(data)
    for key in observation:
        out[key] = processed[key].to(torch.float32)
    if ACTION in data:
        out[ACTION] = processed[ACTION].to(torch.float32)
    return out


def load_dataset(root: str | Path, repo_id: str | None = None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_magic.runtime import video_backend

    root = Path(root)
    if not (root / "meta" / "info.json").exists():
        raise FileNotFoundError(f"no LeRobotDataset at {root} (meta/info.json missing)")
    return LeRobotDataset(repo_id or f"local/{root.name}", root=root, video_backend=video_backend())
