#!/bin/bash
# After the tuning games of pickcube_n10_teacher_learns_commands.sh: what the Teacher knows on the Learner's own
# states at the end of each tuning game (benchmarks/teacher_on_policy.py, 30 tuning episodes: does it rank the
# expert's segment above the Learner's more often once successes have joined D_E?), then one tuning results file.
#   bash docs/results/pickcube_n10_teacher_learns_tuning.sh probe offline tune_A0_dir_w4_join tune_A0_dir_w4 tune_A1_join
#   bash docs/results/pickcube_n10_teacher_learns_tuning.sh isolate tune_A0_dir_w4_join tune_A0_dir_w4
#   bash docs/results/pickcube_n10_teacher_learns_tuning.sh json
# isolate: the game's last Teacher transplanted into the offline checkpoint (benchmarks/transplant_teacher.py), then
# probed: the offline Learner's own states and segments (the offline probe's episodes), so a change in the ranking is
# the Teacher's, not the Learner's having climbed R_T
export OMP_NUM_THREADS=1
G=outputs/teacher_learns/games
ck() { echo $G/$1/checkpoints/last/pretrained_model; }
if [ "$1" = probe ]; then  # probe <tuning game>... ("offline": the checkpoint before any game)
  for run in "${@:2}"; do
    c=$(ck $run); [ $run = offline ] && c=outputs/badteacher/learner_s0/checkpoints/last/pretrained_model
    .venv/bin/python benchmarks/teacher_on_policy.py --checkpoints="[$c]" --episodes=30 \
      --output_dir=outputs/teacher_learns --name=on_policy_$run --progress=false
  done
elif [ "$1" = isolate ]; then  # isolate <tuning game>...
  for run in "${@:2}"; do
    t=outputs/teacher_learns/teacher_of_$run
    [ -d $t ] || .venv/bin/python benchmarks/transplant_teacher.py --learner=outputs/badteacher/learner_s0/checkpoints/last/pretrained_model \
      --teacher=$(ck $run) --output=$t
    .venv/bin/python benchmarks/teacher_on_policy.py --checkpoints="[$t]" --episodes=30 \
      --output_dir=outputs/teacher_learns --name=on_policy_teacher_of_$run --progress=false
  done
else
  .venv/bin/python - <<'PY'
import json
from pathlib import Path
G = Path("outputs/teacher_learns/games")
probes = {}
for f in Path("outputs/teacher_learns").glob("on_policy_*.json"):
    for v in json.loads(f.read_text())["checkpoints"].values():
        probes[f.stem[len("on_policy_"):]] = {part: v["summary"][part] for part in ("all", "failed_episodes", "before_grasp")}
runs = {}
for run in sorted(G.glob("tune_*")):
    summary = json.loads((run / "summary.json").read_text())
    runs[run.name] = {"evals": summary["evals"], "critic_auc": summary.get("critic_auc"),
                      "success_rows_joined": summary.get("state", {}).get("success_rows_joined", summary.get("success_rows_joined")),
                      "on_policy": probes.get(run.name)}
out = {"what": "PickCube-v1 from 10 demos, seed-0 translation-invariant checkpoint, tuning seeds 1 000 000..., 30 episodes, "
               "10 000 env steps; join = --successes_join_demos=frames (the Teacher keeps training on D_E, which the "
               "successful online episodes join); w4 = --teacher_direction_weight=4; on_policy = "
               "benchmarks/teacher_on_policy.py on the game's last checkpoint (30 tuning episodes; ranks_expert_higher: "
               "R_T(expert's segment) > R_T(Learner's) per decision; critic_cos in the 7-D tangent)",
       "commands": "docs/results/pickcube_n10_teacher_learns_commands.sh (run), docs/results/pickcube_n10_teacher_learns_tuning.sh",
       "runs": runs, "offline_checkpoint_on_policy": probes.get("offline"),
       "game_teacher_on_the_offline_learner": {k[len("teacher_of_"):]: v for k, v in probes.items() if k.startswith("teacher_of_")}}
Path("docs/results/pickcube_n10_teacher_learns_tuning.json").write_text(json.dumps(out, indent=1))
print({k: ([round(e["success_once"] * 100) for e in v["evals"]], v["success_rows_joined"],
           v["on_policy"] and v["on_policy"]["failed_episodes"]["ranks_expert_higher"]) for k, v in runs.items()})
PY
fi
