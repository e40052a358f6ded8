"""A tiny game configuration shared by the game tests: real ManiSkill PickCube, short episodes, tiny nets."""

from pathlib import Path

from lerobot_magic.game.config import GameConfig, GameEnvConfig, PolicySource

TINY_SOURCE = dict(hidden_dim=32, feature_dim=16, teacher_state_dim=16, num_layers=2, brain_flow_steps=3,
                   muscle_flow_steps=3)
TINY_GAME = dict(env_steps=240, learning_starts=32, batch_size=16, teacher_batch_size=8, eval_episodes=1,
                 log_freq=4, save_freq=10_000, warmup_steps=4, rerun="off", progress=False, query_budget=6)
EPISODE_STEPS = 48  # short episodes: several resets inside a 240-step game


def tiny_game(output_dir: Path, env: dict | None = None, **overrides) -> GameConfig:
    fields = {**TINY_GAME, **overrides}
    return GameConfig(policy=PolicySource(**TINY_SOURCE),
                      env=GameEnvConfig(max_episode_steps=EPISODE_STEPS, **(env or {})), output_dir=output_dir, **fields)


def tiny_game_cli(output_dir: Path, **overrides) -> list[str]:
    fields = {**TINY_GAME, **overrides}
    return ([f"--output_dir={output_dir}", f"--env.max_episode_steps={EPISODE_STEPS}"]
            + [f"--policy.{k}={v}" for k, v in TINY_SOURCE.items()] + [f"--{k}={v}" for k, v in fields.items()])
