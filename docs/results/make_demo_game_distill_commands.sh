#!/bin/bash
# make demo's A0 game at three distillation pulls (--distill_weight 10, the default of the time; 100; 300, FQL's value
# for cube tasks and the LIBERO games'), from one make-demo-like offline checkpoint (3000 magic-train steps at batch
# 256 on datasets/pickcube_state, seed 1001, the defaults of b99702e: the first lane of
# offline_update_game_start_commands.sh), 10 000 env steps, 20 evaluation episodes from seed 1e6 (tuning seeds).
# The weight-10 games are the lanes' own (offline_update_game_start.json); 100 and 300 ran side by side beside them.
#   SEEDS=1001 bash docs/results/offline_update_game_start_commands.sh   # the checkpoint, and the weight-10 game
#   bash docs/results/make_demo_game_distill_commands.sh                 # about 20 min; the 100 and 300 games
set -e
cd "$(dirname "$0")/../.."
CK=${CK:-/tmp/offline_update_game_start/cheap_s1001/train/checkpoints/last/pretrained_model}
OUT=${OUT:-/tmp/dw}
mkdir -p $OUT
for w in 300 100; do
  OMP_NUM_THREADS=1 .venv/bin/magic-finetune --coupling_flow_steps=null --policy.path=$CK --env.task=PickCube-v1 --dataset_root=datasets/pickcube_state \
    --dataset_repo_id=local/pickcube_state --preset=A0 --seed=1001 --env_steps=10000 --eval_episodes=20 --eval_seed=1000000 \
    --eval_freq=2500 --rerun=off --progress=false --distill_weight=$w --output_dir=$OUT/w$w > $OUT/w$w.log 2>&1 &
done
wait
