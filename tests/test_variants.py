"""Teacher-quality variants: seeded, recorded in the metadata, and degrading the expert the way they say."""

import numpy as np
import pytest
import torch

from lerobot_magic.data.collection import CollectionPlan, collect_demos
from lerobot_magic.data.recorder import read_collection_info
from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env
from lerobot_magic.experts.base import make_expert
from lerobot_magic.experts.variants import VARIANTS, TeacherVariant, VariantExpert, make_variant_expert, teacher_variant

TASK = "PickCube-v1"
STEPS = 100


@pytest.fixture(scope="module")
def env():
    env = make_maniskill_env(TASK, "state", max_episode_steps=STEPS)
    yield env
    env.close()


def rollout(env, expert, seed: int, steps: int = STEPS) -> tuple[np.ndarray, np.ndarray, bool]:
    """(actions (T, 7), tcp positions (T, 3), succeeded) of one episode."""
    env.reset(seed=seed)
    expert.reset()
    expert.seed([seed])
    adapter = ObservationAdapter(env, TASK, "state")
    actions, tcp, success = [], [], False
    for _ in range(steps):
        tcp.append(adapter(env.unwrapped.get_obs())["observation.tcp_pose"][0, :3])
        action = expert.act(env)
        actions.append(action[0].numpy())
        _, _, _, _, info = env.step(action)
        success |= bool(info["success"][0])
    return np.stack(actions), np.stack(tcp), success


def variant(name: str, variant_seed: int = 0) -> VariantExpert:
    return make_variant_expert(make_expert(TASK), name, variant_seed, STEPS)


def test_presets_are_data():
    assert set(VARIANTS) == {"clean", "noisy_low", "noisy_high", "suboptimal", "adversarial", "perturbed"}
    assert VARIANTS["clean"].is_clean and not VARIANTS["noisy_low"].is_clean
    assert VARIANTS["noisy_high"].position_noise > VARIANTS["noisy_low"].position_noise
    assert VARIANTS["adversarial"].keep_failed and VARIANTS["adversarial"].decoy
    with pytest.raises(ValueError, match="Unknown teacher variant 'sloppy'"):
        teacher_variant("sloppy")
    with pytest.raises(ValueError, match="records must be 'executed' or 'intended'; got 'both'"):
        TeacherVariant("odd", records="both")
    # The clean variant is the expert itself: clean demos stay bit-identical to the plain expert's.
    base = make_expert(TASK)
    assert make_variant_expert(base, "clean", 0, STEPS) is base


def test_noise_is_seeded_and_bounded(env):
    clean, _, _ = rollout(env, make_expert(TASK), seed=4, steps=30)
    noisy, _, _ = rollout(env, variant("noisy_high"), seed=4, steps=30)
    again, _, _ = rollout(env, variant("noisy_high"), seed=4, steps=30)
    other, _, _ = rollout(env, variant("noisy_high", variant_seed=1), seed=4, steps=30)
    np.testing.assert_array_equal(noisy, again)  # same episode seed + variant seed: same demo
    assert np.abs(noisy - other).max() > 1e-3  # another variant seed: another demo
    step_error = np.linalg.norm(noisy[:, :3] - clean[:, :3], axis=-1)
    assert 0.005 < step_error.mean() < 0.1, step_error.mean()
    # Timing jitter re-sends the previous command: some consecutive actions are exactly equal.
    assert (np.abs(np.diff(noisy, axis=0)).max(axis=1) == 0).sum() >= 3


def test_suboptimal_detours_but_still_succeeds(env):
    clean, clean_tcp, clean_ok = rollout(env, make_expert(TASK), seed=2)
    slow, slow_tcp, slow_ok = rollout(env, variant("suboptimal"), seed=2)
    assert clean_ok and slow_ok
    # Detours lengthen the path the TCP travels.
    path = lambda tcp: np.linalg.norm(np.diff(tcp, axis=0), axis=-1).sum()  # noqa: E731
    assert path(slow_tcp) > 1.1 * path(clean_tcp)


def test_perturbed_execution_records_the_experts_own_correction(env):
    """DART: the arm is pushed off the expert's path, and each step records what the expert itself commands from
    the state it was pushed to, not the detoured command that ran."""
    expert, twin = variant("perturbed"), make_expert(TASK)  # twin: a clean expert reading the same states
    env.reset(seed=2)
    expert.reset()
    twin.reset()
    expert.seed([2])
    gaps = []
    success = False
    for _ in range(STEPS):
        executed = expert.act(env)
        recorded = expert.recorded(executed)
        torch.testing.assert_close(recorded, twin.act(env))
        gaps.append(float(np.linalg.norm((executed - recorded)[0, :3].numpy())))
        _, _, _, _, info = env.step(executed)
        success |= bool(info["success"][0])
    gaps = np.array(gaps)
    assert success, "the expert still does the task under the pushes"
    assert (gaps > 0.01).sum() >= 5, "some executed commands were pushed centimetres off the recorded ones"
    assert (gaps == 0).sum() >= 20, "outside the detours the two are the same command"
    # The clean preset records what it executes.
    clean = make_expert(TASK)
    action = torch.zeros(1, 7)
    assert clean.recorded(action) is action and variant("suboptimal").recorded(action) is action


def test_adversarial_heads_for_a_decoy(env):
    expert = variant("adversarial")
    actions, tcp, success = rollout(env, expert, seed=3)
    decoy = expert._state["decoy"][0].numpy()
    start = int(expert._state["decoy_step"][0])
    assert np.isfinite(decoy).all() and 15 <= start <= 45
    assert np.linalg.norm(tcp[-1] - decoy) < 0.03, "the TCP ends at the wrong goal"
    assert not success


def test_variant_collection_is_recorded(tmp_path):
    root = tmp_path / "adv"
    plan = CollectionPlan(TASK, 1, "state", "local/adv", variant="adversarial", variant_seed=7, shard_size=1)
    summary = collect_demos(plan, root, progress=False)
    info = read_collection_info(root)
    assert info["variant"]["name"] == "adversarial" and info["variant"]["decoy"] and info["variant_seed"] == 7
    assert info["expert"] == make_expert(TASK).name
    # The preset keeps failed episodes: the full budget is recorded and flagged by next.success.
    assert summary["demos"] == 1 and info["episodes"][0]["success"] is False
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/adv", root=root)
    assert ds.num_frames == STEPS
    assert not torch.as_tensor(np.asarray(ds.hf_dataset.with_format("numpy")["next.success"])).any()
