#!/bin/bash
# issue 10, 2026-12-23: DART-style demos (`magic-collect --variant=perturbed`: the arm runs short detours, each frame
# records what the expert commanded from the state it was pushed to). The 10-demo policy's failures are reaching
# failures (DESIGN.md "Making the game learn"): does showing the expert's corrections from off-path states help the
# Learner offline, the Teacher's direction, and the game?
# Tuning (seed 0, tuning seeds 1 000 000..., 50 episodes): detours of 5 cm over 12 steps started with probability 0.03
# per step (outputs/datasets/pickcube_pert5cm10: 26 % against the clean demos' 38 %) and of 4 cm over 8 steps at 0.015
# (44 %; the preset since), each collected by registering the variant in-process and trained as `train` below with
# --eval_seed=1000000.
# Report: seeds 0-2, report seeds 3 000 000..., 50 episodes offline; the clean row is pickcube_relxy_demo_curve.json's
# (the same recipe on the same 10 seeds' clean demos). Then the Teacher's direction alone (the outcome probe: the
# game's own training episodes, no update, seed 0), and the game from these Learners: A0_dir_outcome_sceptical with
# the Learner's own Teacher training, and A1, 5000 env steps, 30 report episodes, seeds 0-2. One or two lanes share a
# queue, from the repository root (copy this file and the lib first if you will edit the tree while it runs):
#   bash docs/results/pickcube_dart_commands.sh report [& bash docs/results/pickcube_dart_commands.sh report &]
#   bash docs/results/pickcube_dart_commands.sh gather
source docs/results/pickcube_n10_lib.sh  # waitfor, bt_game, run_queue, OMP_NUM_THREADS=1
C=outputs/dart/claims G=outputs/dart/games
mkdir -p $C $G
P=outputs/dart/pert10_s
train() {  # out dataset seed eval_seed
  [ -f $1/summary.json ] && return
  rm -rf $1
  .venv/bin/magic-train --dataset_root=$2 --num_demos=10 --output_dir=$1 --steps=3000 --num_threads=1 --seed=$3 \
    --task=PickCube-v1 --eval_episodes=50 --eval_seed=$4 --progress=false --policy.absolute_xy=false \
    '--policy.state_columns=[7,8]' > outputs/logs/dart_$(basename $1).log 2>&1
}
GAME_TAG=dart
dart_game() {  # name preset seed extra...: the lib's bt_game from the seed's perturbed-demo Learner, D_E = those demos
  # (a flag given twice: the last one wins)
  bt_game $1 $2 $P$3/checkpoints/last/pretrained_model $3 --dataset_root=$D/pickcube_pert10 \
    --dataset_repo_id=local/pickcube_pert10 "${@:4}"
}
job() {
  local s=${1##*_s}
  case $1 in
    cpert10) [ -d $D/pickcube_pert10/meta ] || .venv/bin/magic-collect --task=PickCube-v1 --num_demos=10 --workers=1 \
      --seed=0 --variant=perturbed --output=$D/pickcube_pert10 --repo_id=local/pickcube_pert10 --progress=false \
      > outputs/logs/collect_pickcube_pert10.log 2>&1 ;;
    learner_s*) train $P$s $D/pickcube_pert10 $s 3000000 ;;
    probe_s0) dart_game probe_own_0.04_s0 A0_dir_outcome 0 --eval_episodes=1 --eval_freq=0 --env_steps=10000 \
      --learning_starts=100000000 --teacher_lr=0 --outcome_step=0.04 --critic_gradient_parts=translation_gripper ;;
    scep_own_s*) dart_game $1 A0_dir_outcome_sceptical $s --outcome_step=0.04 ;;
    A1_s*) dart_game $1 A1 $s ;;
  esac
}
deps() {
  local s=${1##*_s}
  case $1 in
    learner_s*) echo cpert10 ;;
    probe_s0) echo learner_s0 ;;
    scep_own_s*|A1_s*) echo learner_s$s ;;
  esac
}
if [ "$1" = report ]; then
  run_queue cpert10 learner_s0 learner_s1 learner_s2 probe_s0 scep_own_s0 A1_s0 scep_own_s1 A1_s1 scep_own_s2 A1_s2
fi
if [ "$1" = gather ]; then
  .venv/bin/python - <<'PY'
import json, pathlib, statistics
runs = [json.loads(pathlib.Path(f"outputs/dart/pert10_s{s}/summary.json").read_text()) for s in (0, 1, 2)]
probe = json.loads(pathlib.Path("outputs/dart/games/probe_own_0.04_s0/summary.json").read_text())["outcome_trial"]
tune = {name: json.loads(pathlib.Path(f"outputs/dart/{name}_tune_s0/summary.json").read_text())["success_once"]
        for name in ("pert5cm10", "pertsmall10") if pathlib.Path(f"outputs/dart/{name}_tune_s0/summary.json").exists()}
once = [r["success_once"] for r in runs]
out = {"task": "PickCube-v1", "num_demos": 10, "steps": 3000, "eval_seed": 3000000, "eval_episodes": 50,
       "machine": "2 CPU cores, no GPU", "command": "bash docs/results/pickcube_dart_commands.sh report",
       "perturbed": {"success_once_per_seed": once, "success_once_mean": statistics.mean(once),
                     "success_once_std": statistics.pstdev(once),
                     "success_at_end_per_seed": [r["success_at_end"] for r in runs],
                     "num_frames": runs[0]["num_frames"]},
       "clean_reference": "docs/results/pickcube_relxy_demo_curve.json (10 demos, the same recipe)",
       "tuning_seed0_tuning_seeds": {**tune, "clean (DESIGN.md, 2026-12-16)": 0.38},
       "probe_seed0_own_teacher_4cm": {**probe, "plain_success": probe["successes"][0] / probe["episodes"][0],
                                       "steered_success": probe["successes"][1] / probe["episodes"][1]}}
pathlib.Path("docs/results/pickcube_dart_offline.json").write_text(json.dumps(out, indent=2))
print(json.dumps(out, indent=2))
PY
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_dart_game --h1_against="A1, perturbed demos" \
    --note="The game from each training seed's 10-demo Learner trained on perturbed (DART) demos, D_E = those demos; 5000 env steps, 30 report episodes from 3 000 000, --outcome_step=0.04, the whole unroll, distill_weight 10; commands in docs/results/pickcube_dart_commands.sh" \
    --runs="{\"A0_dir_outcome_sceptical, own Teacher, perturbed demos\": \"$G/scep_own_s{seed}\",
      \"A1, perturbed demos\": \"$G/A1_s{seed}\"}" \
    --earlier='{"docs/results/pickcube_n10_direction_own.json": ["A0_dir_outcome_sceptical, own 10-demo Teacher", "A1 (distill_weight 300)"]}'
fi
