"""Does the Teacher know better than the Learner where the Learner goes wrong?

    .venv/bin/python benchmarks/teacher_on_policy.py \
        --checkpoints='[outputs/demo_curve/pickcube_relxy_n10_s0/checkpoints/last/pretrained_model]' --episodes=30

The game can only gain from the Teacher where the Teacher's reward field prefers what the expert would
do over what the Learner does, on the Learner's own states. This rolls a checkpoint out the way the game
acts (the one-step Brain by default, re-planning every `n_action_steps`) and, at every decision, asks the
scripted expert for its segment from the same state (`SegmentEnv.expert_lookahead`, undone afterwards).
Per decision it records
  ranks_expert_higher   R_T(tau_expert) > R_T(tau_learner): the learned reward prefers the expert's plan
  teacher_cos           cos(v_T, v_oracle) in the 7-D tangent chart, v_T = J^T v~_T (the Teacher's direction
                        pulled back through the Muscle, as the coupling sees it) and v_oracle = J^T (tau_E - tau)
                        (the direction A4's oracle Teacher gives): does the Teacher point where the expert is?
  critic_cos            cos(grad_g Q_task, v_oracle): does the task critic?
  critic_cos_position   the same for the translation part alone, critic_cos_rotation for the rotation part;
  critic_gripper_agrees grad_g Q_task's gripper component has v_oracle's sign (which part of the chart is wrong?)
  beta                  the checkpoint's coupling at (s, g) (after its warm-up)
  subgoal_error_m       |x_g - x_g_expert|: how far the Learner's subgoal lies from the expert's
and summarises them over all decisions, over those "off plan" (the Learner's subgoal more than 2 cm from the
expert's), by episode outcome (succeeded / failed) and by whether the hand already holds the
cube (LIBERO, `--task=libero_object/<i>`: whether the object is lifted 2 cm, in `LiberoSegmentEnv`), and reports
beta_t's mean where the Teacher's direction is right (teacher_cos > 0) and where it is wrong. Random directions
give a cosine of 0 on average (spread 1/sqrt(7) = 0.38). Writes
docs/results/<name>.json.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_magic.scripts.cli import parse_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class TeacherOnPolicyConfig:
    checkpoints: list[str] = field(default_factory=list)  # pretrained_model folders
    task: str = "PickCube-v1"
    episodes: int = 30
    seed: int = 1_000_000  # tuning seeds by default
    brain_actor: str = "one_step"  # the game's acting Brain under the fql actor; "flow" as offline evaluation
    # the FM head's direction read at these path times too (teacher_cos_t<t>); teacher_cos is at the config's time
    direction_times: list[float] = field(default_factory=list)
    num_threads: int = 1
    output_dir: Path = REPO_ROOT / "docs" / "results"
    name: str = "teacher_on_policy"
    progress: bool = True


def cosine(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.nn.functional.cosine_similarity(a, b, dim=-1, eps=1e-8)


def score_decision(policy, decision, tau_expert: torch.Tensor, direction_times: list[float] = ()) -> dict:
    """The per-decision figures (module docstring) of one Brain decision (game/players.py's `Decision`, one
    row) against the expert's segment `tau_expert` (1, H, 10) from the same state."""
    from lerobot_magic.envs.maniskill import OBS_TCP_POSE
    from lerobot_magic.learner.objective import coupling_beta_at
    from lerobot_magic.segments import TANGENT_PARTS, actions_to_segment, subgoal_of, tangent_covector

    c = policy.config
    tcp = decision.batch[OBS_TCP_POSE]
    tau_learner = actions_to_segment(torch.from_numpy(decision.actions), tcp, c.position_scale)
    s, g = decision.features, decision.subgoal
    teacher_obs = policy.teacher_obs_of(decision.batch)
    with torch.no_grad():
        r_learner = policy.teacher.reward(teacher_obs, tau_learner)
        r_expert = policy.teacher.reward(teacher_obs, tau_expert)
    noise = policy.muscle.draw_noise(s)  # one draw: every direction is pulled back through the same map

    def pulled_back(direction) -> torch.Tensor:
        v, _ = policy.muscle.pullback(s, g, tcp, direction, noise=noise, num_steps=c.coupling_flow_steps)
        return v

    v_teacher_raw = pulled_back(lambda t: policy.teacher.direction(teacher_obs, t))
    v_oracle = tangent_covector(g, pulled_back(lambda t: tau_expert - t))
    v_teacher = tangent_covector(g, v_teacher_raw)
    grad_q = tangent_covector(g, policy.critic.task_value_gradient(s, g))
    at_times = {}
    features = policy.teacher.encoder(teacher_obs) if direction_times else None
    for t_dir in direction_times:
        v_t = pulled_back(lambda t: policy.teacher.fm.direction(features, t, t_dir))
        at_times[f"teacher_cos_t{t_dir:g}"] = float(cosine(tangent_covector(g, v_t), v_oracle)[0])
    beta = coupling_beta_at(policy, s, g, v_teacher_raw, r_learner, step=c.warmup_steps)  # after the warm-up
    g_expert = subgoal_of(tau_expert)
    part_cos = lambda part: float(cosine(grad_q[:, TANGENT_PARTS[part]], v_oracle[:, TANGENT_PARTS[part]])[0])  # noqa: E731
    grip = TANGENT_PARTS["gripper"].start
    return {"ranks_expert_higher": bool(r_expert[0] > r_learner[0]),
            "r_teacher_learner": float(r_learner[0]), "r_teacher_expert": float(r_expert[0]),
            "teacher_cos": float(cosine(v_teacher, v_oracle)[0]), "critic_cos": float(cosine(grad_q, v_oracle)[0]),
            "critic_cos_position": part_cos("translation"), "critic_cos_rotation": part_cos("rotation"),
            "critic_gripper_agrees": bool(float(grad_q[0, grip] * v_oracle[0, grip]) > 0),
            "teacher_critic_cos": float(cosine(v_teacher, grad_q)[0]), "beta": float(beta[0]),
            "subgoal_error_m": float((g[0, :3] - g_expert[0, :3]).norm()) * c.position_scale, **at_times}


def measure(policy, pre, args: TeacherOnPolicyConfig) -> list[dict]:
    """One row per decision of `args.episodes` episodes."""
    from dataclasses import replace

    from lerobot_magic.envs.libero import libero_task_id
    from lerobot_magic.envs.maniskill import OBS_ENV_STATE, OBS_TCP_POSE
    from lerobot_magic.game.config import GameConfig
    from lerobot_magic.game.players import Players
    from lerobot_magic.game.replay import to_tensor_obs
    from lerobot_magic.game.segment_env import SegmentEnv
    from lerobot_magic.segments import actions_to_segment

    policy.config = replace(policy.config, brain_actor=args.brain_actor)
    players = Players(policy, pre, GameConfig(teacher="learned"))
    c = policy.config
    if libero_task_id(args.task) is not None:
        from lerobot_magic.game.libero_env import LiberoSegmentEnv

        env = LiberoSegmentEnv(args.task, horizon=c.horizon, seed=args.seed, with_expert=True)

        def holding() -> bool:  # LIBERO: the object lifted 2 cm above where the episode found it
            return bool(env.obs[OBS_ENV_STATE][0, 2] > env.object_rest_z + 0.02)
    else:
        env = SegmentEnv(args.task, horizon=c.horizon, seed=args.seed, with_expert=True)
        sim = env.unwrapped

        def holding() -> bool:
            return bool(sim.agent.is_grasping(sim.cube)[0]) if hasattr(sim, "cube") else False
    rows: list[dict] = []
    env.reset()
    episode, episode_rows = 0, []
    bar = tqdm(total=args.episodes, desc="episodes", disable=not args.progress)
    try:
        while episode < args.episodes:
            obs = to_tensor_obs({k: env.obs[k] for k in c.input_features})
            grasped = holding()
            decision = players.decide(obs)
            lookahead = env.expert_lookahead()
            tau_expert = actions_to_segment(torch.from_numpy(lookahead.actions), obs[OBS_TCP_POSE], c.position_scale)
            episode_rows.append({"grasped": grasped, **score_decision(policy, decision, tau_expert, args.direction_times)})
            result = env.run_segment(decision.actions, max_steps=c.n_action_steps)
            if result.done[0]:
                succeeded = bool(env.drain_finished()[-1]["success_once"])
                rows.extend({"episode": episode, "succeeded": succeeded, **row} for row in episode_rows)
                episode, episode_rows = episode + 1, []
                bar.update(1)
    finally:
        bar.close()
        env.close()
    return rows


# A decision is "off plan" where the Learner's subgoal lies more than this from the expert's: a correction worth
# making. Nearer, the direction to the expert's plan is the size of the Muscle's own noise, and right / wrong a coin.
OFF_PLAN_M = 0.02


def _mean(values: np.ndarray) -> float | None:
    return round(float(values.mean()), 4) if len(values) else None


def summarise(rows: list[dict]) -> dict:
    def stats(selected: list[dict]) -> dict:
        if not selected:
            return {"decisions": 0}
        col = lambda k: np.array([r[k] for r in selected], dtype=float)  # noqa: E731
        by_time = {f"{k}_mean": round(float(col(k).mean()), 3) for k in selected[0] if k.startswith("teacher_cos_t")}
        return {"decisions": len(selected), **by_time,
                "ranks_expert_higher": round(float(col("ranks_expert_higher").mean()), 3),
                "teacher_cos_mean": round(float(col("teacher_cos").mean()), 3),
                "teacher_cos_positive": round(float((col("teacher_cos") > 0).mean()), 3),
                "critic_cos_mean": round(float(col("critic_cos").mean()), 3),
                "critic_cos_positive": round(float((col("critic_cos") > 0).mean()), 3),
                **{f"{k}_mean": round(float(col(k).mean()), 3) for k in
                   ("critic_cos_position", "critic_cos_rotation", "critic_gripper_agrees") if k in selected[0]},
                "teacher_critic_cos_mean": round(float(col("teacher_critic_cos").mean()), 3),
                "beta_mean": round(float(col("beta").mean()), 4),
                # does beta_t fall where the Teacher is wrong? its mean where the Teacher's direction points
                # toward the expert's plan (cos > 0) and where it points away
                "beta_mean_teacher_right": _mean(col("beta")[col("teacher_cos") > 0]),
                "beta_mean_teacher_wrong": _mean(col("beta")[col("teacher_cos") <= 0]),
                "subgoal_error_m_median": round(float(np.median(col("subgoal_error_m"))), 4)}

    groups = {"all": rows,
              "off_plan": [r for r in rows if r["subgoal_error_m"] > OFF_PLAN_M],
              "failed_episodes": [r for r in rows if not r["succeeded"]],
              "succeeded_episodes": [r for r in rows if r["succeeded"]],
              "before_grasp": [r for r in rows if not r["grasped"]],
              "holding": [r for r in rows if r["grasped"]]}
    episodes = {r["episode"]: r["succeeded"] for r in rows}
    return {"episodes": len(episodes), "succeeded": int(sum(episodes.values())),
            **{name: stats(selected) for name, selected in groups.items()}}


def main() -> None:
    import lerobot_policy_magic  # noqa: F401  (registers the policy)
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    from lerobot_magic.envs.maniskill import ensure_vulkan_icd

    args = parse_config(TeacherOnPolicyConfig, "benchmarks/teacher_on_policy.py")
    if not args.checkpoints:
        raise SystemExit("benchmarks/teacher_on_policy.py: --checkpoints='[<pretrained_model>, ...]' is required")
    ensure_vulkan_icd()
    torch.set_num_threads(args.num_threads)
    result = {"task": args.task, "seed": args.seed, "episodes": args.episodes, "brain_actor": args.brain_actor,
              "checkpoints": {}}
    for path in args.checkpoints:
        policy = MagicPolicy.from_pretrained(path)
        policy.eval()
        pre, _ = make_pre_post_processors(policy.config, pretrained_path=path)
        torch.manual_seed(args.seed)
        rows = measure(policy, pre, args)
        result["checkpoints"][path] = {"summary": summarise(rows), "decisions": rows}
        print(path, json.dumps(result["checkpoints"][path]["summary"], indent=1), flush=True)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    out = args.output_dir / f"{args.name}.json"
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
