#!/bin/bash
# Shared by the PickCube-v1 10-demo commands files (pickcube_n10_clip, _explore, _teacher_learns...): the datasets, the
# translation-invariant checkpoints of pickcube_n10_bad_teacher_commands.sh rebuilt from scratch, and a job queue that
# several lanes share. Sourced, never run; the caller sets C (its claims folder), G (its games folder) and defines
# job() and deps().
export OMP_NUM_THREADS=1
O=outputs/badteacher D=outputs/datasets
mkdir -p $O $D outputs/logs
L() { echo $O/learner_s$1/checkpoints/last/pretrained_model; }
waitfor() { while [ ! -e "$1" ]; do sleep 15; done; }
collect() {  # name num_demos extra...
  [ -d $D/$1/meta ] || .venv/bin/magic-collect --task=PickCube-v1 --num_demos=$2 --workers=1 --seed=0 --output=$D/$1 \
    --repo_id=local/$1 --progress=false "${@:3}" > outputs/logs/collect_$1.log 2>&1
}
train() {  # out dataset num_demos seed (as pickcube_n10_bad_teacher_commands.sh)
  [ -f $1/summary.json ] && return
  rm -rf $1
  .venv/bin/magic-train --dataset_root=$2 --num_demos=$3 --output_dir=$1 --steps=3000 --num_threads=1 --seed=$4 \
    --task=PickCube-v1 --eval_episodes=0 --progress=false --policy.absolute_xy=false '--policy.state_columns=[7,8]' \
    > outputs/logs/train_$(basename $1).log 2>&1
}
transplant() {  # seed teacher_dir name: the seed's learner with another checkpoint's Teacher
  [ -d $O/ckpt_$3_s$1 ] || .venv/bin/python benchmarks/transplant_teacher.py --learner=$(L $1) \
    --teacher=$2/checkpoints/last/pretrained_model --output=$O/ckpt_$3_s$1 > outputs/logs/transplant_$3_s$1.log 2>&1
}
build_job() {  # the builds the bad-Teacher files share: the datasets, the 10-demo Learners, the 50-demo Teachers of the
  # adversarial and noisy_high variants and their transplants into the Learners (each a no-op once built)
  local s=${1##*_s}
  case $1 in
    c10) collect pickcube_10 10 ;;
    cnh50) collect pickcube_nh50 50 --variant=noisy_high --hold_steps=0 ;;
    cadv50) collect pickcube_adv50 50 --variant=adversarial --hold_steps=0 ;;
    learner_s*) train $O/$1 $D/pickcube_10 10 $s ;;
    teacher_adv_s*) train $O/$1 $D/pickcube_adv50 50 $s ;;
    teacher_nh_s*) train $O/$1 $D/pickcube_nh50 50 $s ;;
    ckpt_adv_s*) transplant $s $O/teacher_adv_s$s adv ;;
    ckpt_nh_s*) transplant $s $O/teacher_nh_s$s nh ;;
    *) echo "no job named $1" >&2; return 2 ;;
  esac
}
build_deps() {  # what each of build_job's builds waits for
  local s=${1##*_s}
  case $1 in
    learner_s*) echo c10 ;;
    teacher_nh_s*) echo cnh50 ;;
    teacher_adv_s*) echo cadv50 ;;
    ckpt_adv_s*) echo learner_s$s teacher_adv_s$s ;;
    ckpt_nh_s*) echo learner_s$s teacher_nh_s$s ;;
  esac
}
game() {  # name eval_seed preset ckpt seed extra...: a game into $G/<name>, $GAME_STEPS env steps, its log tagged $GAME_TAG
  local out=$G/$1
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$4 --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --eval_episodes=30 --rerun=off --progress=false --env_steps=${GAME_STEPS:-5000} --eval_freq=2500 \
    --eval_seed=$2 --preset=$3 --seed=$5 --critic_gradient_parts=translation_gripper "${@:6}" \
    --output_dir=$out > outputs/logs/${GAME_TAG:-game}_$1.log 2>&1
}
bt_game() {  # name preset ckpt seed extra...: pickcube_n10_bad_teacher_commands.sh's run() (the whole chart, 5000 env
  # steps, 30 report episodes from 3e6) into $G/<name>, its log tagged $GAME_TAG
  local out=$G/$1
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$3 --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --env_steps=5000 --eval_freq=2500 --eval_episodes=30 --eval_seed=3000000 --rerun=off --progress=false \
    --preset=$2 --seed=$4 "${@:5}" --output_dir=$out > outputs/logs/${GAME_TAG:-game}_$1.log 2>&1
}
run_queue() {  # job...: each lane claims the next unclaimed job (mkdir is atomic); deps come earlier in the list
  mkdir -p $C
  for j in "$@"; do
    mkdir $C/$j 2>/dev/null || continue  # a stopped lane leaves its claim: remove that folder to run the job again
    for d in $(deps $j); do waitfor $C/$d/done; done
    echo "$(date +%T) $j"; job $j && touch $C/$j/done
  done
}
