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

import numpy as np
from game_presets import h1, plot, runs_row

from lerobot_magic.scripts.cli import parse_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class GatherConfig:
    runs: dict[str, str] = field(default_factory=dict)  # label -> run folder pattern with {seed}
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    name: str = "games"
    h1_against: str | None = None  # a label: H1's figures for the other labels against this one
    # Read each run as it stood at this env step (a game resumed past it keeps its earlier evaluations; `up_to`)
    up_to: int | None = None
    # Rows of earlier results files to show beside these runs: results file -> its labels (the same checkpoints and
    # evaluation seeds, run in an earlier session). They are copied as they are, marked with the file they came from.
    earlier: dict[str, list[str]] = field(default_factory=dict)
    note: str = ""  # what the runs are, stored in the results file
    output_dir: Path = REPO_ROOT / "docs" / "results"


def up_to(summary: dict, env_steps: int | None, path: Path) -> dict:
    """The summary as it read at `env_steps`, for a game resumed past it: its evaluations up to that point (rounded to
    100 steps, as `curve` reads them), success_after the last of them, and beta and the outcome trial as the run's
    metrics.jsonl logged them at its last row at or before the point (the trial's counts lag the point by the rows
    logged after the last update of that row: one or two episodes); wall_s stays the whole run's."""
    if env_steps is None:
        return summary
    evals = [e for e in summary["evals"] if round(e["env_step"], -2) <= env_steps]
    if not evals or round(evals[-1]["env_step"], -2) != env_steps:
        raise SystemExit(f"benchmarks/gather_games.py: {path} has no evaluation at --up_to={env_steps}; its points are "
                         f"{[e['env_step'] for e in summary['evals']]}")
    out = {**summary, "evals": evals, "success_after": {k: evals[-1][k] for k in ("success_once", "success_at_end")},
           "env_steps": env_steps}
    metrics = path.parent / "metrics.jsonl"
    rows = [json.loads(line) for line in metrics.read_text().splitlines()] if metrics.exists() else []
    rows = [r for r in rows if r["env_step"] <= env_steps]
    betas = [r["coupling/beta_mean"] for r in rows if "coupling/beta_mean" in r]
    if betas:
        out["beta"] = {"mean": float(np.mean(betas)), "std": float(np.std(betas)), "last": betas[-1]}
    trial = [r for r in rows if "trial/plain_episodes" in r]
    if summary.get("outcome_trial") is not None and trial:
        t = trial[-1]
        out["outcome_trial"] = {"successes": [t["trial/plain_successes"], t["trial/steered_successes"]],
                                "episodes": [t["trial/plain_episodes"], t["trial/steered_episodes"]],
                                "beta": t["coupling/outcome_beta"]}
    return out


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
        per_seed = [up_to(json.loads(p.read_text()), args.up_to, p) for p in paths]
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
