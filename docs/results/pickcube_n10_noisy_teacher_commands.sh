#!/bin/bash
# issue 10, 2026-12-23: the bad-Teacher target's second half, "with D_E from noisy_high". The adversarial half is
# pickcube_n10_bad_teacher_commands.sh and pickcube_n10_outcome_commands.sh (sceptical outcome coupling 0.94x A1,
# beta = 1 0.54x). Here the Teacher is trained on 50 noisy_high demos (1 cm / 0.1 rad pose noise on every executed
# command, the previous command re-sent with probability 0.2; success-filtered, --hold_steps=0), transplanted into
# each training seed's clean translation-invariant 10-demo Learner and frozen, exactly as the adversarial Teacher was.
# Couplings: the outcome trial (posterior and sceptical start), beta = 1 fixed, and A1 (no Teacher) rerun beside
# them on the same checkpoints. Two lanes share one queue, from the repository root (copy this file and the lib
# first if you will edit the tree while it runs):
#   bash docs/results/pickcube_n10_noisy_teacher_commands.sh report & bash docs/results/pickcube_n10_noisy_teacher_commands.sh report &
#   bash docs/results/pickcube_n10_noisy_teacher_commands.sh adversarial (one lane or two: the adversarial Teacher's
#     sceptical games again on these Learners, beside this A1; the earlier rows ran on builds that started at 34 %)
#   bash docs/results/pickcube_n10_noisy_teacher_commands.sh gather
source docs/results/pickcube_n10_lib.sh  # L, waitfor, build_job, build_deps, bt_game, run_queue
C=outputs/noisy_teacher/claims G=outputs/noisy_teacher/games
mkdir -p $C $G
STEP=0.04  # --outcome_step, the game's default (chosen by the outcome file's probes, which read no evaluation seed)
GAME_TAG=noisy  # bt_game (the lib) logs to outputs/logs/noisy_<name>.log
job() {
  local s=${1##*_s}
  case $1 in
    scep_adv_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_adv_s$s $s --teacher_lr=0 --outcome_step=$STEP ;;
    A1_s*) bt_game $1 A1 $(L $s) $s ;;
    scep_nh_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_nh_s$s $s --teacher_lr=0 --outcome_step=$STEP ;;
    out_nh_s*) bt_game $1 A0_dir_outcome $O/ckpt_nh_s$s $s --teacher_lr=0 --outcome_step=$STEP ;;
    beta1_nh_s*) bt_game $1 A0_dir_beta1 $O/ckpt_nh_s$s $s --teacher_lr=0 ;;
    *) build_job $1 ;;  # datasets, Learners, Teachers, transplants (the lib)
  esac
}
deps() {
  local s=${1##*_s}
  case $1 in
    scep_adv_s*) echo ckpt_adv_s$s ;;
    A1_s*) echo learner_s$s ;;
    scep_nh_s*|out_nh_s*|beta1_nh_s*) echo ckpt_nh_s$s ;;
    *) build_deps $1 ;;
  esac
}
if [ "$1" = report ]; then
  run_queue c10 cnh50 learner_s0 teacher_nh_s0 learner_s1 teacher_nh_s1 learner_s2 teacher_nh_s2 \
    ckpt_nh_s0 ckpt_nh_s1 ckpt_nh_s2 \
    scep_nh_s0 beta1_nh_s0 A1_s0 out_nh_s0 scep_nh_s1 beta1_nh_s1 A1_s1 out_nh_s1 \
    scep_nh_s2 beta1_nh_s2 A1_s2 out_nh_s2
fi
if [ "$1" = adversarial ]; then  # the adversarial Teacher's sceptical games again, on these Learners beside this A1
  run_queue c10 cadv50 learner_s0 learner_s1 learner_s2 teacher_adv_s0 teacher_adv_s1 teacher_adv_s2 \
    ckpt_adv_s0 ckpt_adv_s1 ckpt_adv_s2 scep_adv_s0 scep_adv_s1 scep_adv_s2
fi
if [ "$1" = gather ]; then
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_noisy_teacher --h1_against=A1 \
    --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10, --outcome_step=$STEP; each training seed's clean translation-invariant 10-demo Learner (pickcube_n10_bad_teacher_commands.sh's, rebuilt) with its Teacher replaced by one trained with the same flags and seed on 50 noisy_high demos (success-filtered, --hold_steps=0) and frozen (--teacher_lr=0), or by one trained on 50 adversarial demos (step adversarial); A1 rerun on the same Learners; commands in docs/results/pickcube_n10_noisy_teacher_commands.sh." \
    --runs="{\"A0_dir_outcome_sceptical, noisy_high Teacher\": \"$G/scep_nh_s{seed}\",
      \"A0_dir_outcome, noisy_high Teacher\": \"$G/out_nh_s{seed}\",
      \"A0_dir_beta1, noisy_high Teacher\": \"$G/beta1_nh_s{seed}\",
      \"A0_dir_outcome_sceptical, adversarial Teacher (this session)\": \"$G/scep_adv_s{seed}\",
      \"A1\": \"$G/A1_s{seed}\"}" \
    --earlier='{"docs/results/pickcube_n10_outcome.json": ["A0_dir_outcome_sceptical, adversarial Teacher", "A0_dir_outcome, adversarial Teacher"], "docs/results/pickcube_n10_bad_teacher.json": ["A0_dir_beta1, adversarial Teacher", "A1"]}'
fi
