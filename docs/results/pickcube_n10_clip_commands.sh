#!/bin/bash
# issue 10, 2026-12-20 (fourth session): the Learner's gradient clipped per module (--grad_clip=per_module: Eye, Brain,
# Muscle, Q_task and Q_shaped each bounded by grad_clip_norm on its own) against the joint clip, on PickCube-v1 from 10
# demos, in the best Teacher-guided configuration so far (A0_dir, translation+gripper coupling, the Teacher's direction
# at weight 4: pickcube_n10_critic_parts_commands.sh report_w4) and A1. The checkpoints are rebuilt from scratch with
# the calls of pickcube_n10_bad_teacher_commands.sh (prep, and the 200-demo Teachers of its step good); one game with
# the joint clip checks that they reproduce the committed baseline. Two lanes share one queue, from the repository root:
#   bash docs/results/pickcube_n10_clip_commands.sh run & bash docs/results/pickcube_n10_clip_commands.sh run &
#   bash docs/results/pickcube_n10_clip_commands.sh norms; bash docs/results/pickcube_n10_clip_commands.sh gather
# Run on 2026-12-20 as far as seed 0 (its four games): the logged norms showed the joint clip almost never binds on
# PickCube (A0's total norm 1-6, A1's under 1.3, against the bound 10), so the queue was stopped there (its seed-1 and
# seed-2 claims made by hand) and the cores went to LIBERO task 1, where it binds (libero_object_game_hold step 12).
source docs/results/pickcube_n10_lib.sh  # L, waitfor, collect, train, transplant, run_queue
C=outputs/clip/claims
mkdir -p $C
game() {  # name preset ckpt seed extra...: report seeds, as pickcube_n10_critic_parts_commands.sh report_w4
  local out=outputs/clip/games/$1
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$3 --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --eval_episodes=30 --rerun=off --progress=false --env_steps=5000 --eval_freq=2500 \
    --eval_seed=3000000 --preset=$2 --seed=$4 --critic_gradient_parts=translation_gripper "${@:5}" \
    --output_dir=$out > outputs/logs/clip_$1.log 2>&1
}
W4="--teacher_lr=0 --teacher_direction_weight=4"
job() {  # the job's commands, by name
  case $1 in
    c10) collect pickcube_10 10 ;;
    cadv) collect pickcube_adv50 50 --variant=adversarial --hold_steps=0 ;;
    c200) collect pickcube_200 200 ;;
    learner_s*) train $O/$1 $D/pickcube_10 10 ${1#learner_s} ;;
    teacher_adv_s*) train $O/$1 $D/pickcube_adv50 50 ${1#teacher_adv_s} ;;
    teacher200_s*) train $O/$1 $D/pickcube_200 200 ${1#teacher200_s} ;;
    ckpts_s*) s=${1#ckpts_s}; transplant $s $O/teacher_adv_s$s adv; transplant $s $O/teacher200_s$s t200 ;;
    A1_pm_s*) s=${1#A1_pm_s}; game $1 A1 $(L $s) $s --grad_clip=per_module ;;
    A0_dir_t200_w4_pm_s*) s=${1#A0_dir_t200_w4_pm_s}; game $1 A0_dir $O/ckpt_t200_s$s $s $W4 --grad_clip=per_module ;;
    A0_dir_adv_w4_pm_s*) s=${1#A0_dir_adv_w4_pm_s}; game $1 A0_dir $O/ckpt_adv_s$s $s $W4 --grad_clip=per_module ;;
    A0_dir_t200_w4_joint_s*) s=${1#A0_dir_t200_w4_joint_s}; game $1 A0_dir $O/ckpt_t200_s$s $s $W4 ;;
  esac
}
deps() {  # the jobs a job needs finished
  case $1 in
    learner_s*) echo c10 ;; teacher_adv_s*) echo cadv ;; teacher200_s*) echo c200 ;;
    ckpts_s*) s=${1#ckpts_s}; echo learner_s$s teacher_adv_s$s teacher200_s$s ;;
    A1_pm_s*) echo learner_s${1##*_s} ;;
    A0_*) echo ckpts_s${1##*_s} ;;
  esac
}
if [ "$1" = run ]; then  # each lane claims the next unclaimed job (mkdir is atomic); deps come earlier in the list
  JOBS="c10 cadv c200"
  for s in 0 1 2; do
    JOBS="$JOBS learner_s$s teacher_adv_s$s teacher200_s$s ckpts_s$s A0_dir_t200_w4_pm_s$s A0_dir_adv_w4_pm_s$s A1_pm_s$s"
    [ $s = 0 ] && JOBS="$JOBS A0_dir_t200_w4_joint_s0"
  done
  run_queue $JOBS
elif [ "$1" = norms ]; then  # the Learner's gradient norms (before clipping) in the logged updates, per module
  .venv/bin/python - <<'PY'
import json, statistics
for name in ("A0_dir_t200_w4_pm_s0", "A0_dir_adv_w4_pm_s0", "A1_pm_s0"):
    rows = [r for r in map(json.loads, open(f"outputs/clip/games/{name}/metrics.jsonl")) if "learner/grad_norm" in r]
    keys = [k for k in rows[0] if k.startswith("learner/grad_norm")]
    print(name, len(rows), "logged updates; median / max:",
          {k.split("/")[-1]: (round(statistics.median(r[k] for r in rows), 2), round(max(r[k] for r in rows), 2))
           for k in keys})
PY
else  # (run with seeds [0] only: after seed 0 the queue was stopped, DESIGN.md)
  P=outputs/clip/games
  .venv/bin/python benchmarks/gather_games.py --seeds='[0]' --name=pickcube_n10_clip --h1_against=A1 \
    --note="Seed 0 only (the clip rarely binds on PickCube, see DESIGN.md). Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10, decision rows, --critic_gradient_parts=translation_gripper; pm = --grad_clip=per_module (Eye, Brain, Muscle, Q_task, Q_shaped each clipped to grad_clip_norm 10 on its own), joint = one norm over every Learner parameter (the default; this rerun on checkpoints rebuilt from scratch reproduces pickcube_n10_critic_parts.json's seed-0 game to the digit, 37 / 40 / 43 %); w4 = --teacher_direction_weight=4; frozen transplanted Teachers (200 clean demos, or 50 adversarial); commands in docs/results/pickcube_n10_clip_commands.sh" \
    --runs="{\"A0_dir w4, 200-demo T, pm\": \"$P/A0_dir_t200_w4_pm_s{seed}\", \"A0_dir w4, 200-demo T, joint (rerun)\": \"$P/A0_dir_t200_w4_joint_s{seed}\", \"A0_dir w4, adversarial T, pm\": \"$P/A0_dir_adv_w4_pm_s{seed}\", \"A1, pm\": \"$P/A1_pm_s{seed}\"}"
fi
