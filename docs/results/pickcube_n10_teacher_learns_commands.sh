#!/bin/bash
# issue 10, 2026-12-21 (second session): a Teacher that keeps learning from the Learner's successes.
# The one route that has moved PickCube from 10 demos is the Teacher's direction in the actor, and only with a
# Teacher that knows more than the Learner's BC (a 200-demo Teacher: 34 -> 58 % with beta = 1; the 10-demo one
# ranks the expert's segment above the Learner's in 22-28 % of the decisions). Here the Teacher is not given more
# expert data: `--successes_join_demos=frames` turns each successful online episode into a D_E demonstration, so
# the (still training) Teacher's positives grow with the Learner's own successes, the coupling (A0_dir, agreement)
# decides where to trust it, and A1 gets the same joins (its BC and Muscle see them too): the difference between
# the two is the Teacher's. Settings of pickcube_n10_explore_commands.sh (translation-invariant 10-demo
# checkpoints rebuilt from scratch, translation+gripper parts, 30 episodes), but 10 000 env steps.
#   tune:   seed 0 on the tuning seeds (1 000 000...): A0_dir w4 with / without joins, A1 with joins; then
#           pickcube_n10_teacher_learns_tuning.sh (what the Teacher knows on the Learner's states after each game)
#   report: the tuning showed no gain and a Teacher that stops ranking the expert above the Learner, so the report
#           checks that mechanism on seeds 1, 2 (pickcube_n10_teacher_learns_report.sh) instead of a success race
# Two lanes share one queue, from the repository root:
#   bash docs/results/pickcube_n10_teacher_learns_commands.sh run & bash docs/results/pickcube_n10_teacher_learns_commands.sh run &
source docs/results/pickcube_n10_lib.sh  # L, waitfor, collect, train, transplant, game, run_queue
C=outputs/teacher_learns/claims G=outputs/teacher_learns/games
mkdir -p $C $G
GAME_STEPS=10000 GAME_TAG=teacher_learns  # game() of the lib
W4="--teacher_direction_weight=4" JOIN="--successes_join_demos=frames"
job() {
  case $1 in
    c10) collect pickcube_10 10 ;;
    learner_s*) train $O/$1 $D/pickcube_10 10 ${1#learner_s} ;;
    tune_A0_dir_w4_join) game $1 1000000 A0_dir $(L 0) 0 $W4 $JOIN ;;
    tune_A0_dir_w4) game $1 1000000 A0_dir $(L 0) 0 $W4 ;;
    tune_A1_join) game $1 1000000 A1 $(L 0) 0 $JOIN ;;
  esac
}
deps() {
  case $1 in
    learner_s*) echo c10 ;;
    tune_*) echo learner_s0 ;;
  esac
}
if [ "$1" = run ]; then  # each lane claims the next unclaimed job (mkdir is atomic); deps come earlier in the list
  JOBS="c10 learner_s0 tune_A0_dir_w4_join tune_A1_join learner_s1 tune_A0_dir_w4 learner_s2"
  run_queue $JOBS
fi
