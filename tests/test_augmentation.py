"""Yaw augmentation (lerobot_magic/augmentation.py) on a hand-built demo window, and in MagicPolicy.forward."""

import math
from unittest import mock

import pytest
import torch

from conftest import TINY_POLICY
from lerobot_magic import se3
from lerobot_magic.augmentation import SceneMap, map_batch, map_segments, mirror_batch, mirror_map, mirror_rows, turn_batch, turn_rows
from lerobot_magic.envs.maniskill import ACTION, OBS_ENV_STATE, OBS_STATE, OBS_TCP_POSE
from lerobot_magic.observation import observation_features
from lerobot_magic.segments import actions_to_segment
from lerobot_policy_magic import MagicConfig

LAYOUT = [("obj_pose", "cube_pose"), ("goal_pos", "position")]
DOWN = [math.pi, 0.0, 0.0]


def _quat(axis_angle):
    return se3.matrix_to_quaternion(se3.axis_angle_to_matrix(torch.tensor(axis_angle, dtype=torch.float64)))


def _window():
    """One row, two frames (the decision and the next): a top-down hand, a cube yawed by 0.4 rad, a goal; four
    commands moving the hand towards the cube and closing the gripper."""
    hand = torch.cat([torch.tensor([0.5, 0.05, 0.2], dtype=torch.float64), _quat(DOWN)])
    hand_next = hand.clone()
    hand_next[:3] += torch.tensor([0.03, -0.02, -0.05], dtype=torch.float64)
    cube = torch.cat([torch.tensor([0.6, 0.0, 0.02], dtype=torch.float64), _quat([0, 0, 0.4])])
    goal = torch.tensor([0.55, -0.1, 0.3], dtype=torch.float64)
    env = torch.cat([cube, goal])
    euler = se3.matrix_to_euler_xyz(se3.axis_angle_to_matrix(torch.tensor(DOWN, dtype=torch.float64)))
    steps = torch.linspace(0.25, 1.0, 4, dtype=torch.float64)[:, None]
    xyz = hand[:3] + steps * (cube[:3] + torch.tensor([0, 0, 0.01], dtype=torch.float64) - hand[:3])
    grip = torch.tensor([1.0, 1.0, -1.0, -1.0], dtype=torch.float64)[:, None]
    actions = torch.cat([xyz, euler.expand(4, 3), grip], -1)
    return {OBS_TCP_POSE: torch.stack([hand, hand_next])[None], OBS_ENV_STATE: torch.stack([env, env])[None],
            OBS_STATE: torch.zeros(1, 2, 2, dtype=torch.float64), ACTION: actions[None], "extra": torch.ones(1)}


def _features(batch, frame=0):
    return observation_features(batch[OBS_STATE][:, frame], batch[OBS_TCP_POSE][:, frame], batch[OBS_ENV_STATE][:, frame],
                                LAYOUT, torch.zeros(3, dtype=torch.float64), 0.1, absolute_xy=False)


def _quarter_turn(xy):  # (x, y) -> (-y, x)
    return torch.stack([-xy[..., 1], xy[..., 0]], -1)


@pytest.mark.parametrize("mode", ["positions", "rigid"])
def test_a_quarter_turn_turns_every_offset_about_the_hand(mode):
    batch = _window()
    turned = turn_batch(batch, LAYOUT, torch.tensor([math.pi / 2], dtype=torch.float64), mode)
    hand, cube, goal = batch[OBS_TCP_POSE][0, 0, :3], batch[OBS_ENV_STATE][0, 0, :3], batch[OBS_ENV_STATE][0, 0, 7:10]
    t_hand, t_cube, t_goal = turned[OBS_TCP_POSE][0, 0, :3], turned[OBS_ENV_STATE][0, 0, :3], turned[OBS_ENV_STATE][0, 0, 7:10]
    torch.testing.assert_close(t_hand, hand)  # the pivot stays
    for before, after in ((cube, t_cube), (goal, t_goal), (batch[OBS_TCP_POSE][0, 1, :3], turned[OBS_TCP_POSE][0, 1, :3])):
        torch.testing.assert_close((after - hand)[:2], _quarter_turn((before - hand)[:2]))
        torch.testing.assert_close(after[2], before[2])  # heights stay
    # the commands: relative positions turned, the gripper as recorded
    seg, t_seg = (actions_to_segment(b[ACTION], b[OBS_TCP_POSE][:, 0], 0.1) for b in (batch, turned))
    torch.testing.assert_close(t_seg[..., :2], _quarter_turn(seg[..., :2]))
    torch.testing.assert_close(t_seg[..., 2], seg[..., 2])
    torch.testing.assert_close(t_seg[..., 9], seg[..., 9])
    # the hand still sees the cube at the same yaw (the relative yaw's two columns), whatever the mode
    f, t_f = _features(batch), _features(turned)
    yaw_cols = slice(2 + 1 + 6 + 1 + 3, 2 + 1 + 6 + 1 + 3 + 2)
    torch.testing.assert_close(t_f[:, yaw_cols], f[:, yaw_cols])
    R_hand, t_R_hand = (se3.quaternion_to_matrix(b[OBS_TCP_POSE][0, 0, 3:]) for b in (batch, turned))
    R_cmd, t_R_cmd = (se3.euler_xyz_to_matrix(b[ACTION][0, :, 3:6]) for b in (batch, turned))
    if mode == "positions":  # orientations as recorded, in the observation and in the commands
        torch.testing.assert_close(turned[OBS_ENV_STATE][..., 3:7], batch[OBS_ENV_STATE][..., 3:7])
        torch.testing.assert_close(t_R_hand, R_hand)
        torch.testing.assert_close(t_R_cmd, R_cmd)
        # what changes in the representation is exactly the horizontal offsets (hand-cube, hand-goal, cube-goal)
        changed = ((t_f - f).abs() > 1e-9).nonzero()[:, 1].tolist()
        assert changed == [10, 11, 18, 19, 21, 22]
    else:  # the hand and the commanded rotations turned by the same yaw
        Rz = se3.axis_angle_to_matrix(torch.tensor([0, 0, math.pi / 2], dtype=torch.float64))
        torch.testing.assert_close(t_R_hand, Rz @ R_hand)
        torch.testing.assert_close(t_R_cmd, Rz @ R_cmd)
    back = turn_batch(turned, LAYOUT, torch.tensor([-math.pi / 2], dtype=torch.float64), mode)
    for key in (OBS_TCP_POSE, ACTION):
        torch.testing.assert_close(back[key], batch[key])
    torch.testing.assert_close(back[OBS_ENV_STATE][..., :3], batch[OBS_ENV_STATE][..., :3])
    assert turned["extra"] is batch["extra"]


def test_a_mirror_flips_the_hands_view_of_the_cube_and_keeps_every_rotation_proper():
    batch = _window()
    mirrored = mirror_batch(batch, LAYOUT, torch.tensor([True]))
    flip = torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64)
    M = torch.diag(flip)
    hand = batch[OBS_TCP_POSE][0, 0, :3]
    torch.testing.assert_close(mirrored[OBS_TCP_POSE][0, 0, :3], hand)  # the pivot stays
    for before, after in ((batch[OBS_ENV_STATE][0, :, :3], mirrored[OBS_ENV_STATE][0, :, :3]),  # the cube
                          (batch[OBS_ENV_STATE][0, :, 7:10], mirrored[OBS_ENV_STATE][0, :, 7:10]),  # the goal
                          (batch[OBS_TCP_POSE][0, :, :3], mirrored[OBS_TCP_POSE][0, :, :3])):  # the hand's next frame
        torch.testing.assert_close(after - hand, (before - hand) * flip)
    seg, m_seg = (actions_to_segment(b[ACTION], b[OBS_TCP_POSE][:, 0], 0.1) for b in (batch, mirrored))
    torch.testing.assert_close(m_seg[..., :3], seg[..., :3] * flip)
    torch.testing.assert_close(m_seg[..., 9], seg[..., 9])
    # every orientation (hand, cube, commands) becomes M R M: a proper rotation, the mirrored hand with its fingers swapped
    pairs = [(se3.quaternion_to_matrix(b[OBS_TCP_POSE][0, :, 3:]) for b in (batch, mirrored)),
             (se3.quaternion_to_matrix(b[OBS_ENV_STATE][0, :, 3:7]) for b in (batch, mirrored)),
             (se3.euler_xyz_to_matrix(b[ACTION][0, :, 3:6]) for b in (batch, mirrored))]
    for R, R_m in pairs:
        torch.testing.assert_close(R_m, M @ R @ M)
        torch.testing.assert_close(torch.linalg.det(R_m), torch.ones(len(R_m), dtype=torch.float64))
    # the hand sees the cube at the opposite relative yaw (0.4 rad -> -0.4: the sin flips, the cos stays), as far
    f, m_f = _features(batch), _features(mirrored)
    cos_col = 2 + 1 + 6 + 1 + 3
    assert f[0, cos_col + 1].abs() > 0.5
    torch.testing.assert_close(m_f[:, cos_col], f[:, cos_col])
    torch.testing.assert_close(m_f[:, cos_col + 1], -f[:, cos_col + 1])
    # twice is the identity; a row whose coin said no is as recorded
    back = mirror_batch(mirrored, LAYOUT, torch.tensor([True]))
    kept = mirror_batch(batch, LAYOUT, torch.tensor([False]))
    for key in (OBS_TCP_POSE, OBS_ENV_STATE, ACTION):
        for other in (back, kept):
            R, R_other = (x[key] for x in (batch, other))
            if key == ACTION:
                torch.testing.assert_close(R, R_other)
            else:  # a quaternion and its negative are one orientation
                torch.testing.assert_close(se3.quaternion_to_matrix(R_other[..., -4:]), se3.quaternion_to_matrix(R[..., -4:]))
                torch.testing.assert_close(R_other[..., :3], R[..., :3])


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_the_mirrors_sign_patterns_are_its_matrices(dtype):
    """The mirror maps quaternions, XYZ Euler commands, segments and `vector` entries by sign patterns; the same
    SceneMap without them takes the general route through rotation matrices. Both agree on random orientations
    (either quaternion sign, every roll) and raw, un-orthonormalised segments, mirrored rows and kept ones."""
    g = torch.Generator().manual_seed(0)
    B, T = 64, 3
    q = torch.randn(B, T, 4, generator=g, dtype=dtype)
    q = q / q.norm(dim=-1, keepdim=True)
    euler = se3.matrix_to_euler_xyz(se3.quaternion_to_matrix(torch.randn(B, 4, 4, generator=g, dtype=dtype)))
    layout = [("obj_pose", "pose"), ("hand_to_obj", "vector"), ("goal_pos", "position")]
    env = torch.cat([torch.randn(B, T, 3, generator=g, dtype=dtype), q.roll(1, 0), torch.randn(B, T, 6, generator=g, dtype=dtype)], -1)
    batch = {OBS_TCP_POSE: torch.cat([torch.randn(B, T, 3, generator=g, dtype=dtype), q], -1), OBS_ENV_STATE: env,
             ACTION: torch.cat([torch.randn(B, 4, 3, generator=g, dtype=dtype), euler, torch.randn(B, 4, 1, generator=g, dtype=dtype)], -1)}
    coins = torch.arange(B) % 2 == 0
    signs = mirror_map(coins, dtype)
    general = SceneMap(*signs[:3])
    assert signs.signs is not None and general.signs is None
    fast, slow = map_batch(batch, layout, signs), map_batch(batch, layout, general)
    tol = dict(atol=1e-5, rtol=1e-5) if dtype == torch.float32 else {}
    for key in (OBS_TCP_POSE, OBS_ENV_STATE):
        torch.testing.assert_close(fast[key], slow[key], **tol)  # quaternions both with w >= 0
    assert (fast[OBS_TCP_POSE][..., 3] >= 0).all()
    torch.testing.assert_close(fast[ACTION][..., [0, 1, 2, 6]], slow[ACTION][..., [0, 1, 2, 6]], **tol)
    torch.testing.assert_close(se3.euler_xyz_to_matrix(fast[ACTION][..., 3:6]), se3.euler_xyz_to_matrix(slow[ACTION][..., 3:6]), **tol)
    tau = torch.randn(B, 2, 16, 10, generator=g, dtype=dtype)
    torch.testing.assert_close(map_segments(tau, signs), map_segments(tau, general), **tol)
    torch.testing.assert_close(map_segments(tau, signs)[~coins], tau[~coins])  # a kept row is exactly as recorded


def test_the_configuration_refuses_what_augmentation_cannot_turn():
    with pytest.raises(ValueError, match="absolute_xy=false"):
        MagicConfig(yaw_augmentation="positions")  # the absolute x, y would move with the turn
    with pytest.raises(ValueError, match="yaw_augmentation must be one of"):
        MagicConfig(yaw_augmentation="mirror", absolute_xy=False)
    with pytest.raises(ValueError, match="yaw_augmentation_max"):
        MagicConfig(yaw_augmentation="rigid", absolute_xy=False, yaw_augmentation_max=4.0)
    with pytest.raises(ValueError, match="mirror_augmentation moves the scene.*absolute_xy=false"):
        MagicConfig(mirror_augmentation=True)
    with pytest.raises(ValueError, match="mode must be one of"):
        turn_batch(_window(), LAYOUT, torch.zeros(1, dtype=torch.float64), "none")


def test_forward_turns_the_demos_while_training_only(state_dataset_root):
    """The policy turns each row of a training batch by its own angle; evaluation-mode forwards (lerobot-train's
    validation) and the game's replay never see a turned window."""
    from test_policy import _policy_and_batch

    import lerobot_policy_magic.modeling_magic as modeling

    policy, _, _, batch = _policy_and_batch(state_dataset_root, yaw_augmentation="positions", absolute_xy=False,
                                            state_columns=[7, 8], mirror_augmentation=True)
    with (mock.patch.object(modeling, "turn_batch", wraps=modeling.turn_batch) as turn,
          mock.patch.object(modeling, "mirror_batch", wraps=modeling.mirror_batch) as mirror):
        loss, _ = policy.forward(batch)
        assert torch.isfinite(loss) and turn.call_count == 1 and mirror.call_count == 1
        angles, coins = turn.call_args.args[2], mirror.call_args.args[2]
        assert angles.shape == (8,) and angles.abs().max() <= math.pi and angles.unique().numel() == 8
        assert coins.shape == (8,) and coins.dtype == torch.bool
        # the mirror comes first: the turn receives the mirrored batch
        assert turn.call_args.args[0][OBS_TCP_POSE] is not batch[OBS_TCP_POSE]
        policy.eval()
        policy.forward(batch)
        assert turn.call_count == 1 and mirror.call_count == 1


@pytest.mark.parametrize("mode", ["positions", "rigid", "mirror"])
def test_replay_rows_turn_as_the_lerobot_window_they_came_from(mode):
    """The game turns (and mirrors) D_E's replay rows (segments already encoded relative to the decision's TCP)
    exactly as offline training turns the LeRobot window they were cut from."""
    batch = _window()
    tcp0 = batch[OBS_TCP_POSE][:, 0]
    rows = {f"obs/{OBS_TCP_POSE}": tcp0, f"next_obs/{OBS_TCP_POSE}": batch[OBS_TCP_POSE][:, 1],
            f"obs/{OBS_ENV_STATE}": batch[OBS_ENV_STATE][:, 0], f"next_obs/{OBS_ENV_STATE}": batch[OBS_ENV_STATE][:, 1],
            "tau": actions_to_segment(batch[ACTION], tcp0, 0.1), "reward": torch.ones(1)}
    rows["subgoal"] = rows["tau"][:, -1]
    if mode == "mirror":
        coin = torch.tensor([True])
        turned_rows, turned_batch = mirror_rows(rows, LAYOUT, coin), mirror_batch(batch, LAYOUT, coin)
    else:
        angle = torch.tensor([0.7], dtype=torch.float64)
        turned_rows, turned_batch = turn_rows(rows, LAYOUT, angle, mode), turn_batch(batch, LAYOUT, angle, mode)
    torch.testing.assert_close(turned_rows["tau"], actions_to_segment(turned_batch[ACTION], turned_batch[OBS_TCP_POSE][:, 0], 0.1))
    torch.testing.assert_close(turned_rows["subgoal"], turned_rows["tau"][:, -1])
    for prefix, frame in (("obs/", 0), ("next_obs/", 1)):
        for key in (OBS_TCP_POSE, OBS_ENV_STATE):
            got, want = turned_rows[prefix + key], turned_batch[key][:, frame]
            torch.testing.assert_close(got[..., :3], want[..., :3])
            torch.testing.assert_close(se3.quaternion_to_matrix(got[..., 3:7]), se3.quaternion_to_matrix(want[..., 3:7]))
            torch.testing.assert_close(got[..., 7:], want[..., 7:])  # the goal
    assert turned_rows["reward"] is rows["reward"]


def test_the_game_turns_its_expert_rows_for_both_players(tmp_path, state_dataset_root):
    """A checkpoint trained with yaw and mirror augmentation keeps them in the game: every Learner batch's D_E part
    and every Teacher batch is mirrored and turned (the online rows never are); `--yaw_augmentation=none
    --mirror_augmentation=false` plays the demos as recorded."""
    from game_helpers import tiny_game
    from lerobot_magic.game.loop import Game
    import lerobot_magic.game.players as players
    from lerobot_magic.scripts.train import TrainConfig, train

    ckpt = tmp_path / "offline"
    train(TrainConfig(dataset_root=state_dataset_root, output_dir=ckpt, steps=4, batch_size=8, num_demos=3, progress=False,
                      policy=MagicConfig(**TINY_POLICY, push_to_hub=False, absolute_xy=False, state_columns=[7, 8],
                                         yaw_augmentation="positions", mirror_augmentation=True)))
    path = str(ckpt / "checkpoints" / "last" / "pretrained_model")
    for setting, mirror, expect_moves in ((None, None, True), ("none", False, False)):
        cfg = tiny_game(tmp_path / f"game_{setting}", preset="A0", env_steps=120, yaw_augmentation=setting,
                        mirror_augmentation=mirror, dataset_root=state_dataset_root, num_demos=3)
        cfg.policy.path = path
        with (mock.patch.object(players, "turn_rows", wraps=players.turn_rows) as turn,
              mock.patch.object(players, "mirror_rows", wraps=players.mirror_rows) as mirrors):
            game = Game(cfg)
            summary = game.run()
        updates = summary["learner_updates"]
        assert updates > 0 and game.policy.config.yaw_augmentation == (setting or "positions")
        assert game.policy.config.mirror_augmentation == expect_moves
        n_demo = int(round(cfg.batch_size * cfg.demo_fraction))
        expected = updates * [n_demo] + updates * cfg.teacher_steps * [cfg.teacher_batch_size]
        for calls in (turn, mirrors):
            sizes = [call.args[0]["reward"].shape[0] for call in calls.call_args_list]
            assert sorted(sizes) == (sorted(expected) if expect_moves else [])
