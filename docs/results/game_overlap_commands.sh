#!/bin/bash
# The game's two cores: the sim and the updates taking turns in one process (--env.overlap_sim=false, the game
# before), against the sim stepping in a worker process while the updates run (the default since), each with the
# whole machine to itself, one after another, twice in alternation (these machines are noisy). make demo's A0 game
# at its default update ratio (2 Learner updates per decision, N_T = 2), from a 3000-step offline checkpoint on
# datasets/pickcube_state, 2000 env steps, evaluation excluded from the rate.
#   CK=<.../pretrained_model> bash docs/results/game_overlap_commands.sh   # about 8 min; writes game_overlap.json
set -e
cd "$(dirname "$0")/../.."
CK=${CK:?CK=<an offline checkpoint folder, .../pretrained_model>}
OUT=${OUT:-/tmp/game_overlap}
run() {  # name threads extra-flags
  OMP_NUM_THREADS=$2 .venv/bin/magic-finetune --coupling_flow_steps=null --policy.path=$CK --env.task=PickCube-v1 \
    --dataset_root=datasets/pickcube_state --dataset_repo_id=local/pickcube_state --preset=A0 --seed=0 \
    --env_steps=2000 --eval_episodes=1 --eval_freq=0 --rerun=off --progress=false --output_dir=$OUT/$1 $3 \
    > $OUT/$1.log 2>&1
}
rm -rf $OUT && mkdir -p $OUT
for round in 1 2; do
  run turns_2threads_r$round 2 --env.overlap_sim=false
  run overlap_1thread_r$round 1 ""
  run overlap_2threads_r$round 2 ""
done
python3 - $OUT docs/results/game_overlap.json <<'PY'
import json, statistics, sys
out, path = sys.argv[1], sys.argv[2]
keys = ("env_steps", "learner_updates", "play_s", "env_steps_per_s", "learner_updates_per_s")
runs = {}
for name in ("turns_2threads", "overlap_1thread", "overlap_2threads"):
    rounds = [{k: json.load(open(f"{out}/{name}_r{r}/summary.json"))[k] for k in keys} for r in (1, 2)]
    runs[name] = {"rounds": rounds, "env_steps_per_s_mean": round(statistics.mean(r["env_steps_per_s"] for r in rounds), 1)}
base = runs["turns_2threads"]["env_steps_per_s_mean"]
result = {"game": "A0, PickCube-v1, datasets/pickcube_state (50 demos), 2000 env steps, seed 0, default update ratio",
          "runs": runs, "ratio_to_turns": {n: round(r["env_steps_per_s_mean"] / base, 2) for n, r in runs.items()},
          "machine": "2 CPU cores, no GPU, one game at a time, alternating", "command": "bash docs/results/game_overlap_commands.sh"}
json.dump(result, open(path, "w"), indent=2)
print(json.dumps({n: r["env_steps_per_s_mean"] for n, r in runs.items()}, indent=2), result["ratio_to_turns"])
PY
