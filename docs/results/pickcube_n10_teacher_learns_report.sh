#!/bin/bash
# The tuning of pickcube_n10_teacher_learns_commands.sh found that once successful episodes join D_E, the
# still-training Teacher stops preferring the expert's segment over the Learner's on the Learner's own states
# (pickcube_n10_teacher_learns_tuning.json). This checks that on the other training seeds (1, 2) and on the
# report seeds: A0_dir w4 with and without joins, 5000 env steps, then benchmarks/teacher_on_policy.py on each
# game's last checkpoint and on the offline checkpoint, over 30 report-seed episodes (3 000 000...). Then the same game
# with the Teacher frozen (--teacher_lr=0), since the isolated probe showed its own training lowers its ranking.
# Run after pickcube_n10_teacher_learns_commands.sh has built the checkpoints; lanes as there:
#   bash docs/results/pickcube_n10_teacher_learns_report.sh run & bash docs/results/pickcube_n10_teacher_learns_report.sh run &
#   bash docs/results/pickcube_n10_teacher_learns_report.sh json
#   bash docs/results/pickcube_n10_teacher_learns_report.sh plot   (with the tuning json: seed 0 beside seeds 1, 2)
source docs/results/pickcube_n10_lib.sh  # L, waitfor, run_queue
C=outputs/teacher_learns/claims G=outputs/teacher_learns/games P=outputs/teacher_learns/report_probes
mkdir -p $C $G $P
game() {  # name ckpt seed extra...
  local out=$G/$1
  [ -f $out/summary.json ] && return
  rm -rf $out
  .venv/bin/magic-finetune --coupling_flow_steps=null --distill_weight=10 --policy.path=$2 --dataset_root=$D/pickcube_10 --dataset_repo_id=local/pickcube_10 \
    --num_demos=10 --eval_episodes=30 --rerun=off --progress=false --env_steps=5000 --eval_freq=2500 \
    --eval_seed=3000000 --preset=A0_dir --seed=$3 --critic_gradient_parts=translation_gripper \
    --teacher_direction_weight=4 "${@:4}" --output_dir=$out > outputs/logs/teacher_learns_$1.log 2>&1
}
probe() {  # name ckpt
  [ -f $P/$1.json ] || .venv/bin/python benchmarks/teacher_on_policy.py --checkpoints="[$2]" --episodes=30 \
    --seed=3000000 --output_dir=$P --name=$1 --progress=false > outputs/logs/teacher_learns_probe_$1.log 2>&1
}
job() {
  case $1 in
    A0_dir_w4_join_5k_s*) s=${1##*_s}; game $1 $(L $s) $s --successes_join_demos=frames ;;
    A0_dir_w4_5k_s*) s=${1##*_s}; game $1 $(L $s) $s ;;
    A0_dir_w4_frozen_5k_s*) s=${1##*_s}; game $1 $(L $s) $s --teacher_lr=0 ;;
    probe_offline_s*) s=${1##*_s}; probe offline_s$s $(L $s) ;;
    probe_A0_*) r=${1#probe_}; probe $r $G/$r/checkpoints/last/pretrained_model ;;
  esac
}
deps() {
  case $1 in
    probe_offline_s*) echo learner_s${1##*_s} ;;
    probe_*) echo ${1#probe_} ;;
    *) echo learner_s${1##*_s} ;;
  esac
}
if [ "$1" = run ]; then
  JOBS="A0_dir_w4_join_5k_s1 A0_dir_w4_5k_s1 A0_dir_w4_join_5k_s2 A0_dir_w4_5k_s2 probe_offline_s1 probe_offline_s2"
  for s in 1 2; do JOBS="$JOBS probe_A0_dir_w4_join_5k_s$s probe_A0_dir_w4_5k_s$s"; done
  JOBS="$JOBS A0_dir_w4_frozen_5k_s1 A0_dir_w4_frozen_5k_s2"  # added after the rest: does the Teacher's own training matter?
  run_queue $JOBS
elif [ "$1" = plot ]; then
  .venv/bin/python - <<'PY'
import json
from pathlib import Path
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
R = Path("docs/results")
report = json.loads((R / "pickcube_n10_teacher_learns.json").read_text())["runs"]
tuning = json.loads((R / "pickcube_n10_teacher_learns_tuning.json").read_text())
fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
for seed, runs in ((0, {"": tuning["runs"]["tune_A0_dir_w4"], "join": tuning["runs"]["tune_A0_dir_w4_join"]}),
                   (1, {"": report["A0_dir_w4_5k_s1"], "join": report["A0_dir_w4_join_5k_s1"],
                        "frozen": report["A0_dir_w4_frozen_5k_s1"]}),
                   (2, {"": report["A0_dir_w4_5k_s2"], "join": report["A0_dir_w4_join_5k_s2"],
                        "frozen": report["A0_dir_w4_frozen_5k_s2"]})):
    for kind, run in runs.items():
        ev = run["evals"]
        style, label = {"": ("-", "no joins"), "join": ("--", "joins"), "frozen": (":", "no joins, Teacher frozen")}[kind]
        ax.plot([e["env_step"] for e in ev], [100 * e["success_once"] for e in ev], f"C{seed}" + style,
                marker="o", label=f"seed {seed}{' (tuning seeds)' if seed == 0 else ''}, {label}")
ax.set(xlabel="env steps", ylabel="success_once %", title="A0_dir w4: successes joining D_E or not")
ax.legend(fontsize=7)
offline = {0: tuning["offline_checkpoint_on_policy"], 1: report["offline_s1"], 2: report["offline_s2"]}
games = {0: (tuning["runs"]["tune_A0_dir_w4"]["on_policy"], tuning["runs"]["tune_A0_dir_w4_join"]["on_policy"]),
         1: (report["A0_dir_w4_5k_s1"], report["A0_dir_w4_join_5k_s1"]),
         2: (report["A0_dir_w4_5k_s2"], report["A0_dir_w4_join_5k_s2"])}
for i, seed in enumerate((0, 1, 2)):
    vals = [offline[seed]["failed_episodes"]["ranks_expert_higher"]] + [g["failed_episodes"]["ranks_expert_higher"] for g in games[seed]]
    bx.bar([i * 4 + k for k in range(3)], [100 * v for v in vals], color=["0.6", f"C{seed}", f"C{seed}"],
           hatch=[None, None, "//"], edgecolor="k")
bx.set_xticks([i * 4 + k for i in range(3) for k in range(3)],
              [f"s{s}\n{t}" for s in range(3) for t in ("offline", "game", "joins")], fontsize=7)
bx.set(ylabel="% of failed-episode decisions", title="R_T ranks the expert's segment above the Learner's")
fig.tight_layout()
fig.savefig(R / "pickcube_n10_teacher_learns.png", dpi=120)
print("wrote", R / "pickcube_n10_teacher_learns.png")
PY
else
  .venv/bin/python - <<'PY'
import json
from pathlib import Path
G, P = Path("outputs/teacher_learns/games"), Path("outputs/teacher_learns/report_probes")
keys = ("decisions", "ranks_expert_higher", "teacher_cos_mean", "critic_cos_mean", "critic_cos_position_mean", "beta_mean")
rows = {}
for f in sorted(P.glob("*.json")):
    (v,) = json.loads(f.read_text())["checkpoints"].values()
    rows[f.stem] = {part: {k: v["summary"][part].get(k) for k in keys} for part in ("all", "failed_episodes")}
    game = G / f.stem / "summary.json"
    if game.exists():
        s = json.loads(game.read_text())
        rows[f.stem]["evals"] = s["evals"]
        rows[f.stem]["success_rows_joined"] = s.get("success_rows_joined")
for game in sorted(G.glob("A0_dir_w4_frozen_5k_s*")):  # no probe: success and beta only
    s = json.loads((game / "summary.json").read_text())
    rows[game.name] = {"evals": s["evals"], "beta": s["beta"]}
out = {"what": "PickCube-v1 from 10 demos, training seeds 1 and 2 (seed 0 tuned: pickcube_n10_teacher_learns_tuning.json), "
               "A0_dir with --teacher_direction_weight=4 --critic_gradient_parts=translation_gripper, 5000 env steps, "
               "evaluated on 30 report seeds (3 000 000...); join = --successes_join_demos=frames; then "
               "benchmarks/teacher_on_policy.py --seed=3000000 --episodes=30 on each game's last checkpoint and on the "
               "offline checkpoint (ranks_expert_higher: R_T(expert's segment) > R_T(Learner's) per decision on the "
               "Learner's own states); frozen = --teacher_lr=0 (the offline Teacher kept as it is)",
       "commands": "docs/results/pickcube_n10_teacher_learns_report.sh", "runs": rows}
Path("docs/results/pickcube_n10_teacher_learns.json").write_text(json.dumps(out, indent=1))
for k, v in rows.items():
    if "failed_episodes" not in v:
        print(k, [round(e["success_once"] * 100) for e in v["evals"]], round(v["beta"]["mean"], 3))
        continue
    print(k, v["failed_episodes"]["ranks_expert_higher"], v["failed_episodes"]["teacher_cos_mean"],
          [round(e["success_once"] * 100) for e in v.get("evals", [])], v.get("success_rows_joined"))
PY
fi
