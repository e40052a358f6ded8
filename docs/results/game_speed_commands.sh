#!/bin/bash
# The same A0 game on the code before the cheaper update (03cb0b9) and after it, side by side, one thread each:
# PickCube, the 10-demo seed-0 learner of pickcube_n10_bad_teacher_commands.sh (outputs/badteacher/learner_s0),
# 2000 env steps, 2 evaluation episodes (evaluation time is excluded from the game's env steps/s).
#   bash docs/results/game_speed_commands.sh    # about 3 min; writes docs/results/game_speed.json
set -e
M=$(cd "$(dirname "$0")/../.." && pwd)
OLD=/tmp/magic_before_cheap_update
CKPT=$M/outputs/badteacher/learner_s0/checkpoints/last/pretrained_model
[ -d $OLD/code ] || git -C $M worktree add -f $OLD/code 03cb0b9
mkdir -p $OLD/path
# the old packages ahead of the editable install (run from outside the checkout, so the cwd does not shadow them)
ln -sfn $OLD/code/lerobot_magic $OLD/path/lerobot_magic
ln -sfn $OLD/code/policies/magic $OLD/path/lerobot_policy_magic
ln -sfn $M/.vulkan $OLD/path/.vulkan
run() {  # name pythonpath checkpoint extra...
  (cd /tmp && PYTHONPATH=$2 OMP_NUM_THREADS=1 $M/.venv/bin/magic-finetune --distill_weight=10 --policy.path=$3 \
    --env.task=PickCube-v1 --dataset_root=$M/outputs/datasets/pickcube_10 --dataset_repo_id=local/pickcube_10 --num_demos=10 \
    --eval_episodes=2 --rerun=off --progress=false --env_steps=2000 --eval_freq=0 --seed=0 --preset=A0 \
    "${@:4}" --output_dir=$OLD/games/$1 > $OLD/$1.log 2>&1)
}
rm -rf $OLD/games
run before $OLD/path $CKPT &
# the game differentiates the Muscle's whole unroll on both (03cb0b9 knows no --coupling_flow_steps; the code after
# needs null since one pass became the game's default, 2026-12-22)
run after "" $CKPT --coupling_flow_steps=null &
wait
python3 - $OLD $M/docs/results/game_speed.json <<'PY'
import json, sys
old, out = sys.argv[1], sys.argv[2]
keys = ("env_steps", "learner_updates", "play_s", "env_steps_per_s", "learner_updates_per_s")
runs = {n: {k: json.load(open(f"{old}/games/{n}/summary.json"))[k] for k in keys} for n in ("before", "after")}
result = {"game": "A0, PickCube-v1, outputs/badteacher/learner_s0, 10 demos, 2000 env steps, seed 0",
          "before": {"code": "03cb0b9", **runs["before"]}, "after": {"code": "the cheaper update", **runs["after"]},
          "env_steps_per_s_ratio": round(runs["after"]["env_steps_per_s"] / runs["before"]["env_steps_per_s"], 2),
          "machine": "2 CPU cores, no GPU, the two games side by side, one thread each",
          "command": "bash docs/results/game_speed_commands.sh"}
json.dump(result, open(out, "w"), indent=2)
print(json.dumps(result, indent=2))
PY
