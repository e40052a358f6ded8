#!/bin/bash
# issue 10, 2026-12-17: the 200-demo Teacher vs the 10-demo Teacher vs A1 on the report seeds, training seeds 0-2.
# 1. a 200-demo Teacher per seed (seed 0: outputs/teacher200, made the day before with --seed=0)
for s in 1 2; do OMP_NUM_THREADS=1 .venv/bin/magic-train --dataset_root=outputs/datasets/pickcube_200 --num_demos=200 --output_dir=outputs/teacher200_s$s --steps=3000 --num_threads=1 --seed=$s --task=PickCube-v1 --eval_episodes=0 --policy.absolute_xy=false '--policy.state_columns=[7,8]'; done
# 2. transplant (seed 0: outputs/tune/ckpt_teacher200)
for s in 1 2; do
  while [ ! -f outputs/teacher200_s$s/summary.json ]; do sleep 20; done
  [ -d outputs/tune/ckpt_teacher200_s$s ] || .venv/bin/python benchmarks/transplant_teacher.py \
     --learner=outputs/demo_curve/pickcube_relxy_n10_s$s/checkpoints/last/pretrained_model \
     --teacher=outputs/teacher200_s$s/checkpoints/last/pretrained_model --output=outputs/tune/ckpt_teacher200_s$s
done
# 3. the games (two lanes, one per core; the lane B coupling run was dropped for time)
export OMP_NUM_THREADS=1
run() {  # name preset ckpt seed extra...
  local name=$1 preset=$2 ckpt=$3 seed=$4; shift 4
  [ -f outputs/report_teacher200/$name/summary.json ] && return
  rm -rf outputs/report_teacher200/$name
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$ckpt --dataset_root=outputs/datasets/pickcube_200 --dataset_repo_id=local/pickcube_200 \
    --num_demos=10 --env_steps=10000 --eval_freq=2500 --eval_episodes=30 --eval_seed=3000000 --rerun=off --progress=false \
    --preset=$preset --seed=$seed "$@" --output_dir=outputs/report_teacher200/$name > outputs/logs/report_$name.log 2>&1
}
L() { echo outputs/demo_curve/pickcube_relxy_n10_s$1/checkpoints/last/pretrained_model; }
T() { echo outputs/tune/ckpt_teacher200_s$1; }
if [ "$1" = A ]; then
  run A0_dir_beta1_teacher200_frozen_s1 A0_dir_beta1 $(T 1) 1 --teacher_lr=0
  run A0_dir_beta1_teacher200_frozen_s2 A0_dir_beta1 $(T 2) 2 --teacher_lr=0
  run A1_s0 A1 $(L 0) 0
  run A1_s2 A1 $(L 2) 2
else
  run A0_dir_beta1_teacher10_frozen_s1 A0_dir_beta1 $(L 1) 1 --teacher_lr=0
  run A0_dir_beta1_teacher10_frozen_s2 A0_dir_beta1 $(L 2) 2 --teacher_lr=0
  run A1_s1 A1 $(L 1) 1
  run A0_teacher200_frozen_s0 A0 $(T 0) 0 --teacher_lr=0
fi
# 4. gather
.venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_teacher200 --h1_against=A1 --runs='{...}'  # labels and folders: docs/results/pickcube_n10_teacher200.json
