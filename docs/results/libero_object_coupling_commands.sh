#!/bin/bash
# issue 12, 2026-12-18: MAGIC on LIBERO-Object tasks 0-2 from scripted stand-in demos (clean, noisy_high), one
# training seed, 20 fresh placements on the report seeds (3 000 000...). Every call reuses what an earlier one
# finished (datasets, offline runs, on-policy figures, games), so the lanes below ran side by side on the 2 cores
# (each its own process, one thread) and the last call only gathers.
export OMP_NUM_THREADS=1
B=".venv/bin/python benchmarks/libero_object.py --coupling_flow_steps=null --seeds=[0] --eval_seed=3000000 --env_steps=2500 --eval_freq=2500"
H="$B --output_dir=outputs/libero_magic"
# 1. datasets (50 demos per task and variant) and offline MAGIC (30 demos, 3000 steps), per task
$H --tasks='[0]' --variants='[clean,noisy_high]' --presets='[]' --name=_t0
$H --tasks='[1]' --variants='[clean,noisy_high]' --presets='[]' --name=_t1
$H --tasks='[2]' --variants='[clean,noisy_high]' --presets='[]' --name=_t2
# 2. beta_t where the Teacher is right / wrong on the Learner's states (10 episodes per checkpoint), and the
#    adversarial Teacher put, frozen, into task 0's clean Learner
$H --tasks='[0]' --variants='[clean,noisy_high]' --bad_teachers='[adversarial]' --on_policy_episodes=10 --presets='[]' --name=_t0_beta
$H --tasks='[1,2]' --variants='[clean,noisy_high]' --on_policy_episodes=10 --presets='[]' --name=_t12_beta
# 3. the games on task 0, 2500 env steps each: A1 and A0 from the clean checkpoint; the agreement coupling and
#    beta = 1 with the frozen adversarial Teacher (A1 is the clean row's own game)
$H --tasks='[0]' --variants='[clean]' --presets='[A1,A0]' --name=_g_clean
$H --tasks='[0]' --variants='[]' --bad_teachers='[adversarial]' --presets='[A0_dir]' --name=_g_dir
$H --tasks='[0]' --variants='[]' --bad_teachers='[adversarial]' --presets='[A0_dir_beta1]' --name=_g_beta1
$H --tasks='[0]' --variants='[]' --bad_teachers='[adversarial]' --presets='[A0]' --name=_g_a0
# the control: the same clean Learner with its own clean Teacher, frozen the same way ("clean+clean_teacher")
$H --tasks='[0]' --variants='[]' --bad_teachers='[clean]' --presets='[A0_dir]' --name=_h_dir
$H --tasks='[0]' --variants='[]' --bad_teachers='[clean]' --presets='[A0_dir_beta1]' --name=_h_beta1
$H --tasks='[0]' --variants='[]' --bad_teachers='[clean]' --presets='[A0]' --name=_h_a0
# 4. a rerun recording: the game from task 0's noisy_high checkpoint, A0 with the coupling from the first update
#    (no warm-up), the first 280 env steps (two episodes); beta_t per env step under /coupling/beta
.venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=outputs/libero_magic/train_task0_noisy_high_s0/checkpoints/last/pretrained_model \
  --env.task=libero_object/0 --dataset_root=outputs/libero_magic/task0_noisy_high --dataset_repo_id=local/task0_noisy_high \
  --num_demos=30 --preset=A0 --env_steps=280 --eval_episodes=1 --eval_seed=3000000 --env_seed=3000001 --rerun=save \
  --warmup_steps=0 --progress=false --output_dir=outputs/libero_magic/rerun_one_episode
cp outputs/libero_magic/rerun_one_episode/game.rrd docs/results/libero_object_0_noisy_high_A0_280_steps.rrd
# 5. gather (starts nothing; what no lane ran is listed under "missing")
$B --tasks='[0,1,2]' --variants='[clean,noisy_high]' --bad_teachers='[adversarial,clean]' --on_policy_episodes=10 \
   --presets='[A1,A0,A0_dir,A0_dir_beta1]' --gather_only=true --output_dir=docs/results --name=libero_object_coupling
# 6. seed 1 of the decisive games (task 0): the clean Learner of seed 1, A1, and A0 with each frozen Teacher
$H --tasks='[0]' --seeds=[1] --variants='[clean]' --presets='[A1]' --name=_s1_a
$H --tasks='[0]' --seeds=[1] --variants='[adversarial]' --presets='[]' --name=_s1_b
$H --tasks='[0]' --seeds=[1] --variants='[]' --bad_teachers='[adversarial]' --presets='[A0]' --name=_s1_c
$H --tasks='[0]' --seeds=[1] --variants='[]' --bad_teachers='[clean]' --presets='[A0]' --name=_s1_d
$B --tasks='[0]' --seeds=[1] --variants='[clean]' --bad_teachers='[adversarial,clean]' --presets='[A1,A0]' \
   --gather_only=true --output_dir=docs/results --name=libero_object_coupling_seed1
