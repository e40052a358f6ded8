#!/bin/bash
# issue 10, 2026-12-21: exploration noise on the acting subgoal (--explore_noise, metres of Gaussian noise on the
# subgoal's translation in the online episodes, as DDPG / TD3 explore). Every online row so far held one subgoal per
# state, close to the policy's own, so grad_g Q_task was not constrained by data (DESIGN.md "What makes grad_g Q_task
# informative"). PickCube-v1 from 10 demos, the translation-invariant checkpoints of pickcube_n10_bad_teacher_commands.sh
# rebuilt from scratch (as pickcube_n10_clip_commands.sh did, reproducing the committed games to the digit), the
# settings of pickcube_n10_critic_parts_commands.sh report_w4 (translation+gripper parts, 5000 env steps, 30 episodes).
#   tune:   seed 0 on the tuning seeds (1 000 000...), A1 at sigma 0 / 0.01 / 0.03
#   report: seeds 0-2 on the report seeds (3 000 000...), A1 and A0_dir w4 (200-demo Teacher frozen) at the sigma
#           written to outputs/explore/sigma after the tuning; the sigma = 0 baselines are the committed games of
#           pickcube_n10_critic_parts.json ("A1, tg", "A0_dir w4, 200-demo T, tg").
# Two lanes share one queue, from the repository root:
#   bash docs/results/pickcube_n10_explore_commands.sh run & bash docs/results/pickcube_n10_explore_commands.sh run &
#   bash docs/results/pickcube_n10_explore_commands.sh gather
source docs/results/pickcube_n10_lib.sh  # L, waitfor, collect, train, transplant, game, run_queue
C=outputs/explore/claims G=outputs/explore/games
mkdir -p $C $G
GAME_STEPS=5000 GAME_TAG=explore  # game() of the lib
W4="--teacher_lr=0 --teacher_direction_weight=4"
sigma() { waitfor outputs/explore/sigma; cat outputs/explore/sigma; }
job() {
  case $1 in
    c10) collect pickcube_10 10 ;;
    c200) collect pickcube_200 200 ;;
    learner_s*) train $O/$1 $D/pickcube_10 10 ${1#learner_s} ;;
    teacher200_s*) train $O/$1 $D/pickcube_200 200 ${1#teacher200_s} ;;
    ckpts_s*) s=${1#ckpts_s}; transplant $s $O/teacher200_s$s t200 ;;
    tune_A1_x*) x=${1#tune_A1_x}; game $1 1000000 A1 $(L 0) 0 --explore_noise=$x ;;
    A1_x_s*) s=${1#A1_x_s}; x=$(sigma); game A1_x${x}_s$s 3000000 A1 $(L $s) $s --explore_noise=$x ;;
    A0_dir_t200_w4_x_s*) s=${1#A0_dir_t200_w4_x_s}; x=$(sigma)
      game A0_dir_t200_w4_x${x}_s$s 3000000 A0_dir $O/ckpt_t200_s$s $s $W4 --explore_noise=$x ;;
  esac
}
deps() {
  case $1 in
    learner_s*) echo c10 ;; teacher200_s*) echo c200 ;;
    ckpts_s*) s=${1#ckpts_s}; echo learner_s$s teacher200_s$s ;;
    tune_*) echo learner_s0 ;;
    A1_x_s*) echo learner_s${1##*_s} ;;
    A0_*) echo ckpts_s${1##*_s} ;;
  esac
}
if [ "$1" = run ]; then  # each lane claims the next unclaimed job (mkdir is atomic); deps come earlier in the list
  JOBS="c10 c200 learner_s0 tune_A1_x0.0 tune_A1_x0.01 tune_A1_x0.03 learner_s1 learner_s2 teacher200_s0 teacher200_s1"
  JOBS="$JOBS teacher200_s2 ckpts_s0 ckpts_s1 ckpts_s2"
  for s in 0 1 2; do JOBS="$JOBS A1_x_s$s A0_dir_t200_w4_x_s$s"; done
  run_queue $JOBS
elif [ "$1" = spread ]; then  # how far the acting subgoal varies at a state without exploration (64 draws of z, 40 states)
  .venv/bin/python - <<'PY'
import torch
from lerobot.policies.factory import make_pre_post_processors
import lerobot_policy_magic  # noqa: F401
from lerobot_policy_magic import MagicPolicy
from lerobot_magic.game.config import GameConfig
from lerobot_magic.game.players import Players
from lerobot_magic.game.replay import demo_transitions
torch.set_num_threads(1); torch.manual_seed(0)
ck = "outputs/badteacher/learner_s0/checkpoints/last/pretrained_model"
policy = MagicPolicy.from_pretrained(ck); policy.config.brain_actor = "one_step"  # as the game acts
pre, _ = make_pre_post_processors(policy.config, pretrained_path=ck)
c = policy.config
rows = demo_transitions("outputs/datasets/pickcube_200", "local/pickcube_200", c.horizon, c.time_shift, c.gamma,
                        c.position_scale, policy.obs_keys, num_demos=200, decision_steps=c.n_action_steps)
players = Players(policy, pre, GameConfig(dataset_root="outputs/datasets/pickcube_10"))
spread = []
for i in torch.arange(0, rows["reward"].shape[0], 97)[:40]:
    obs = {k[4:]: v[i : i + 1].repeat_interleave(64, 0) for k, v in rows.items() if k.startswith("obs/")}
    spread.append(players.decide(obs).subgoal[:, :3].std(0).norm().item() * c.position_scale)
spread.sort()
print(f"subgoal translation spread over z (m): median {spread[len(spread) // 2]:.5f}, min {spread[0]:.5f}, max {spread[-1]:.5f}")
PY
elif [ "$1" = tune_extra ]; then  # run by hand beside the queue: more Q_task fitting, and self-imitation with exploration
  game tune_A1_x0.01_tc8 1000000 A1 $(L 0) 0 --explore_noise=0.01 --task_critic_updates=8
  game tune_A1_x0.03_join 1000000 A1 $(L 0) 0 --explore_noise=0.03 --successes_join_demos=frames
elif [ "$1" = probe ]; then  # the tuning games' critics on the Learner's own states against the expert's lookahead
  .venv/bin/python benchmarks/teacher_on_policy.py --checkpoints="[$G/tune_A1_x0.0/checkpoints/last/pretrained_model,$G/tune_A1_x0.01/checkpoints/last/pretrained_model,$G/tune_A1_x0.03/checkpoints/last/pretrained_model]" \
    --episodes=30 --output_dir=outputs/explore --name=on_policy_tune
  .venv/bin/python benchmarks/teacher_on_policy.py --checkpoints="[$G/tune_A1_x0.01_tc8/checkpoints/last/pretrained_model]" \
    --episodes=30 --output_dir=outputs/explore --name=on_policy_tune_tc8
elif [ "$1" = tuning_json ]; then  # the tuning games and the probes in one results file
  .venv/bin/python - <<'PY'
import json
from pathlib import Path
G = Path("outputs/explore/games")
probes = {}
for f in ("on_policy_tune", "on_policy_tune_tc8"):
    for ck, v in json.loads(Path(f"outputs/explore/{f}.json").read_text())["checkpoints"].items():
        probes[ck.split("/")[3]] = {part: v["summary"][part] for part in ("all", "failed_episodes", "before_grasp")}
runs = {}
for run in sorted(G.glob("tune_*")):
    summary = json.loads((run / "summary.json").read_text())
    runs[run.name] = {"evals": summary["evals"], "critic_auc": summary.get("critic_auc"),
                      "on_policy": probes.get(run.name)}
out = {"what": "PickCube-v1 from 10 demos, A1 from the seed-0 translation-invariant checkpoint, tuning seeds 1 000 000..., "
               "30 episodes, 5000 env steps; x = --explore_noise (metres), tc8 = --task_critic_updates=8, join = "
               "--successes_join_demos=frames; on_policy = benchmarks/teacher_on_policy.py on the game's last checkpoint "
               "(30 tuning episodes; critic_cos = cos(grad_g Q_task, the oracle's pulled-back direction) in the 7-D tangent)",
       "commands": "docs/results/pickcube_n10_explore_commands.sh (run, tune_extra, probe)", "runs": runs}
Path("docs/results/pickcube_n10_explore_tuning.json").write_text(json.dumps(out, indent=1))
print({k: ([round(e["success_once"] * 100) for e in v["evals"]], v["on_policy"] and v["on_policy"]["failed_episodes"]["critic_cos_mean"]) for k, v in runs.items()})
PY
else
  x=$(cat outputs/explore/sigma)
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_explore --h1_against="A1, x$x" \
    --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10, decision rows, --critic_gradient_parts=translation_gripper; x = --explore_noise (metres); w4 = --teacher_direction_weight=4 with the 200-demo Teacher frozen; the sigma = 0 baselines are pickcube_n10_critic_parts.json's A1, tg and A0_dir w4, 200-demo T, tg; commands in docs/results/pickcube_n10_explore_commands.sh" \
    --runs="{\"A1, x$x\": \"$G/A1_x${x}_s{seed}\", \"A0_dir w4, 200-demo T, x$x\": \"$G/A0_dir_t200_w4_x${x}_s{seed}\"}"
fi
