#!/bin/bash
# issue 10, 2026-12-24 (third session): mirrored demos (`--policy.mirror_augmentation=true`, lerobot_magic/augmentation.py).
# The positions Learners fail where the cube's yaw relative to the hand is +20..+45 deg (success 0.3-0.7 over nine
# checkpoints) and succeed at -45..-20 (mostly 1.0): the ten demos' relative yaws are -33..+20 deg. A mirror flips that
# sign. Recipe: the positions recipe of pickcube_yaw_aug_commands.sh (the clean 10 demos, 3000 offline steps, one thread,
# absolute_xy=false, the gripper's state columns) plus the mirror. From the repository root, one or two lanes
# (copy this file and the lib first if you will edit the tree while it runs):
#   bash docs/results/pickcube_mirror_commands.sh probe [& bash docs/results/pickcube_mirror_commands.sh probe &]
# Tuning probe: training seeds 0 and 1, tuning seeds 1 000 000..., 50 episodes (positions alone, seed 0: 78 %).
# Report: training seeds 0-2 on the report seeds (3 000 000..., 50 episodes), then the game from each (A0 and A1 at the
# game's defaults, D_E mirrored and turned as offline, 30 report episodes every 5000 env steps, ${GAME_STEPS:-20000}
# env steps), then training seeds 3-5 held out on evaluation seeds 5 000 000...; `extend` resumes each game to 50 000:
#   bash docs/results/pickcube_mirror_commands.sh report [& ... report &], then ... gather_offline, ... gather_game
#   bash docs/results/pickcube_mirror_commands.sh extend [& ... extend &], then ... gather_game
source docs/results/pickcube_n10_lib.sh  # waitfor, run_queue, OMP_NUM_THREADS=1, D
C=outputs/mirror/claims G=outputs/mirror/games
mkdir -p $C $G
learner() { echo outputs/mirror/$1_s$2; }  # name seed
train_mirror() {  # name seed eval_seed mirror(true|false)
  local out=$(learner $1 $2)
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-train --dataset_root=$D/pickcube_10 --num_demos=10 --output_dir=$out --steps=3000 --num_threads=1 \
    --seed=$2 --task=PickCube-v1 --eval_episodes=50 --eval_seed=$3 --progress=false --policy.absolute_xy=false \
    '--policy.state_columns=[7,8]' --policy.yaw_augmentation=positions --policy.mirror_augmentation=$4 \
    > outputs/logs/mirror_$1_s$2.log 2>&1
}
play() {  # preset seed: the game from the seed's report Learner into $G/<preset>_s<seed>
  local out=$G/$1_s$2
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --policy.path=$(learner mirror $2)/checkpoints/last/pretrained_model --dataset_root=$D/pickcube_10 \
    --dataset_repo_id=local/pickcube_10 --num_demos=10 --eval_episodes=30 --rerun=off --progress=false \
    --env_steps=${GAME_STEPS:-20000} --eval_freq=5000 --eval_seed=3000000 --preset=$1 --seed=$2 --output_dir=$out \
    > outputs/logs/mirror_game_$1_s$2.log 2>&1
}
extend() {  # preset seed env_steps: the game resumed (its checkpoint holds buffers, players and RNG) to env_steps
  local out=$G/$1_s$2
  [ "$(.venv/bin/python -c "import json; print(json.load(open('$out/summary.json'))['env_steps'] >= $3)")" = True ] && return
  .venv/bin/magic-finetune --resume=true --policy.path=$(learner mirror $2)/checkpoints/last/pretrained_model \
    --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 --num_demos=10 --eval_episodes=30 --rerun=off \
    --progress=false --env_steps=$3 --eval_freq=5000 --eval_seed=3000000 --preset=$1 --seed=$2 --output_dir=$out \
    > outputs/logs/mirror_game_$1_s$2_$3.log 2>&1
}
job() {
  local s=${1##*_s} m=${1%_s*}
  case $1 in
    c10) build_job c10 ;;
    tune_mirror_s*) train_mirror $m $s 1000000 true ;;
    tune_positions_s*) train_mirror $m $s 1000000 false ;;
    mirror_s*) train_mirror mirror $s $([ $s -ge 3 ] && echo 5000000 || echo 3000000) true ;;
    G_A0_s*|G_A1_s*) play ${m#G_} $s ;;
    X*_A0_s*|X*_A1_s*) m=${m#X}; extend ${m#*_} $s ${m%%_*} ;;
    *) echo "no job named $1" >&2; return 2 ;;
  esac
}
deps() { case $1 in c10) ;; G_*) echo mirror_s${1##*_s} ;; X*) m=${1#X}; echo G_${m#*_} ;; *) echo c10 ;; esac; }
case $1 in
  probe) run_queue c10 tune_mirror_s0 tune_mirror_s1 tune_positions_s1 ;;
  report) run_queue c10 mirror_s0 mirror_s1 mirror_s2 G_A0_s0 G_A1_s0 G_A0_s1 G_A1_s1 G_A0_s2 G_A1_s2 \
    mirror_s3 mirror_s4 mirror_s5 ;;
  extend) run_queue X50000_A0_s0 X50000_A1_s0 X50000_A0_s1 X50000_A1_s1 X50000_A0_s2 X50000_A1_s2 ;;
  gather_game) .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_mirror_game --h1_against=A1 \
    --note="PickCube-v1, 10 clean demos, the positions recipe with mirror_augmentation=true (3000 offline steps); the game's defaults, D_E mirrored and turned as offline; report seeds 3 000 000..., 30 episodes every 5000 env steps; commands in docs/results/pickcube_mirror_commands.sh (report, extend)." \
    --runs="{\"A0\": \"$G/A0_s{seed}\", \"A1\": \"$G/A1_s{seed}\"}" ;;
  *) echo "usage: $0 probe|report|extend|gather_offline|gather_game" >&2; exit 2 ;;
esac
