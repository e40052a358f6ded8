#!/bin/bash
# Does the cheaper offline update (teacher rows 64, distillation rows 64, one-pass coupling VJP) give make demo's
# game a more fragile start than the full-batch update? Three training seeds of each setting, each followed by make
# demo's own A0 game from its checkpoint (10 000 env steps, 20 unseen evaluation seeds from 1e6). The two settings
# run side by side, one thread each, seeds one after another in each lane.
#   bash docs/results/offline_update_game_start_commands.sh   # about 50 min; writes offline_update_game_start.json
set -e
cd "$(dirname "$0")/../.."
OUT=${OUT:-/tmp/offline_update_game_start}
SEEDS=${SEEDS:-"1001 1002 1003"}
FULL="--policy.teacher_batch_size=null --policy.distill_batch_size=null --policy.coupling_flow_steps=null"
lane() {  # name offline-flags
  for s in $SEEDS; do
    d=$OUT/$1_s$s
    OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 .venv/bin/magic-train --dataset_root=datasets/pickcube_state \
      --dataset_repo_id=local/pickcube_state --output_dir=$d/train --steps=3000 --batch_size=256 --log_freq=100 \
      --seed=$s --progress=false $2 > $d.train.log 2>&1
    OMP_NUM_THREADS=1 .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$d/train/checkpoints/last/pretrained_model \
      --env.task=PickCube-v1 --dataset_root=datasets/pickcube_state --dataset_repo_id=local/pickcube_state \
      --preset=A0 --seed=$s --env_steps=10000 --eval_episodes=20 --eval_seed=1000000 --eval_freq=2500 \
      --rerun=off --progress=false --output_dir=$d/game > $d.game.log 2>&1
  done
}
rm -rf $OUT && mkdir -p $OUT
lane cheap "" &
lane full "$FULL" &
wait
python3 - $OUT docs/results/offline_update_game_start.json "$SEEDS" <<'PY'
import json, statistics, sys
out, path, seeds = sys.argv[1], sys.argv[2], sys.argv[3].split()
result = {"question": "does the cheaper offline update give make demo's A0 game a more fragile start?",
          "game": "A0, PickCube-v1, datasets/pickcube_state (50 demos), 3000 offline steps at batch 256, "
                  "10 000 env steps, 20 eval episodes from seed 1e6, training seed = game seed",
          "settings": {"cheap": "defaults (teacher_batch_size=64, distill_batch_size=64, coupling_flow_steps=1)",
                       "full": "teacher_batch_size=null, distill_batch_size=null, coupling_flow_steps=null"},
          "runs": {}, "command": "bash docs/results/offline_update_game_start_commands.sh"}
for name in ("cheap", "full"):
    runs = []
    for s in seeds:
        d = json.load(open(f"{out}/{name}_s{s}/game/summary.json"))
        evals = [(e["env_step"], e["success_once"], e["success_at_end"]) for e in d["evals"]]
        runs.append({"seed": int(s), "evals": evals, "beta": d["beta"], "learner_updates": d["learner_updates"]})
    first = [r["evals"][0][1] for r in runs]
    last = [r["evals"][-1][1] for r in runs]
    low = [min(e[1] for e in r["evals"]) for r in runs]
    result["runs"][name] = {"seeds": runs, "offline_success_once_mean": statistics.mean(first),
                            "final_success_once_mean": statistics.mean(last),
                            "final_success_once_std": statistics.pstdev(last),
                            "lowest_success_once_mean": statistics.mean(low),
                            "games_held": sum(l >= f - 0.1 for f, l in zip(first, last))}
json.dump(result, open(path, "w"), indent=2)
print(json.dumps({k: {m: v for m, v in r.items() if m != "seeds"} for k, r in result["runs"].items()}, indent=2))
PY
