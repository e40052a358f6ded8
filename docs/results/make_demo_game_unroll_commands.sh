#!/bin/bash
# Does the game's coupling VJP need the Muscle's whole unroll? From make demo's offline checkpoint (the defaults of
# a4cafb9: one-pass VJP offline), the demo's own game twice, side by side, one thread each: the one-pass VJP the
# checkpoint carries (--coupling_flow_steps=1) and the 10-step unroll (the game's default since; unset).
#   .venv/bin/magic-demo --output_dir=/tmp/demo_run     # the checkpoint, and a third game (the demo's own)
#   bash docs/results/make_demo_game_unroll_commands.sh # about 10 min; writes docs/results/make_demo_game_unroll.json
set -e
cd "$(dirname "$0")/../.."
CK=${CK:-/tmp/demo_run/train/checkpoints/last/pretrained_model}
OUT=${OUT:-/tmp/make_demo_game_unroll}
g() {  # name extra-flags
  OMP_NUM_THREADS=1 .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$CK --env.task=PickCube-v1 --dataset_root=datasets/pickcube_state \
    --dataset_repo_id=local/pickcube_state --preset=A0 --seed=1000 --env_steps=10000 --eval_episodes=20 --eval_seed=1000000 \
    --eval_freq=2500 --rerun=off --progress=false --output_dir=$OUT/$1 $2 > $OUT/$1.log 2>&1
}
rm -rf $OUT && mkdir -p $OUT
g vjp1 --coupling_flow_steps=1 &
g vjp10 "" &
wait
python3 - $OUT docs/results/make_demo_game_unroll.json <<'PY'
import json, sys
out, path = sys.argv[1], sys.argv[2]
runs = {}
for name in ("vjp1", "vjp10"):
    d = json.load(open(f"{out}/{name}/summary.json"))
    runs[name] = {"evals": [(e["env_step"], e["success_once"], e["success_at_end"]) for e in d["evals"]],
                  "beta": d["beta"], "learner_updates": d["learner_updates"], "env_steps_per_s": d["env_steps_per_s"]}
json.dump({"game": "A0 from make demo's offline checkpoint, seed 1000, 10 000 env steps, 20 eval episodes at seed 1e6",
           "runs": runs, "command": "bash docs/results/make_demo_game_unroll_commands.sh"}, open(path, "w"), indent=2)
print(json.dumps(runs, indent=2))
PY
