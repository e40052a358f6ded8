#!/bin/bash
# issue 10, 2026-12-21 (third session): an outcome coupling. Under the agreement coupling grad_g Q_task is noise on
# the Learner's states, so beta_t passes almost none of a good Teacher (200-demo Teacher: A0_dir 42 % against 58 %
# with beta = 1) and almost none of a bad one (adversarial: 41 % against 21 % with beta = 1;
# pickcube_n10_bad_teacher_commands.sh). `--coupling=outcome` does not read Q_task: half of the game's episodes
# act with the subgoal stepped along the Teacher's pulled-back direction, and beta is the posterior probability
# that those episodes succeed more often than the others (DESIGN.md "An outcome coupling").
# Checkpoints as pickcube_n10_bad_teacher_commands.sh: each training seed's clean translation-invariant 10-demo
# Learner with a frozen Teacher transplanted from the same flags and seed trained on 50 adversarial or 200 clean demos.
#   tune:   seed 0, tuning seeds 1 000 000...
#   report: seeds 0-2, report seeds 3 000 000..., beside that file's A1 / A0_dir / A0_dir_beta1 games; then the
#           Learner's own 10-demo Teacher (training, as in A0)
# Two lanes share one queue, from the repository root (copy the file first if you will edit it while it runs):
#   bash docs/results/pickcube_n10_outcome_commands.sh prep & bash docs/results/pickcube_n10_outcome_commands.sh prep &
#   bash docs/results/pickcube_n10_outcome_commands.sh probe & bash docs/results/pickcube_n10_outcome_commands.sh probe &
#   bash docs/results/pickcube_n10_outcome_commands.sh report & bash docs/results/pickcube_n10_outcome_commands.sh report &
#   bash docs/results/pickcube_n10_outcome_commands.sh gather
# Then (fourth session) the Learner's own Teacher at 2 cm, the step its own probe chose:
#   bash docs/results/pickcube_n10_outcome_commands.sh own2cm (one lane or two), then gather
# and the sceptical start (A0_dir_outcome_sceptical) with the frozen 200-demo and adversarial Teachers:
#   bash docs/results/pickcube_n10_outcome_commands.sh sceptical (one lane or two), then gather
# Then (2026-12-22, third session) the sceptical 200-demo game at distill_weight 300 (the game's new default):
#   bash docs/results/pickcube_n10_outcome_commands.sh pull300 (one lane)
# and (fourth session) seed 2 at 300 and the direction weight scaled with the pull (30), two lanes:
#   bash docs/results/pickcube_n10_outcome_commands.sh pull300w30 & bash docs/results/pickcube_n10_outcome_commands.sh pull300w30 &
# with the sceptical games of `sceptical` rerun on these rebuilt checkpoints (remove their claims), and the best of them
# for 20 000 env steps:
#   bash docs/results/pickcube_n10_outcome_commands.sh long & bash docs/results/pickcube_n10_outcome_commands.sh long &
# and the preset as shipped since with the Learner's own Teacher: ... own_sceptical (one lane), ... long_own (two
# lanes), then ... gather_pull; (2026-12-23) seed 2 of long_own: ... long_own2, then ... gather_long_own2
source docs/results/pickcube_n10_lib.sh  # L, waitfor, collect, train, transplant, game, bt_game, run_queue
C=outputs/outcome/claims G=outputs/outcome/games
mkdir -p $C $G
probe() {  # name ckpt step_m: the A/B alone, without learning (no update ever starts): the arms' success rates
  local out=$G/$1
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$2 --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --eval_episodes=1 --eval_freq=0 --rerun=off --progress=false --env_steps=10000 \
    --learning_starts=100000000 --preset=A0_dir_outcome --seed=0 --critic_gradient_parts=translation_gripper \
    --teacher_lr=0 --outcome_step=$3 --output_dir=$out > outputs/logs/outcome_$1.log 2>&1
}
GAME_TAG=outcome  # bt_game (the lib) logs to outputs/logs/outcome_<name>.log
STEP=${OUTCOME_STEP:-0.04}  # metres (the game's default since); chosen by the probe step on seed 0 (DESIGN.md "An outcome coupling")
job() {
  case $1 in
    out_t200_s*) bt_game $1 A0_dir_outcome $O/ckpt_t200_s${1#out_t200_s} ${1#out_t200_s} --teacher_lr=0 --outcome_step=$STEP ;;
    out_adv_s*) bt_game $1 A0_dir_outcome $O/ckpt_adv_s${1#out_adv_s} ${1#out_adv_s} --teacher_lr=0 --outcome_step=$STEP ;;
    out_own_s*) bt_game $1 A0_dir_outcome $(L ${1#out_own_s}) ${1#out_own_s} --outcome_step=$STEP ;;
    scep_t200_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_t200_s${1#scep_t200_s} ${1#scep_t200_s} --teacher_lr=0 --outcome_step=$STEP ;;
    scep_adv_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_adv_s${1#scep_adv_s} ${1#scep_adv_s} --teacher_lr=0 --outcome_step=$STEP ;;
    own2cm_s*) bt_game $1 A0_dir_outcome $(L ${1#own2cm_s}) ${1#own2cm_s} --outcome_step=0.02 ;;
    scep300_t200_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_t200_s${1#scep300_t200_s} ${1#scep300_t200_s} --teacher_lr=0 --outcome_step=$STEP --distill_weight=300 ;;
    long_t200_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_t200_s${1#long_t200_s} ${1#long_t200_s} --teacher_lr=0 --outcome_step=$STEP --distill_weight=10 --teacher_direction_weight=1 --env_steps=20000 --eval_freq=5000 ;;
    long_own_s*) bt_game $1 A0_dir_outcome_sceptical $(L ${1#long_own_s}) ${1#long_own_s} --outcome_step=$STEP --env_steps=20000 --eval_freq=5000 ;;
    scep_own_s*) bt_game $1 A0_dir_outcome_sceptical $(L ${1#scep_own_s}) ${1#scep_own_s} --outcome_step=$STEP ;;
    scepw30_t200_s*) bt_game $1 A0_dir_outcome_sceptical $O/ckpt_t200_s${1#scepw30_t200_s} ${1#scepw30_t200_s} --teacher_lr=0 --outcome_step=$STEP --distill_weight=300 --teacher_direction_weight=30 ;;
    probe_own_*) probe $1 $(L 0) ${1#probe_own_} ;;
    probe_t200_*) probe $1 $O/ckpt_t200_s0 ${1#probe_t200_} ;;
    probe_adv_*) probe $1 $O/ckpt_adv_s0 ${1#probe_adv_} ;;
    c10) collect pickcube_10 10 ;;
    c200) collect pickcube_200 200 ;;
    cadv50) collect pickcube_adv50 50 --variant=adversarial --hold_steps=0 ;;
    learner_s*) train $O/$1 $D/pickcube_10 10 ${1#learner_s} ;;
    teacher_adv_s*) train $O/$1 $D/pickcube_adv50 50 ${1#teacher_adv_s} ;;
    teacher200_s*) train $O/$1 $D/pickcube_200 200 ${1#teacher200_s} ;;
    ckpt_adv_s*) transplant ${1#ckpt_adv_s} $O/teacher_adv_s${1#ckpt_adv_s} adv ;;
    ckpt_t200_s*) transplant ${1#ckpt_t200_s} $O/teacher200_s${1#ckpt_t200_s} t200 ;;
  esac
}
deps() {
  case $1 in
    out_t200_s*) echo ckpt_t200_s${1#out_t200_s} ;;
    out_adv_s*) echo ckpt_adv_s${1#out_adv_s} ;;
    scep_t200_s*) echo ckpt_t200_s${1#scep_t200_s} ;;
    scep_adv_s*) echo ckpt_adv_s${1#scep_adv_s} ;;
    scep300_t200_s*) echo ckpt_t200_s${1#scep300_t200_s} ;;
    long_t200_s*) echo ckpt_t200_s${1#long_t200_s} ;;
    long_own_s*) echo learner_s${1#long_own_s} ;;
    scep_own_s*) echo learner_s${1#scep_own_s} ;;
    scepw30_t200_s*) echo ckpt_t200_s${1#scepw30_t200_s} ;;
    probe_t200_*) echo ckpt_t200_s0 ;;
    probe_adv_*) echo ckpt_adv_s0 ;;
    learner_s*) echo c10 ;;
    teacher_adv_s*) echo cadv50 ;;
    teacher200_s*) echo c200 ;;
    ckpt_adv_s*) echo learner_s${1#ckpt_adv_s} teacher_adv_s${1#ckpt_adv_s} ;;
    ckpt_t200_s*) echo learner_s${1#ckpt_t200_s} teacher200_s${1#ckpt_t200_s} ;;
  esac
}
if [ "$1" = probe ]; then  # tune the step on seed 0 (the game's own training episodes; no evaluation seeds read)
  run_queue probe_own_0.02 probe_adv_0.02 probe_t200_0.02 probe_adv_0.04 probe_t200_0.04 probe_own_0.04
fi
if [ "$1" = report ]; then  # seeds 0-2 on the report seeds (A1 and the other couplings: the bad-Teacher file's games
  # on the same checkpoints, whose success before the game is identical per seed)
  run_queue out_t200_s0 out_adv_s0 out_t200_s1 out_adv_s1 out_t200_s2 out_adv_s2 out_own_s0 out_own_s1 out_own_s2
fi
if [ "$1" = own2cm ]; then  # the own Teacher at the step its seed-0 probe chose (2 cm: 40 -> 48 %; 4 cm: 35 -> 25 %)
  run_queue own2cm_s0 own2cm_s1 own2cm_s2
fi
if [ "$1" = sceptical ]; then  # beta 0 until the steered arm leads (A0_dir_outcome_sceptical), both Teachers, frozen
  run_queue scep_adv_s0 scep_t200_s0 scep_adv_s1 scep_t200_s1 scep_adv_s2 scep_t200_s2
fi
if [ "$1" = pull300 ]; then  # (2026-12-22, third session) the best game here (sceptical, 200-demo Teacher, 61 % at
  # distill_weight 10) at the game's new pull 300, the unroll kept: does the stronger pull take the direction's gain?
  run_queue c10 c200 learner_s0 teacher200_s0 ckpt_t200_s0 scep300_t200_s0 learner_s1 teacher200_s1 ckpt_t200_s1 scep300_t200_s1
fi
if [ "$1" = pull300w30 ]; then  # (2026-12-22, fourth session) seed 2 at 300, and the direction's weight scaled with the
  # pull (300 / 10 x 1 = 30: the direction keeps its share of the actor's anchor), seeds 0-2; two lanes
  run_queue c10 c200 learner_s0 learner_s1 learner_s2 teacher200_s2 scepw30_t200_s0 scepw30_t200_s1 ckpt_t200_s2 \
    scep300_t200_s2 scepw30_t200_s2
fi
if [ "$1" = long ]; then  # (fourth session) the best game here (sceptical, 200-demo Teacher, pull 10, direction 1)
  # for 20 000 env steps, evaluated every 5000: does it keep climbing towards the 95 % target? Two lanes.
  run_queue c10 c200 learner_s0 learner_s1 learner_s2 teacher200_s0 teacher200_s1 teacher200_s2 ckpt_t200_s0 ckpt_t200_s1 \
    ckpt_t200_s2 long_t200_s0 long_t200_s1 long_t200_s2
fi
if [ "$1" = own_sceptical ]; then  # (fourth session) the preset as shipped now (pull 10) with the Learner's own
  # 10-demo Teacher, training: the from-10-demos setting itself
  run_queue c10 learner_s0 learner_s1 learner_s2 scep_own_s0 scep_own_s1 scep_own_s2
fi
if [ "$1" = long_own ]; then  # (fourth session) the same for 20 000 env steps; seeds 0-1 (the session's time)
  run_queue c10 learner_s0 learner_s1 long_own_s0 long_own_s1
fi
if [ "$1" = long_own2 ]; then  # (2026-12-23) seed 2 of long_own, then gather_long_own2
  run_queue c10 learner_s2 long_own_s2
fi
if [ "$1" = gather_long_own2 ]; then
  .venv/bin/python benchmarks/gather_games.py --seeds='[2]' --name=pickcube_n10_direction_own_long_s2 \
    --note="Seed 2 of pickcube_n10_direction_own_long.json (seeds 0-1), run in a later session on the same rebuilt Learner (its start, 43 %, is the seed's start in pickcube_n10_direction_own.json); step long_own2 of docs/results/pickcube_n10_outcome_commands.sh" \
    --runs="{\"A0_dir_outcome_sceptical, own 10-demo Teacher, 20k env steps\": \"$G/long_own_s{seed}\"}"
fi
if [ "$1" = gather_pull ]; then  # (fourth session) the direction presets' pull, on the rebuilt checkpoints; and the long games
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_direction_pull \
    --h1_against="A1 (distill_weight 300)" \
    --note="A0_dir_outcome_sceptical with each seed's frozen 200-demo Teacher (the checkpoints of pickcube_n10_bad_teacher_commands.sh rebuilt from scratch), the whole unroll, 5000 env steps, 30 report episodes from 3 000 000, --outcome_step=$STEP; A1: pickcube_n10_distill300_commands.sh's games on the same learners; commands in docs/results/pickcube_n10_outcome_commands.sh (steps pull300, pull300w30, the sceptical step's scep_t200 games rerun, long)" \
    --runs="{\"pull 10, direction 1 (the presets' values since)\": \"$G/scep_t200_s{seed}\",
      \"pull 300, direction 1\": \"$G/scep300_t200_s{seed}\",
      \"pull 300, direction 30 (scaled with the pull)\": \"$G/scepw30_t200_s{seed}\",
      \"A1 (distill_weight 300)\": \"outputs/distill300/games/A1_s{seed}\"}"
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_direction_long \
    --note="The pull-10 game of pickcube_n10_direction_pull.json for 20 000 env steps, evaluated every 5000 (30 report episodes from 3 000 000); step long of docs/results/pickcube_n10_outcome_commands.sh" \
    --runs="{\"A0_dir_outcome_sceptical, 200-demo Teacher, pull 10, 20k env steps\": \"$G/long_t200_s{seed}\"}"
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_direction_own \
    --h1_against="A1 (distill_weight 300)" \
    --note="A0_dir_outcome_sceptical as shipped since (distill_weight 10) with each seed's own 10-demo Teacher, training, on the rebuilt 10-demo Learners; 5000 env steps, 30 report episodes from 3 000 000, --outcome_step=$STEP; step own_sceptical of docs/results/pickcube_n10_outcome_commands.sh" \
    --runs="{\"A0_dir_outcome_sceptical, own 10-demo Teacher\": \"$G/scep_own_s{seed}\",
      \"A1 (distill_weight 300)\": \"outputs/distill300/games/A1_s{seed}\"}"
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1]' --name=pickcube_n10_direction_own_long \
    --note="The own-Teacher game of pickcube_n10_direction_own.json for 20 000 env steps, evaluated every 5000 (30 report episodes from 3 000 000), seeds 0-1; step long_own of docs/results/pickcube_n10_outcome_commands.sh" \
    --runs="{\"A0_dir_outcome_sceptical, own 10-demo Teacher, 20k env steps\": \"$G/long_own_s{seed}\"}"
fi
if [ "$1" = prep ]; then
  run_queue c10 cadv50 c200 learner_s0 learner_s1 learner_s2 teacher_adv_s0 teacher200_s0 ckpt_adv_s0 ckpt_t200_s0 \
    teacher_adv_s1 teacher200_s1 teacher_adv_s2 teacher200_s2 ckpt_adv_s1 ckpt_t200_s1 ckpt_adv_s2 ckpt_t200_s2
fi
if [ "$1" = gather ]; then  # the report games beside the bad-Teacher file's rows (same checkpoints, seeds, settings)
  .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_outcome \
    --h1_against="A1 (pickcube_n10_bad_teacher)" \
    --note="Report seeds 3 000 000..., 30 episodes, 5000 env steps, distill_weight 10, --outcome_step=$STEP; the checkpoints of pickcube_n10_bad_teacher_commands.sh rebuilt (success before the game identical per seed); Teachers frozen (--teacher_lr=0) except the Learner's own; commands in docs/results/pickcube_n10_outcome_commands.sh." \
    --runs="{\"A0_dir_outcome, own 10-demo Teacher\": \"$G/out_own_s{seed}\",
      \"A0_dir_outcome 2 cm, own 10-demo Teacher\": \"$G/own2cm_s{seed}\",
      \"A0_dir_outcome, 200-demo clean Teacher\": \"$G/out_t200_s{seed}\",
      \"A0_dir_outcome, adversarial Teacher\": \"$G/out_adv_s{seed}\",
      \"A0_dir_outcome_sceptical, 200-demo clean Teacher\": \"$G/scep_t200_s{seed}\",
      \"A0_dir_outcome_sceptical, adversarial Teacher\": \"$G/scep_adv_s{seed}\"}" \
    --earlier='{"docs/results/pickcube_n10_bad_teacher.json": ["A1", "A0_dir, 200-demo clean Teacher",
      "A0_dir_beta1, 200-demo clean Teacher", "A0_dir, adversarial Teacher", "A0_dir_beta1, adversarial Teacher"]}'
  .venv/bin/python - <<'PY'  # the probes: each arm's success over 10 000 env steps of play, no learning
import json, pathlib
probes = {p.name: json.loads((p / "summary.json").read_text())["outcome_trial"]
          for p in sorted(pathlib.Path("outputs/outcome/games").glob("probe_*")) if (p / "summary.json").exists()}
out = {"what": "seed 0 checkpoints, the game's own training episodes (seed 0), 10 000 env steps, no Learner update "
               "(--learning_starts=1e8), arms [plain, steered]; steered = subgoals moved <step> m along the Teacher's "
               "pulled-back direction; own = the Learner's 10-demo Teacher, t200 / adv = transplanted 200-demo clean / "
               "50-demo adversarial Teachers", "command": "docs/results/pickcube_n10_outcome_commands.sh probe",
       "probes": {k: {**v, "plain_success": v["successes"][0] / v["episodes"][0],
                      "steered_success": v["successes"][1] / v["episodes"][1]} for k, v in probes.items()}}
pathlib.Path("docs/results/pickcube_n10_outcome_probes.json").write_text(json.dumps(out, indent=2))
for k, v in out["probes"].items():
    print(f"{k}: plain {v['plain_success']:.0%} steered {v['steered_success']:.0%} beta {v['beta']:.2f}")
PY
fi
