"""MAGIC on LeRobot's LIBERO-Object env: absolute targets replay a demo, the game's env interface (takeover,
lookahead undone, episodes on fresh placements), and `magic-finetune --env.task=libero_object/0` end to end."""

import numpy as np
import pytest
import torch


TASK = "libero_object/0"


def test_a_demos_targets_replayed_in_absolute_mode_repeat_the_demo(libero_meshes):
    """The scripted expert's delta commands (relative mode) from init state 0, then the targets `ee_columns` derives
    from them (the goal each command set) sent as absolute OSC goals from the same init state: the hand follows
    the demo to within a few millimetres, and the soup lands in the basket again."""
    from lerobot_magic.data.convert_libero import ee_columns
    from lerobot_magic.envs.libero import absolute_command, agent_state, make_libero_object_env, tool_offset
    from lerobot_magic.experts.libero_object import LiberoObjectExpert, libero_state

    demo = make_libero_object_env(0)
    states, commands, hand = [], [], []
    try:
        demo.init_state_id = 0
        obs, _ = demo.reset(seed=0)
        expert = LiberoObjectExpert()
        for _ in range(200):
            states.append(agent_state(obs))
            commands.append(expert.act(demo))
            obs, _, _, _, info = demo.step(commands[-1])
            hand.append(libero_state(demo)["ee_pos"])
            if info["is_success"]:
                break
        assert info["is_success"]
    finally:
        demo.close()
    _, targets = ee_columns(np.stack(states)[:, :6], np.stack(commands))
    replay = make_libero_object_env(0, control_mode="absolute")
    try:
        replay.init_state_id = 0
        replay.reset(seed=0)
        offset = tool_offset(replay)  # the recorded (hand body) frame -> the grip site OSC controls
        assert abs(np.trace(offset) - 1.0) < 1e-3  # a quarter turn about the tool axis
        error = []
        for target, reached in zip(targets, hand):
            _, _, _, _, info = replay.step(absolute_command(target, offset))
            error.append(np.linalg.norm(libero_state(replay)["ee_pos"] - reached))
        # 1.4 mm at most, measured: the recorded eef position (robosuite's observable) differs from the one OSC
        # added the command to by up to a few tenths of a millimetre per step, so the goals differ by that much
        assert max(error) < 3e-3, f"the replayed hand strays {max(error) * 1000:.2f} mm from the demo's"
        assert info["is_success"]
    finally:
        replay.close()
    with pytest.raises(ValueError, match="7 finite numbers"):
        absolute_command(np.array([0.0, 0.0, np.nan, 0, 0, 0, 1]))


def test_the_libero_segment_env_speaks_the_games_interface(libero_meshes):
    """Episodes on LIBERO's fresh placement for each seed (the same seed, the same scene); the expert's lookahead is
    undone completely (MuJoCo's state and the gripper's integrated command; its own targets, executed afterwards,
    reach the same state); a lookahead from a held object carries it on; takeover is the expert, whose
    segments finish the task; the episode's end is reported and the next one starts on the next seed."""
    from lerobot_magic.envs.maniskill import OBS_ENV_STATE, OBS_TCP_POSE
    from lerobot_magic.game.libero_env import LiberoSegmentEnv

    with pytest.raises(ValueError, match="--env.reward=sparse"):
        LiberoSegmentEnv(TASK, reward_mode="normalized_dense")
    env = LiberoSegmentEnv(TASK, horizon=16, seed=1_000_000, with_expert=True)
    try:
        first = {k: v.copy() for k, v in env.reset().items()}
        assert {k: v.shape for k, v in first.items()} == {"observation.state": (1, 8), OBS_TCP_POSE: (1, 7),
                                                          OBS_ENV_STATE: (1, 10)}
        env.next_seed = 1_000_000
        again = env.reset()
        np.testing.assert_allclose(again[OBS_ENV_STATE], first[OBS_ENV_STATE], atol=1e-6)
        inner = env.env._env.env
        before = inner.sim.get_state().flatten()
        gripper = inner.robots[0].gripper
        opened = np.array(gripper.current_action, copy=True)
        gripper.current_action = np.array([0.3, -0.3])  # half closed: the expert's approach would open it
        lookahead = env.expert_lookahead()
        assert lookahead.num_steps[0] == 16 and lookahead.took_over[0] and not lookahead.done[0]
        np.testing.assert_array_equal(inner.sim.get_state().flatten(), before)
        np.testing.assert_array_equal(gripper.current_action, [0.3, -0.3])  # robosuite integrates it: restored
        gripper.current_action = opened
        replayed = env.run_segment(lookahead.actions)
        assert not replayed.took_over[0]
        for key in (OBS_TCP_POSE, OBS_ENV_STATE):
            np.testing.assert_allclose(replayed.next_obs[key], lookahead.next_obs[key], atol=1e-5, err_msg=key)
        short = env.run_segment(lookahead.actions, max_steps=5)
        assert short.num_steps[0] == 5 and env.episode_steps == 21
        rest_z = float(first[OBS_ENV_STATE][0, 2])
        for _ in range(10):  # the expert until it has lifted the object
            lifted = env.run_segment(lookahead.actions, takeover=np.array([True]), max_steps=8)
            if lifted.next_obs[OBS_ENV_STATE][0, 2] > rest_z + 0.03:
                break
        assert lifted.next_obs[OBS_ENV_STATE][0, 2] > rest_z + 0.03
        # a lookahead from a state where the object is held carries it on (the expert reads its phase from the
        # scene), rather than approaching it afresh with the hand open and dropping it
        carried = env.expert_lookahead()
        assert carried.next_obs[OBS_ENV_STATE][0, 2] > rest_z + 0.03
        for _ in range(20):
            result = env.run_segment(lookahead.actions, takeover=np.array([True]))
            if result.done[0]:
                break
        assert result.terminated[0] and result.success[0, result.num_steps[0] - 1] and result.rewards.sum() == 1.0
        finished = env.drain_finished()
        assert finished == [{"seed": 1_000_000, "length": finished[0]["length"], "success_once": True}]
        assert env.episode_steps == 0 and env.next_seeds == [1_000_002]
    finally:
        env.close()


def test_magic_finetune_plays_on_libero(libero_meshes, tmp_path):
    """Scripted demos -> MAGIC's layout -> the game (A0: learned Teacher, coupling) on LIBERO with its evaluation;
    the flags LIBERO cannot honour are refused by name."""
    from lerobot_magic.data.collect_libero import collect_libero_object
    from lerobot_magic.data.convert_libero import to_magic_layout
    from lerobot_magic.game.loop import Game

    from game_helpers import tiny_game

    collect_libero_object(0, 2, tmp_path / "libero", "local/libero", progress=False)
    to_magic_layout(tmp_path / "libero", tmp_path / "magic")
    common = dict(dataset_root=tmp_path / "magic", dataset_repo_id="local/magic")
    for env, message in (({"num_envs": 2}, "one env"), ({"reward": "dense_potential"}, "sparse")):
        with pytest.raises(ValueError, match=message):
            tiny_game(tmp_path / "refused", env={"task": TASK, **env}, **common).validate()
    cfg = tiny_game(tmp_path / "game", env={"task": TASK}, env_steps=64, learning_starts=16,
                    preset="A0", **common)
    cfg.validate()
    game = Game(cfg)
    summary = game.run()
    assert summary["env_steps"] == 64 and len(game.state["evals"]) == 2
    assert all(e["n_episodes"] == 1 for e in game.state["evals"])
    online = game.online.ordered()
    assert len(online["reward"]) >= 4 and torch.isfinite(online["tau"]).all()
    assert (tmp_path / "game" / "summary.json").exists()
