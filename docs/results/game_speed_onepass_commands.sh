#!/bin/bash
# issue 10, game speed (2026-12-22, third session): after its warm-up the game's largest single cost is the
# coupling's VJP through the Muscle's whole 10-step unroll (cProfile of make demo's A0 game, 1500 env steps:
# 92 ms per pullback against 145 ms for the rest of a Learner update and 49 ms per Teacher update, under load).
# make demo's A0 game from one offline checkpoint, the sim in its worker (the default), 5000 env steps so that
# most Learner updates come after the coupling's 200-update warm-up (about 1150 updates, 950 after it), evaluation
# excluded from the rate; the whole unroll (--coupling_flow_steps=null, the default before) against one Muscle pass
# (--coupling_flow_steps=1), one game at a time on the otherwise idle machine, alternating, two rounds.
#   CK=<.../pretrained_model> bash docs/results/game_speed_onepass_commands.sh   # about 12 min; writes game_speed_onepass.json
set -e
cd "$(dirname "$0")/../.."
CK=${CK:?CK=<an offline checkpoint folder, .../pretrained_model>}
OUT=${OUT:-/tmp/game_speed_onepass}
run() {  # name coupling_flow_steps
  .venv/bin/magic-finetune --policy.path=$CK --env.task=PickCube-v1 \
    --dataset_root=datasets/pickcube_state --dataset_repo_id=local/pickcube_state --preset=A0 --seed=0 \
    --env_steps=5000 --eval_episodes=1 --eval_freq=0 --rerun=off --progress=false --coupling_flow_steps=$2 \
    --output_dir=$OUT/$1 > $OUT/$1.log 2>&1
}
rm -rf $OUT && mkdir -p $OUT
for round in 1 2; do
  run unroll_r$round null
  run one_pass_r$round 1
done
python3 - $OUT docs/results/game_speed_onepass.json "$CK" <<'PY'
import json, statistics, sys
out, path, ck = sys.argv[1], sys.argv[2], sys.argv[3]
keys = ("env_steps", "learner_updates", "play_s", "env_steps_per_s", "learner_updates_per_s")
runs = {}
for name in ("unroll", "one_pass"):
    rounds = [{k: json.load(open(f"{out}/{name}_r{r}/summary.json"))[k] for k in keys} for r in (1, 2)]
    runs[name] = {"rounds": rounds, "env_steps_per_s_mean": round(statistics.mean(r["env_steps_per_s"] for r in rounds), 1)}
result = {"game": "A0, PickCube-v1, datasets/pickcube_state (50 demos), 5000 env steps, seed 0, default update ratio, "
                  "the sim in its worker process", "checkpoint": ck, "runs": runs,
          "ratio_one_pass_to_unroll": round(runs["one_pass"]["env_steps_per_s_mean"] / runs["unroll"]["env_steps_per_s_mean"], 2),
          "machine": "2 CPU cores, no GPU, one game at a time, alternating",
          "command": "CK=<checkpoint> bash docs/results/game_speed_onepass_commands.sh"}
json.dump(result, open(path, "w"), indent=2)
print(json.dumps({n: r["env_steps_per_s_mean"] for n, r in runs.items()}), result["ratio_one_pass_to_unroll"])
PY
