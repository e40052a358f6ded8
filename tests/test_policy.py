"""MagicPolicy through LeRobot's own dataset, factory and processor code, on the shipped demos."""

from unittest import mock

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from conftest import TINY_POLICY
from lerobot_policy_magic import MagicConfig, MagicPolicy


def _policy_and_batch(root, batch_size=8, **overrides):
    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata("local/pickcube_state", root=root)
    cfg = MagicConfig(**{**TINY_POLICY, **overrides})
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset("local/pickcube_state", root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=True, generator=torch.Generator().manual_seed(0))
    return policy, pre, post, pre(next(iter(loader)))


def test_forward_returns_prefixed_losses_and_learns(state_dataset_root):
    policy, _, _, batch = _policy_and_batch(state_dataset_root)
    assert batch["action"].shape == (8, 32, 7) and batch["observation.state"].shape == (8, 2, 18)
    loss, info = policy.forward(batch)
    assert torch.isfinite(loss)
    for prefix in ("teacher/", "muscle/", "brain/", "critic/", "coupling/"):
        assert any(k.startswith(prefix) for k in info), prefix
    opt = torch.optim.Adam(policy.get_optim_params(), lr=3e-3)
    first = info
    for _ in range(40):
        loss, info = policy.forward(batch)
        opt.zero_grad(); loss.backward(); opt.step(); policy.update()
    assert info["muscle/loss"] < first["muscle/loss"]
    assert info["brain/loss"] < first["brain/loss"]
    assert info["teacher/infonce_loss"] < first["teacher/infonce_loss"]
    assert policy.num_updates.item() == 40
    with pytest.raises(ValueError, match="reduction='mean' only"):
        policy.forward(batch, reduction="none")


def test_two_timescales_partition_the_parameters(state_dataset_root):
    policy, *_ = _policy_and_batch(state_dataset_root)
    learner, teacher = policy.get_optim_params()
    assert teacher["lr"] == policy.config.teacher_lr > policy.config.optimizer_lr
    ids = [id(p) for p in learner["params"]] + [id(p) for p in teacher["params"]]
    assert len(ids) == len(set(ids)) == sum(1 for p in policy.parameters() if p.requires_grad)
    assert {id(p) for p in policy.teacher.parameters()} == {id(p) for p in teacher["params"]}


def test_coupling_warms_up_then_decides_per_sample(state_dataset_root):
    policy, _, _, batch = _policy_and_batch(state_dataset_root, batch_size=32, warmup_steps=1, beta_0=0.25)
    _, info = policy.forward(batch)
    assert info["coupling/beta_mean"] == pytest.approx(0.25) and info["coupling/beta_std"] == 0.0
    policy.update()
    _, info = policy.forward(batch)
    # Untrained nets may disagree everywhere (beta = 0 on every row); what must change is that the
    # coupling, not beta_0, now decides, row by row (the per-row values are test_coupling.py's).
    assert 0.0 <= info["coupling/beta_mean"] <= 1.0 and info["coupling/beta_mean"] != pytest.approx(0.25)


def test_select_action_runs_the_hierarchy_once_per_segment(state_dataset_root):
    policy, pre, post, batch = _policy_and_batch(state_dataset_root)
    obs = {k: v[:, 0] for k, v in batch.items() if k.startswith("observation.") and not k.endswith("_is_pad")}
    policy.reset()
    with mock.patch.object(policy, "predict_action_chunk", wraps=policy.predict_action_chunk) as chunk:
        actions = [post(policy.select_action(obs)) for _ in range(20)]
    assert chunk.call_count == 3  # n_action_steps = 8 of each 16-step segment, then re-planning
    assert actions[0].shape == (8, 7) and all(torch.isfinite(a).all() for a in actions)
    assert set(actions[0][:, 6].tolist()) <= {-1.0, 1.0}  # binarized gripper command
    full = policy.predict_action_chunk(obs)
    assert full.shape == (8, 16, 7)


def test_checkpoint_round_trip_is_exact(state_dataset_root, tmp_path):
    policy, pre, post, batch = _policy_and_batch(state_dataset_root)
    policy.update()
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    loaded = MagicPolicy.from_pretrained(tmp_path)
    for (k, a), (k2, b) in zip(policy.state_dict().items(), loaded.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    assert loaded.num_updates.item() == 1
    cfg = loaded.config
    pre2, post2 = make_pre_post_processors(cfg, pretrained_path=str(tmp_path))
    obs = {k: v[:, 0] for k, v in batch.items() if k.startswith("observation.") and not k.endswith("_is_pad")}
    policy.eval()
    torch.manual_seed(1)
    a = policy.predict_action_chunk(obs)
    torch.manual_seed(1)
    b = loaded.predict_action_chunk(obs)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    raw = {"observation.state": torch.randn(18), "observation.tcp_pose": torch.randn(7), "observation.environment_state": torch.randn(10)}
    out1, out2 = pre(dict(raw)), pre2(dict(raw))
    for k in raw:
        torch.testing.assert_close(out1[k], out2[k], rtol=0, atol=0)
    # the TCP pose stays metric (not normalised), the state does not
    torch.testing.assert_close(out1["observation.tcp_pose"][0], raw["observation.tcp_pose"])
    assert not torch.allclose(out1["observation.state"][0], raw["observation.state"])


def test_push_to_hub_uploads_a_lerobot_checkpoint(state_dataset_root, tmp_path):
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    policy, *_ = _policy_and_batch(state_dataset_root)
    policy.config.repo_id = "someone/magic-pickcube"
    cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/pickcube_state", root=str(state_dataset_root)),
                              policy=policy.config, output_dir=tmp_path / "out")
    uploaded = {}

    def upload_folder(repo_id, folder_path, **kwargs):
        uploaded.update(repo_id=repo_id, files=sorted(p.name for p in folder_path.iterdir()))
        uploaded["config"] = (folder_path / "config.json").read_text()
        return mock.Mock(repo_url=mock.Mock(url=f"https://huggingface.co/{repo_id}"))

    api = mock.Mock()
    api.create_repo.return_value = mock.Mock(repo_id="someone/magic-pickcube")
    api.upload_folder.side_effect = upload_folder
    # The Hub is unreachable here: HfApi is mocked, and so is the card's YAML check (a Hub endpoint).
    with mock.patch("lerobot.policies.pretrained.HfApi", return_value=api), \
            mock.patch("huggingface_hub.repocard.RepoCard.validate"):
        policy.push_model_to_hub(cfg)
    api.create_repo.assert_called_once()
    assert uploaded["repo_id"] == "someone/magic-pickcube"
    assert {"config.json", "model.safetensors", "README.md", "train_config.json"} <= set(uploaded["files"])
    assert '"type": "magic"' in uploaded["config"]


def test_dataset_without_tcp_pose_is_rejected_by_name(tmp_path):
    ds = LeRobotDataset.create(
        "local/no_tcp", fps=20, root=tmp_path / "no_tcp", use_videos=False,
        features={"observation.state": {"dtype": "float32", "shape": (18,), "names": None},
                  "action": {"dtype": "float32", "shape": (7,), "names": None}},
    )
    for _ in range(3):
        ds.add_frame({"observation.state": torch.zeros(18).numpy(), "action": torch.zeros(7).numpy(), "task": "t"})
    ds.save_episode()
    ds.finalize()
    meta = LeRobotDatasetMetadata("local/no_tcp", root=tmp_path / "no_tcp")
    with pytest.raises(ValueError, match=r"needs the input feature 'observation.tcp_pose'"):
        make_policy(MagicConfig(**TINY_POLICY), ds_meta=meta)


def test_joint_space_dataset_is_told_what_to_run(tmp_path):
    """A LeRobot SO-101 recording: joint-position state and actions, no TCP pose."""
    motors = [f"{m}.pos" for m in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")]
    ds = LeRobotDataset.create("local/so101", fps=30, root=tmp_path / "so101", use_videos=False, robot_type="so101_follower",
                               features={"observation.state": {"dtype": "float32", "shape": (6,), "names": motors},
                                         "action": {"dtype": "float32", "shape": (6,), "names": motors}})
    for _ in range(3):
        ds.add_frame({"observation.state": torch.zeros(6).numpy(), "action": torch.zeros(6).numpy(), "task": "t"})
    ds.save_episode()
    ds.finalize()
    meta = LeRobotDatasetMetadata("local/so101", root=tmp_path / "so101")
    with pytest.raises(ValueError, match=r"joint-position actions .*SO-101.*magic-convert so101"):
        make_policy(MagicConfig(**TINY_POLICY), ds_meta=meta)


def test_wrong_action_space_is_rejected():
    cfg = MagicConfig(**TINY_POLICY)
    cfg.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (18,)),
                          "observation.tcp_pose": PolicyFeature(FeatureType.STATE, (7,))}
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (8,))}
    with pytest.raises(ValueError, match=r"pd_ee_pose targets of shape \(7,\)"):
        MagicPolicy(cfg)
    with pytest.raises(ValueError, match="coupling must be one of"):
        MagicConfig(coupling="trust-me")


def test_one_offline_update_reaches_every_trainable_parameter(state_dataset_root):
    """Past the warm-up, one forward + backward gives every trainable tensor a gradient: the Teacher's
    spectrally normalised EBM weights included (a weight computed once under no_grad and reused would
    silently leave them untrained while the biases still learn)."""
    policy, _, _, batch = _policy_and_batch(state_dataset_root)
    policy.num_updates.fill_(10)
    loss, _ = policy.forward(batch)
    loss.backward()
    missing = [n for n, p in policy.named_parameters() if p.requires_grad and (p.grad is None or not p.grad.abs().sum() > 0)]
    assert not missing, f"no gradient reached {missing}"
    assert any("ebm" in n and "original" in n for n, _ in policy.named_parameters())  # the spectral norm is there


def test_teacher_and_distillation_sub_batches_and_the_short_vjp_unroll(state_dataset_root):
    """--policy.teacher_batch_size trains the Teacher on the batch's first rows, --policy.distill_batch_size
    integrates the flow's ODE (the distillation target) for the first rows only, --policy.coupling_flow_steps
    is the unroll the coupling's VJP differentiates; None means every row and the whole sampler."""
    policy, _, _, batch = _policy_and_batch(state_dataset_root, teacher_batch_size=4, distill_batch_size=3,
                                            coupling_flow_steps=1)
    policy.num_updates.fill_(10)  # past the tiny warm-up: the coupling runs the VJP
    with mock.patch.object(policy.teacher, "loss_from_features", wraps=policy.teacher.loss_from_features) as teacher_loss, \
            mock.patch.object(policy.brain, "sample", wraps=policy.brain.sample) as flow_sample, \
            mock.patch.object(policy.muscle, "pullback", wraps=policy.muscle.pullback) as pullback:
        loss, info = policy.forward(batch)
    assert torch.isfinite(loss) and 0.0 <= info["coupling/beta_mean"] <= 1.0
    assert teacher_loss.call_args.args[1].shape[0] == 4  # 4 of the 8 rows
    assert flow_sample.call_count == 1 and flow_sample.call_args.args[0].shape[0] == 3  # 3 of the 8
    assert pullback.call_args.kwargs["num_steps"] == 1
    everything, _, _, batch = _policy_and_batch(state_dataset_root, teacher_batch_size=None, distill_batch_size=None,
                                                coupling_flow_steps=None)
    everything.num_updates.fill_(10)
    with mock.patch.object(everything.teacher, "loss_from_features", wraps=everything.teacher.loss_from_features) as teacher_loss, \
            mock.patch.object(everything.brain, "sample", wraps=everything.brain.sample) as flow_sample, \
            mock.patch.object(everything.muscle, "pullback", wraps=everything.muscle.pullback) as pullback:
        everything.forward(batch)
    assert teacher_loss.call_args.args[1].shape[0] == 8 and flow_sample.call_args.args[0].shape[0] == 8
    assert pullback.call_args.kwargs["num_steps"] is None  # the Muscle's own muscle_flow_steps
    defaults = MagicConfig()  # the measured choice (DESIGN.md "What an update costs")
    assert (defaults.teacher_batch_size, defaults.distill_batch_size, defaults.coupling_flow_steps) == (64, 64, 1)
    assert defaults.get_optimizer_preset().fused
    with pytest.raises(ValueError, match="teacher_batch_size must be >= 2"):
        MagicConfig(teacher_batch_size=1)
    with pytest.raises(ValueError, match="distill_batch_size must be >= 1"):
        MagicConfig(distill_batch_size=0)
    with pytest.raises(ValueError, match="coupling_flow_steps must be >= 1"):
        MagicConfig(coupling_flow_steps=0)
