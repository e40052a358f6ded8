#!/bin/bash
# issue 12 / 10, 2026-12-19: why the LIBERO game wrecked a 20/20 policy, and the games with a stronger BC anchor.
# Lanes ran side by side on the 2 cores (one thread each); every call reuses what an earlier one finished.
export OMP_NUM_THREADS=1
B=".venv/bin/python benchmarks/libero_object.py --coupling_flow_steps=null --eval_seed=3000000 --env_steps=2500 --eval_freq=2500"
H="$B --output_dir=outputs/libero_magic"
# 1. datasets and offline checkpoints (clean Learners; the adversarial demos' Teachers), task 0, seeds 0 and 1
$H --tasks='[0]' --variants='[clean]' --seeds='[0,1]' --presets='[]' --name=_s01
$H --tasks='[0]' --variants='[adversarial]' --seeds='[0,1]' --presets='[]' --name=_s01adv
# 2. the diagnosis: seed 1's clean checkpoint, tuning seeds 1 000 000, 20 placements, evaluated at 1250 and 2500
#    (run before the A1 actor climbed Q_task: commit 76836d1's game)
CK=outputs/libero_magic/train_task0_clean_s1/checkpoints/last/pretrained_model
G=".venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$CK --env.task=libero_object/0 --dataset_root=outputs/libero_magic/task0_clean \
 --dataset_repo_id=local/task0_clean --num_demos=30 --seed=1 --env_seed=110000 --env_steps=2500 --eval_episodes=20 \
 --eval_freq=1250 --eval_seed=1000000 --save_freq=2500 --log_freq=25 --rerun=off --progress=false"
$G --output_dir=outputs/diag/A1 --preset=A1
$G --output_dir=outputs/diag/A1_distill100 --preset=A1 --distill_weight=100
$G --output_dir=outputs/diag/A1_distill300 --preset=A1 --distill_weight=300
$G --output_dir=outputs/diag/bc_only --preset=custom --teacher=none --actor=bc
# 3. the report games, distill_weight 300, report seeds 3 000 000: A1 and A0 from the clean checkpoint, A0 with the
#    adversarial demos' Teacher transplanted and frozen, per seed
for s in 0 1; do
  $H --distill_weight=300 --tasks='[0]' --seeds="[$s]" --variants='[clean]' --presets='[A1,A0]' --name=_g$s
  $H --distill_weight=300 --tasks='[0]' --seeds="[$s]" --variants='[]' --bad_teachers='[adversarial]' --presets='[A0]' --name=_g${s}adv
done
# 4. gather (starts nothing; its files and the seed-1 files below were replaced by step 6 and deleted)
$B --distill_weight=300 --tasks='[0]' --seeds='[0,1]' --variants='[clean]' --bad_teachers='[adversarial]' \
   --presets='[A1,A0]' --gather_only=true --output_dir=docs/results --name=libero_object_game_hold
# seed 1 alone, with A0 (the seed-0 A0 and the bad-Teacher games were stopped unfinished, so the call above leaves A0 out)
$B --distill_weight=300 --tasks='[0]' --seeds='[1]' --variants='[clean]' --presets='[A1,A0]' --gather_only=true \
   --output_dir=docs/results --name=libero_object_game_hold_seed1
# 5. (second session of 2026-12-19, a fresh checkout: steps 1 and 3 rerun from scratch reproduced seed 0's offline
#    runs, on-policy figures and games exactly) all three seeds: datasets and offline runs, then lanes side by side
H3="$H --distill_weight=300 --tasks=[0]"
$H --tasks='[0]' --variants='[clean]' --seeds='[0,1,2]' --presets='[]' --name=_s012
$H --tasks='[0]' --variants='[adversarial]' --seeds='[0,1,2]' --presets='[]' --name=_s012adv
for s in 0 1 2; do
  $H3 --seeds="[$s]" --variants='[clean]' --presets='[A1,A0]' --name=_g$s
  $H3 --seeds="[$s]" --variants='[]' --bad_teachers='[adversarial]' --presets='[A0]' --name=_g${s}adv
  $H3 --seeds="[$s]" --variants='[]' --bad_teachers='[adversarial]' --presets='[A0_beta1]' --name=_g${s}b1
done
#    beta_t per decision on the Learner's own states, 10 episodes per checkpoint (the clean Teacher, the adversarial one)
$H3 --seeds='[0,1,2]' --variants='[clean]' --bad_teachers='[adversarial]' --on_policy_episodes=10 --presets='[]' --name=_beta
# 6. gather the three seeds (starts nothing); this replaced the two-seed files of step 4
$B --distill_weight=300 --tasks='[0]' --seeds='[0,1,2]' --variants='[clean]' --bad_teachers='[adversarial]' \
   --on_policy_episodes=10 --presets='[A1,A0,A0_beta1]' --gather_only=true --output_dir=docs/results --name=libero_object_game_hold
# 7. (2026-12-20) tasks 1 and 2, training seed 0, the protocol of step 5: datasets and offline runs, the games, beta_t;
#    one lane per task side by side (seeds 1 and 2: the same calls with --seeds=[1] / [2], run in the third session
#    of 2026-12-20 as one lane per seed, task 1 then task 2)
for T in 1 2; do (
  s=0
  $H --tasks="[$T]" --variants='[clean]' --seeds="[$s]" --presets='[]' --name=_t${T}s${s}
  $H --tasks="[$T]" --variants='[adversarial]' --seeds="[$s]" --presets='[]' --name=_t${T}s${s}adv
  $H --distill_weight=300 --tasks="[$T]" --seeds="[$s]" --variants='[clean]' --presets='[A1,A0]' --name=_t${T}g$s
  $H --distill_weight=300 --tasks="[$T]" --seeds="[$s]" --variants='[]' --bad_teachers='[adversarial]' --presets='[A0]' --name=_t${T}g${s}adv
  $H --distill_weight=300 --tasks="[$T]" --seeds="[$s]" --variants='[clean]' --bad_teachers='[adversarial]' --on_policy_episodes=10 --presets='[]' --name=_t${T}beta$s
) & done; wait
$B --distill_weight=300 --tasks='[1,2]' --seeds='[0]' --variants='[clean]' --bad_teachers='[adversarial]' \
   --on_policy_episodes=10 --presets='[A1,A0]' --gather_only=true --output_dir=docs/results --name=libero_object_game_hold_tasks12
# 8. (2026-12-20) the task-1 A0 drop: the same game with the actor climbing Q_task instead of the inherited Q_shaped
.venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=outputs/libero_magic/train_task1_clean_s0/checkpoints/last/pretrained_model \
  --env.task=libero_object/1 --dataset_root=outputs/libero_magic/task1_clean --dataset_repo_id=local/task1_clean \
  --num_demos=30 --preset=A0 --seed=0 --env_steps=2500 --eval_freq=2500 --eval_episodes=20 --eval_seed=3000000 \
  --save_freq=2500 --distill_weight=300 --rerun=off --progress=false --actor_critic=task \
  --output_dir=outputs/diag/task1_A0_actor_task_s0   # its summary.json: docs/results/libero_object_task1_A0_actor_task.json
# 9. (2026-12-20, third session) which module lost task 1 in the A0 game (seed 0: 100 -> 60 %): the game's final
#    checkpoint given back one module of its offline start (benchmarks/transplant_teacher.py --parts), each evaluated
#    on the same 20 report placements without playing (--env_steps=1: no update happens before learning_starts)
A0=outputs/libero_magic/game_task1_clean_A0_distill300_s0/checkpoints/last/pretrained_model
OFF=outputs/libero_magic/train_task1_clean_s0/checkpoints/last/pretrained_model
for part in brain.one_step muscle eye; do (
  [ -d outputs/diag/task1_A0_with_offline_$part ] || .venv/bin/python benchmarks/transplant_teacher.py \
    --learner=$A0 --teacher=$OFF "--parts=[$part]" --output=outputs/diag/task1_A0_with_offline_$part
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=outputs/diag/task1_A0_with_offline_$part --env.task=libero_object/1 \
    --dataset_root=outputs/libero_magic/task1_clean --dataset_repo_id=local/task1_clean --num_demos=30 --preset=A0 \
    --seed=0 --env_steps=1 --eval_episodes=20 --eval_seed=3000000 --distill_weight=300 --rerun=off --progress=false \
    --output_dir=outputs/diag/task1_A0_with_offline_${part}_eval
) & done; wait
# 10. (2026-12-20, third session) the three tasks at seeds 0-2 (step 7 at seeds 1 and 2 done): one report
$B --distill_weight=300 --tasks='[0,1,2]' --seeds='[0,1,2]' --variants='[clean]' --bad_teachers='[adversarial]' \
   --on_policy_episodes=10 --presets='[A1,A0]' --gather_only=true --output_dir=docs/results --name=libero_object_game_hold_3tasks
# 11. (2026-12-20, third session) one channel left from the Teacher to the acting modules when A0's actor climbs
#     Q_task: the joint gradient clip (grad_clip_norm 10 over every Learner parameter), whose norm Q_shaped's TD loss
#     on R_T dominates in A0 (11-16 during the warm-up against A1's 0.5-0.9). A0 with the clip off, the two seeds that
#     dropped; env_seed as the harness sets it
for s in 0 2; do
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=outputs/libero_magic/train_task1_clean_s$s/checkpoints/last/pretrained_model \
    --env.task=libero_object/1 --dataset_root=outputs/libero_magic/task1_clean --dataset_repo_id=local/task1_clean \
    --num_demos=30 --preset=A0 --seed=$s --env_seed=$((100000 + 10000 * s)) --env_steps=2500 --eval_freq=2500 \
    --eval_episodes=20 --eval_seed=3000000 --save_freq=2500 --log_freq=25 --distill_weight=300 --rerun=off \
    --progress=false --grad_clip_norm=1000000000.0 --output_dir=outputs/diag/task1_A0_noclip_s$s > outputs/logs/task1_A0_noclip_s$s.log 2>&1 &
done; wait
# 12. (2026-12-20, fourth session; a fresh checkout) the principled form of step 11: the critics clipped apart from the
#     acting modules (--grad_clip=per_module: Eye, Brain, Muscle, Q_task, Q_shaped each bounded by grad_clip_norm 10 on
#     its own), task 1, A0 with the clean and with the adversarial Teacher; rebuilds the datasets and offline runs first
#     (one lane per seed, side by side; the seed-0 lane collects the adversarial demos before the others need them).
#     A1 with the same clip follows in the seed-0 lane (the control: does per module change a game without a Teacher?)
for s in 0 1 2; do
  $H --distill_weight=300 --grad_clip=per_module --tasks='[1]' --seeds="[$s]" --variants='[clean]' \
     --bad_teachers='[adversarial]' --presets='[A0]' --name=_t1g${s}pm > outputs/logs/libero_t1g${s}pm.log 2>&1 &
done; wait
for s in 0 1 2; do $H --distill_weight=300 --grad_clip=per_module --tasks='[1]' --seeds="[$s]" --variants='[clean]' \
  --presets='[A1]' --name=_t1a${s}pm > outputs/logs/libero_t1a${s}pm.log 2>&1; done
# 13. (2026-12-20, fourth session) A1 on other random streams of the checkpoint where every A0 variant but one lost
#     placements (training seed 0; the same training placements, env_seed 100 000; game seeds 10-13): is the drop a
#     property of some streams whatever the preset, or of A0?
CK0=outputs/libero_magic/train_task1_clean_s0/checkpoints/last/pretrained_model
for pair in "10 11" "12 13"; do (
  for k in $pair; do
    .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$CK0 --env.task=libero_object/1 --dataset_root=outputs/libero_magic/task1_clean \
      --dataset_repo_id=local/task1_clean --num_demos=30 --preset=A1 --seed=$k --env_seed=100000 --env_steps=2500 \
      --eval_freq=2500 --eval_episodes=20 --eval_seed=3000000 --save_freq=2500 --log_freq=25 --distill_weight=300 \
      --rerun=off --progress=false --output_dir=outputs/diag/task1_A1_stream$k > outputs/logs/task1_A1_stream$k.log 2>&1
  done ) & done; wait
