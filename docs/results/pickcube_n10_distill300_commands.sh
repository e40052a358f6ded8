#!/bin/bash
# issue 10, 2026-12-22 (second session): the game's distill_weight became 300 (make demo's games held where 10 lost
# them, make_demo_game_distill.json). Does 300 cost the 10-demo games their gain? pickcube_n10_bad_teacher_commands.sh's
# recipe (each training seed's clean translation-invariant 10-demo learner, 5000 env steps, 30 report episodes from
# 3 000 000), A1 and A0 (the Learner's own Teacher, training) at the new default, against the committed weight-10
# figures of pickcube_n10_bad_teacher.json (A1 34 -> 34 -> 39 %).
# Two lanes share one queue, from the repository root:
#   bash docs/results/pickcube_n10_distill300_commands.sh run & bash docs/results/pickcube_n10_distill300_commands.sh run &
#   bash docs/results/pickcube_n10_distill300_commands.sh gather
source docs/results/pickcube_n10_lib.sh  # L, waitfor, collect, train, run_queue
C=outputs/distill300/claims G=outputs/distill300/games
mkdir -p $C $G
bt_game() {  # name preset ckpt seed extra...: pickcube_n10_bad_teacher_commands.sh's run(), into $G
  local out=$G/$1
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --policy.path=$3 --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --env_steps=5000 --eval_freq=2500 --eval_episodes=30 --eval_seed=3000000 --rerun=off --progress=false \
    --preset=$2 --seed=$4 "${@:5}" --output_dir=$out > outputs/logs/distill300_$1.log 2>&1
}
job() {
  case $1 in
    c10) collect pickcube_10 10 ;;
    learner_s*) train $O/$1 $D/pickcube_10 10 ${1#learner_s} ;;
    A1_s*) bt_game $1 A1 $(L ${1#A1_s}) ${1#A1_s} ;;
    A0_s*) bt_game $1 A0 $(L ${1#A0_s}) ${1#A0_s} ;;
  esac
}
deps() {
  case $1 in
    learner_s*) echo c10 ;;
    A1_s*) echo learner_s${1#A1_s} ;;
    A0_s*) echo learner_s${1#A0_s} ;;
  esac
}
case $1 in
  run) run_queue c10 learner_s0 learner_s1 learner_s2 A1_s0 A0_s0 A1_s1 A0_s1 A1_s2 A0_s2 ;;
  gather) python3 - $G docs/results/pickcube_n10_distill300.json <<'PY'
import json, statistics, sys
games, path = sys.argv[1], sys.argv[2]
out = {"recipe": "pickcube_n10_bad_teacher_commands.sh's: clean translation-invariant 10-demo learners, seeds 0-2, "
                  "5000 env steps, 30 report episodes from 3e6; distill_weight 300 (the game's default since 2026-12-22)",
       "baseline_distill_weight_10": "docs/results/pickcube_n10_bad_teacher.json (A1 success_once 34.4 / 34.4 / 38.9 %)",
       "presets": {}, "command": "bash docs/results/pickcube_n10_distill300_commands.sh run (two lanes), then gather"}
for preset in ("A1", "A0"):
    runs = [json.load(open(f"{games}/{preset}_s{s}/summary.json")) for s in range(3)]
    curve = [[e["success_once"] for e in r["evals"]] for r in runs]
    ends = [[e["success_at_end"] for e in r["evals"]] for r in runs]
    out["presets"][preset] = {
        "success_once_per_seed": curve, "success_at_end_per_seed": ends,
        "success_once_mean": [statistics.mean(c[i] for c in curve) for i in range(len(curve[0]))],
        "success_once_std": [statistics.pstdev(c[i] for c in curve) for i in range(len(curve[0]))],
        "beta_mean": [r["beta"]["mean"] for r in runs], "env_steps_per_s": [r["env_steps_per_s"] for r in runs]}
    print(preset, [round(100 * m, 1) for m in out["presets"][preset]["success_once_mean"]])
json.dump(out, open(path, "w"), indent=2)
PY
  ;;
esac
