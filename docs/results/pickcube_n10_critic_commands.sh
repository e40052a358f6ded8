#!/bin/bash
# issue 10, 2026-12-20: what makes grad_g Q_task informative (frame rows, extra Q_task updates), and the game at
# its 50 000-env-step budget. Needs the checkpoints, Teachers and datasets of pickcube_n10_bad_teacher_commands.sh
# (step prep, and the transplants of steps games / good). Steps, from the repository root (1 thread each, at
# most two side by side on the 2 cores):
#   bash docs/results/pickcube_n10_critic_commands.sh tune A & bash ... tune B      (A1 games on the tuning seeds)
#   bash docs/results/pickcube_n10_critic_commands.sh probe                         (critic_probe, teacher_on_policy)
#   bash docs/results/pickcube_n10_critic_commands.sh long A0 & bash ... long A1    (50 000 env steps, seed 0)
#   bash docs/results/pickcube_n10_critic_commands.sh coupling A & bash ... coupling B
#   bash docs/results/pickcube_n10_critic_commands.sh gather
export OMP_NUM_THREADS=1
step=$1 lane=$2
B=outputs/badteacher
L() { echo $B/learner_s$1/checkpoints/last/pretrained_model; }
G=".venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --dataset_root=outputs/datasets/pickcube_10 --dataset_repo_id=local/pickcube_10 --num_demos=10 \
  --eval_episodes=30 --rerun=off --progress=false"
mkdir -p outputs/logs
run() {  # output_dir flags...: skip a finished run, restart an unfinished one
  local out=$1; shift
  [ -f $out/summary.json ] && return
  rm -rf $out
  $G "$@" --output_dir=$out > outputs/logs/$(basename $(dirname $out))_$(basename $out).log 2>&1
}
T=outputs/frames/tune
tune() { run $T/$1 --policy.path=$(L 0) --env_steps=5000 --eval_freq=2500 --eval_seed=1000000 --seed=0 "${@:2}"; }
report() {  # name preset ckpt seed extra...: the report seeds, as the bad-Teacher experiment's games
  run outputs/frames/games/$1 --policy.path=$3 --env_steps=5000 --eval_freq=2500 --eval_seed=3000000 --preset=$2 \
    --seed=$4 --online_rows=frames --task_critic_updates=16 "${@:5}"
}
if [ "$step" = tune ]; then
  if [ "$lane" = A ]; then
    tune A1_frames_u2 --preset=A1 --online_rows=frames
    tune A1_dec_u2 --preset=A1
    tune A1_frames_tc16 --preset=A1 --online_rows=frames --task_critic_updates=16
  else
    tune A1_frames_u8 --preset=A1 --online_rows=frames --updates_per_segment=8
  fi
elif [ "$step" = probe ]; then
  .venv/bin/python benchmarks/critic_probe.py --games="[$T/A1_dec_u2,$T/A1_frames_u2,$T/A1_frames_u8]" \
    --heldout_root=outputs/datasets/pickcube_200 --heldout_repo_id=local/pickcube_200 --progress=false \
    --name=critic_probe_pickcube_n10
  .venv/bin/python benchmarks/teacher_on_policy.py --episodes=30 --progress=false --name=teacher_on_policy_frames \
    --checkpoints="[$T/A1_dec_u2/checkpoints/last/pretrained_model,$T/A1_frames_u2/checkpoints/last/pretrained_model,$T/A1_frames_tc16/checkpoints/last/pretrained_model]"
elif [ "$step" = long ]; then  # the game as shipped (decision rows, 2 updates per decision), lane = A0 or A1
  run outputs/long/${lane}_s0 --policy.path=$(L 0) --env_steps=50000 --eval_freq=10000 --eval_seed=3000000 \
    --save_freq=10000 --preset=$lane --seed=0
elif [ "$step" = coupling ]; then  # A0_dir with frame rows and 16 extra Q_task updates, a frozen Teacher
  t200() { report A0_dir_t200_s$1 A0_dir $B/ckpt_t200_s$1 $1 --teacher_lr=0; }
  adv() { report A0_dir_adv_s$1 A0_dir $B/ckpt_adv_s$1 $1 --teacher_lr=0; }
  if [ "$lane" = A ]; then t200 0; adv 0; t200 1; else adv 1; t200 2; adv 2; fi
else
  P=outputs/frames/games Q=$B/games
  .venv/bin/python benchmarks/gather_games.py --seeds='[0]' --name=pickcube_n10_game_50k --h1_against=A1 \
    --note="PickCube-v1, the seed-0 clean 10-demo checkpoint (37 % on these seeds), the game as shipped (decision rows, 2 Learner updates per 8-step decision, distill_weight 10, the checkpoint's own learned Teacher for A0), 50 000 env steps, evaluated every 10 000 on 30 report seeds 3 000 000...; one training seed; commands in docs/results/pickcube_n10_critic_commands.sh" \
    --runs='{"A0": "outputs/long/A0_s{seed}", "A1": "outputs/long/A1_s{seed}"}'
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_critic_coupling --h1_against=A1 \
    --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10; A0_dir with --online_rows=frames --task_critic_updates=16 (frames+tc16) and a frozen transplanted Teacher T (trained on 200 clean demos, or on 50 adversarial ones), against the same presets with decision rows and no extra Q_task updates (pickcube_n10_bad_teacher_commands.sh); commands in docs/results/pickcube_n10_critic_commands.sh" \
    --runs="{\"A0_dir, 200-demo T, frames+tc16\": \"$P/A0_dir_t200_s{seed}\",
      \"A0_dir, adversarial T, frames+tc16\": \"$P/A0_dir_adv_s{seed}\",
      \"A0_dir, 200-demo T\": \"$Q/A0_dir_t200_s{seed}\", \"A0_dir, adversarial T\": \"$Q/A0_dir_adv_s{seed}\",
      \"A0_dir_beta1, 200-demo T\": \"$Q/A0_dir_beta1_t200_s{seed}\", \"A1\": \"$Q/A1_s{seed}\"}"
fi
