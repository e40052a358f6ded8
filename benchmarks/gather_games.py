"""Gather finished `magic-finetune` runs into one results table and plot, mean +- std over seeds.

    .venv/bin/python benchmarks/gather_games.py --seeds='[0,1,2]' --name=pickcube_n10_teacher200 \
        --runs='{"A0_dir_beta1, 200-demo Teacher": "outputs/report_teacher200/A0_dir_beta1_teacher200_frozen_s{seed}",
                 "A0_dir_beta1, 10-demo Teacher": "outputs/report_teacher200/A0_dir_beta1_teacher10_frozen_s{seed}",
                 "A1": "outputs/report_teacher200/A1_s{seed}"}'

For runs started by hand (or in several processes) rather than by `benchmarks/game_presets.py`: each label's
folder pattern (`{seed}` replaced) must hold the run's summary.json; `--earlier='{<results json>: [<label>, ...]}'`
adds rows of an earlier results file beside them, marked with its name. The table rows, curves and plot are
game_presets.py's (`runs_row`, `plot`), with H1's figures against `--h1_against` when given: for the first label
(`h1`) and for each label run here (`h1_each`).
A label whose runs are not all finished is left out and named. Writes docs/results/<name>.json and .png.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from game_presets import h1, plot, runs_row

from lerobot_magic.scripts.cli import parse_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class GatherConfig:
    runs: dict[str, str] = field(default_factory=dict)  # label -> run folder pattern with {seed}
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    name: str = "games"
    h1_against: str | None = None  # a label: H1's figures for the other labels against this one
    # Rows of earlier results files to show beside these runs: results file -> its labels (the same checkpoints and
    # evaluation seeds, run in an earlier session). They are copied as they are, marked with the file they came from.
    earlier: dict[str, list[str]] = field(default_factory=dict)
    note: str = ""  # what the runs are, stored in the results file
    output_dir: Path = REPO_ROOT / "docs" / "results"


def main() -> None:
    args = parse_config(GatherConfig, "benchmarks/gather_games.py")
    if not args.runs:
        raise SystemExit("benchmarks/gather_games.py: --runs='{<label>: <run folder with {seed}>, ...}' is required")
    table, missing, first = {}, {}, None
    for label, pattern in args.runs.items():
        paths = [Path(pattern.replace("{seed}", str(seed))) / "summary.json" for seed in args.seeds]
        absent = [str(p.parent) for p in paths if not p.exists()]
        if absent:
            missing[label] = absent
            continue
        per_seed = [json.loads(p.read_text()) for p in paths]
        first = first or per_seed[0]
        table[label] = {**runs_row(per_seed, per_seed[0]["description"]), "runs": [str(p.parent) for p in paths]}
    if not table:
        raise SystemExit(f"benchmarks/gather_games.py: no label has all its runs; missing {missing}")
    for results_file, labels in args.earlier.items():
        rows = json.loads(Path(results_file).read_text())["presets"]
        unknown = [label for label in labels if label not in rows]
        if unknown:
            raise SystemExit(f"benchmarks/gather_games.py: {results_file} has no rows {unknown}; it has {sorted(rows)}")
        for label in labels:
            table[f"{label} ({Path(results_file).stem})"] = {**rows[label], "from": results_file}
    result = {"task": first["task"], "env_steps": first["env_steps"], "eval_episodes": first["eval_episodes"],
              "seeds": args.seeds, "note": args.note, "machine": "2 CPU cores, no GPU", "presets": table,
              "missing": missing}
    labels = list(table)
    if args.h1_against in table and labels[0] != args.h1_against:
        # several Teacher variants beside one A1: each one's H1 figures; `h1` names the first's
        result["h1_each"] = {label: h1(table[label]["curve"], table[args.h1_against]["curve"])
                             for label in labels if label != args.h1_against and "from" not in table[label]}
        result["h1"] = {"a0": labels[0], "a1": args.h1_against, **result["h1_each"][labels[0]]}
    args.output_dir.mkdir(parents=True, exist_ok=True)
    out = args.output_dir / f"{args.name}.json"
    out.write_text(json.dumps(result, indent=2))
    plot_args = type("PlotArgs", (), {"env_steps": first["env_steps"], "eval_episodes": first["eval_episodes"],
                                      "seeds": args.seeds, "task": first["task"]})
    plot(table, plot_args, args.output_dir / f"{args.name}.png")
    for label, row in table.items():
        c = row["curve"]
        points = " / ".join(f"{m:.0%}+-{s:.0%}" for m, s in zip(c["success_once_mean"], c["success_once_std"]))
        print(f"{label}: success_once at {c['env_step']}: {points}")
    if missing:
        print(f"left out (unfinished): {missing}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
