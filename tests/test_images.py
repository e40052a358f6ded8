"""The image path: the shipped camera dataset through the cnn and vc1 Eyes."""

import pytest
import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from conftest import RGB_DATASET, TINY_POLICY
from lerobot_policy_magic import MagicConfig

TINY_VC1 = dict(vc1_embed_dim=32, vc1_depth=1, vc1_num_heads=2, vc1_img_size=32)


@pytest.mark.parametrize("backbone", ["cnn", "vc1"])
def test_image_backbones_train_on_the_camera_dataset(backbone):
    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata("local/pickcube_rgb", root=RGB_DATASET)
    assert "observation.images.base_camera" in meta.features and "observation.environment_state" not in meta.features
    cfg = MagicConfig(**TINY_POLICY, eye_backbone=backbone, **(TINY_VC1 if backbone == "vc1" else {}))
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset("local/pickcube_rgb", root=RGB_DATASET, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    batch = pre(next(iter(torch.utils.data.DataLoader(ds, batch_size=4, shuffle=True))))
    images = batch["observation.images.base_camera"]
    assert images.shape == (4, 2, 3, 128, 128) and 0.0 <= images.min() and images.max() <= 1.0  # not normalised
    loss, info = policy.forward(batch)
    loss.backward()
    visual = policy.eye.visual
    grads = [p.grad for p in visual.parameters()]
    if backbone == "cnn":  # trained from scratch through the generative losses
        assert any(g is not None and g.abs().sum() > 0 for g in grads)
    else:  # frozen VC-1
        assert all(g is None for g in grads)
    obs = {k: v[:, 0] for k, v in batch.items() if k.startswith("observation.") and not k.endswith("_is_pad")}
    assert post(policy.select_action(obs)).shape == (4, 7)


def test_image_backbone_without_cameras_is_rejected(state_dataset_root):
    meta = LeRobotDatasetMetadata("local/pickcube_state", root=state_dataset_root)
    with pytest.raises(ValueError, match="needs camera features observation.images"):
        make_policy(MagicConfig(**TINY_POLICY, eye_backbone="cnn"), ds_meta=meta)
