#!/bin/bash
# issue 10, 2026-12-23 (fourth session): the outcome coupling's A/B with Thompson allocation
# (--outcome_allocation=thompson) against alternation. With alternation the sceptical coupling held the adversarial
# Teacher off (beta 0 throughout) and still ended at 0.94x A1, because half of its training episodes were played
# steered along the bad direction (pickcube_n10_noisy_teacher_commands.sh). Thompson sampling steers an episode with
# probability P(p_steered > p_plain), so a Teacher the trial finds worse steers fewer of them. Measured with both
# Teachers of that file (adversarial: bad; noisy_high: good), transplanted into the same clean 10-demo Learners and
# frozen, A0_dir_outcome_sceptical, 5000 env steps, 30 report episodes from 3e6; seeds 0-2 reuse that file's
# checkpoints and its alternation and A1 games, seeds 3-5 (new training seeds) build their own and run all four;
# step beta1 runs the control, beta = 1 with the adversarial Teacher, on all six.
# Two lanes share one queue, from the repository root (copy this file and the lib first if you will edit the tree
# while it runs):
#   bash docs/results/pickcube_n10_thompson_commands.sh report & bash docs/results/pickcube_n10_thompson_commands.sh report &
#   bash docs/results/pickcube_n10_thompson_commands.sh beta1 (one lane or two: beta = 1 with the adversarial Teacher)
#   SEEDS='[0,1,2,3,4,5]' bash docs/results/pickcube_n10_thompson_commands.sh gather
source docs/results/pickcube_n10_lib.sh  # L, waitfor, build_job, build_deps, bt_game, run_queue
C=outputs/thompson/claims G=outputs/thompson/games
mkdir -p $C $G
STEP=0.04  # --outcome_step, the game's default
GAME_TAG=thompson  # bt_game (the lib) logs to outputs/logs/thompson_<name>.log
EARLIER=outputs/noisy_teacher/games  # seeds 0-2's alternation and A1 games (pickcube_n10_noisy_teacher_commands.sh)
job() {
  local s=${1##*_s}
  case $1 in
    thom_adv_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_adv_s$s $s --teacher_lr=0 --outcome_step=$STEP --outcome_allocation=thompson ;;
    thom_nh_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_nh_s$s $s --teacher_lr=0 --outcome_step=$STEP --outcome_allocation=thompson ;;
    # seeds 3-5 only: alternation and A1, as the earlier file ran them for seeds 0-2
    scep_adv_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_adv_s$s $s --teacher_lr=0 --outcome_step=$STEP ;;
    scep_nh_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_nh_s$s $s --teacher_lr=0 --outcome_step=$STEP ;;
    A1_s*) bt_game $1 A1 $(L $s) $s ;;
    beta1_adv_s*) bt_game $1 A0_dir_beta1 $O/ckpt_adv_s$s $s --teacher_lr=0 ;;  # the control: the bad Teacher trusted
    *) build_job $1 ;;  # datasets, Learners, Teachers, transplants (the lib)
  esac
}
deps() {
  local s=${1##*_s}
  case $1 in
    thom_adv_s*|scep_adv_s*|beta1_adv_s*) echo ckpt_adv_s$s ;;
    thom_nh_s*|scep_nh_s*) echo ckpt_nh_s$s ;;
    A1_s*) echo learner_s$s ;;
    *) build_deps $1 ;;
  esac
}
if [ "$1" = report ]; then
  # seeds 0-2 first (their checkpoints exist: the builds are no-ops), then seeds 3-5 from scratch
  run_queue c10 cnh50 cadv50 learner_s0 learner_s1 learner_s2 teacher_adv_s0 teacher_adv_s1 teacher_adv_s2 \
    teacher_nh_s0 teacher_nh_s1 teacher_nh_s2 ckpt_adv_s0 ckpt_adv_s1 ckpt_adv_s2 ckpt_nh_s0 ckpt_nh_s1 ckpt_nh_s2 \
    thom_adv_s0 thom_adv_s1 thom_adv_s2 thom_nh_s0 thom_nh_s1 thom_nh_s2 \
    learner_s3 teacher_adv_s3 learner_s4 teacher_adv_s4 learner_s5 teacher_adv_s5 ckpt_adv_s3 ckpt_adv_s4 ckpt_adv_s5 \
    thom_adv_s3 scep_adv_s3 A1_s3 thom_adv_s4 scep_adv_s4 A1_s4 thom_adv_s5 scep_adv_s5 A1_s5 \
    teacher_nh_s3 teacher_nh_s4 teacher_nh_s5 ckpt_nh_s3 ckpt_nh_s4 ckpt_nh_s5 \
    thom_nh_s3 scep_nh_s3 thom_nh_s4 scep_nh_s4 thom_nh_s5 scep_nh_s5
fi
if [ "$1" = beta1 ]; then  # the bad-Teacher target's other half on these Learners: beta = 1 with the adversarial Teacher
  run_queue beta1_adv_s0 beta1_adv_s1 beta1_adv_s2 beta1_adv_s3 beta1_adv_s4 beta1_adv_s5
fi
if [ "$1" = gather ]; then  # SEEDS: the training seeds to gather (default 0-2; '[0,1,2,3,4,5]' once 3-5 have run)
  for s in 0 1 2; do  # the earlier file's games of seeds 0-2 beside this file's, so that one pattern reads all seeds
    for r in scep_adv scep_nh A1; do [ -e $G/${r}_s$s ] || ln -s ../../../$EARLIER/${r}_s$s $G/${r}_s$s; done
  done
  .venv/bin/python benchmarks/gather_games.py --seeds="${SEEDS:-[0,1,2]}" --name=pickcube_n10_thompson --h1_against=A1 \
    --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10, --outcome_step=$STEP, A0_dir_outcome_sceptical with Thompson allocation (--outcome_allocation=thompson) against alternation (the default); each training seed's clean translation-invariant 10-demo Learner with its Teacher replaced by one trained with the same flags and seed on 50 adversarial or 50 noisy_high demos and frozen (--teacher_lr=0); A1, and A0_dir_beta1 (beta = 1) with the adversarial Teacher, on the same Learners. Seeds 0-2's alternation and A1 games are pickcube_n10_noisy_teacher_commands.sh's; commands in docs/results/pickcube_n10_thompson_commands.sh." \
    --runs="{\"Thompson, adversarial Teacher\": \"$G/thom_adv_s{seed}\",
      \"alternation, adversarial Teacher\": \"$G/scep_adv_s{seed}\",
      \"Thompson, noisy_high Teacher\": \"$G/thom_nh_s{seed}\",
      \"alternation, noisy_high Teacher\": \"$G/scep_nh_s{seed}\",
      \"A0_dir_beta1, adversarial Teacher\": \"$G/beta1_adv_s{seed}\",
      \"A1\": \"$G/A1_s{seed}\"}"
fi
