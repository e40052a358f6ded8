#!/bin/bash
# issue 10, game speed (2026-12-24, sixth session): a frozen Teacher (--teacher_lr=0, e.g. one transplanted from 200
# demos) is no longer stepped (Players.teacher_frozen). What that saves: the same game with --teacher_lr=0 (steps
# skipped) against --teacher_lr=1e-30 (the Teacher's N_T = 2 steps per Learner update run as before 2026-12-24; at that
# step size AdamW moves no float32 weight, so the two games play the same policy), one game at a time on the idle
# machine, alternating, two rounds. The game: the direction preset with seed 0's frozen 200-demo Teacher
# (pickcube_mirror_teacher200_commands.sh), 5000 env steps, evaluation excluded from the rate.
#   bash docs/results/game_speed_frozen_teacher_commands.sh   # about 15 min; writes game_speed_frozen_teacher.json
set -e
cd "$(dirname "$0")/../.."
CK=${CK:-outputs/mirror_t200/ckpt_t200_s0}
OUT=${OUT:-/tmp/game_speed_frozen_teacher}
STEPS=${STEPS:-5000}
run() {  # name teacher_lr
  OMP_NUM_THREADS=1 .venv/bin/magic-finetune --policy.path=$CK --dataset_root=outputs/datasets/pickcube_10 \
    --dataset_repo_id=local/pickcube_10 --num_demos=5 --preset=A0_dir_outcome_sceptical --teacher_lr=$2 --seed=0 \
    --env_steps=$STEPS --eval_episodes=1 --eval_freq=0 --rerun=off --progress=false --output_dir=$OUT/$1 > $OUT/$1.log 2>&1
}
rm -rf $OUT && mkdir -p $OUT
for round in 1 2; do
  run stepped_r$round 1e-30
  run skipped_r$round 0
done
python3 - $OUT docs/results/game_speed_frozen_teacher.json "$CK" "$STEPS" <<'PY'
import json, statistics, sys
out, path, ck, steps = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
keys = ("env_steps", "learner_updates", "teacher_updates", "play_s", "env_steps_per_s", "learner_updates_per_s")
runs = {}
for name in ("stepped", "skipped"):
    rounds = [{k: json.load(open(f"{out}/{name}_r{r}/summary.json"))[k] for k in keys} for r in (1, 2)]
    runs[name] = {"rounds": rounds, "env_steps_per_s_mean": round(statistics.mean(r["env_steps_per_s"] for r in rounds), 1)}
result = {"game": f"A0_dir_outcome_sceptical, PickCube-v1, the 5-demo mirror Learner of seed 0 with its frozen 200-demo "
                  f"Teacher, {steps} env steps, seed 0, default update ratio, the sim in its worker process; "
                  "stepped: --teacher_lr=1e-30 (N_T = 2 Teacher steps per Learner update that move nothing), "
                  "skipped: --teacher_lr=0", "checkpoint": ck, "runs": runs,
          "ratio_skipped_to_stepped": round(runs["skipped"]["env_steps_per_s_mean"] / runs["stepped"]["env_steps_per_s_mean"], 2),
          "machine": "2 CPU cores, no GPU, one game at a time, alternating",
          "command": "bash docs/results/game_speed_frozen_teacher_commands.sh"}
json.dump(result, open(path, "w"), indent=2)
print(json.dumps({n: r["env_steps_per_s_mean"] for n, r in runs.items()}), result["ratio_skipped_to_stepped"])
PY
