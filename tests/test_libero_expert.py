"""The scripted LIBERO-Object expert in LeRobot's own `libero` env (meshes from the `[libero]` extra's wheels)."""

import numpy as np
import pytest

from lerobot_magic.envs.libero_assets import LiberoAssetsMissing, libero_assets


@pytest.mark.timeout(300)
def test_the_libero_object_expert_puts_the_soup_in_the_basket():
    """libero_object task 0, init state 0: the expert succeeds (the env's `is_success`, LIBERO's `_check_success`)
    well within LeRobot's 280-step budget (it takes about 125 steps; ~20 s here, most of it building the scene)."""
    try:
        libero_assets()
    except LiberoAssetsMissing as e:
        pytest.skip(f"LIBERO's meshes are not installed: {e}")
    from lerobot_magic.envs.libero import make_libero_object_env
    from lerobot_magic.experts.libero_object import RELEASE, LiberoObjectExpert, libero_state, rollout

    env = make_libero_object_env(0)
    try:
        expert = LiberoObjectExpert()
        steps = rollout(env, expert, init_state=0, max_steps=280)
        assert steps is not None and steps <= 200, f"no success within the budget (steps={steps})"
        assert env._env.env.obj_of_interest == ["alphabet_soup_1", "basket_1"]
        state = libero_state(env)
        # the can lies in the basket's contain region; the expert let go of it
        assert np.abs(state["obj_pos"][:2] - state["basket_pos"][:2]).max() < 0.061
        assert expert.phase >= RELEASE  # RELEASE or RETREAT
    finally:
        env.close()
