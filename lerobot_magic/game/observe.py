"""What a person watches during and after a game: rerun (beta_t per env step), metric rows
(metrics.jsonl, optionally Weights & Biases), and the curves PNG at the end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RRD_NAME = "game.rrd"


class RerunLog:
    """beta_t, R_T, Q_task, Q_shaped, success and the executed segment of sub-env 0 on an `env_step`
    timeline. beta_t is decided once per segment, so it is constant over the segment's steps."""

    def __init__(self, mode: str, output_dir: Path, file_name: str = RRD_NAME, application_id: str = "magic_finetune"):
        self.enabled = mode != "off"
        self.path = output_dir / file_name if mode == "save" else None
        if not self.enabled:
            return
        import rerun as rr

        self.rr = rr
        self.recording = rr.RecordingStream(application_id)
        if mode == "spawn":
            self.recording.spawn()
        else:
            self.recording.save(str(self.path))

    def segment(self, env_step: int, num_steps: int, values: dict[str, float], rewards: np.ndarray,
                success: np.ndarray, segment_xyz: np.ndarray, tcp_xyz: np.ndarray, took_over: bool) -> None:
        if not self.enabled:
            return
        rr, rec = self.rr, self.recording
        rec.set_time("env_step", sequence=env_step)
        rec.log("segment/targets", rr.LineStrips3D([segment_xyz], colors=[(230, 120, 20) if took_over else (40, 140, 240)]))
        rec.log("segment/tcp", rr.Points3D([tcp_xyz], radii=0.01))
        for k in range(num_steps):
            rec.set_time("env_step", sequence=env_step + k)
            for name, value in values.items():
                rec.log(name, rr.Scalars(float(value)))
            rec.log("env/reward", rr.Scalars(float(rewards[k])))
            rec.log("env/success", rr.Scalars(float(success[k])))
            rec.log("env/expert_takeover", rr.Scalars(float(took_over)))

    def close(self) -> None:
        if self.enabled:
            self.recording.flush()
            self.recording.disconnect()


class MetricsLog:
    """One JSON row per logged Learner update (appended, so a resumed run continues the file)."""

    def __init__(self, output_dir: Path, wandb_cfg=None, run_config: dict | None = None):
        self.path = output_dir / "metrics.jsonl"
        self.wandb = None
        if wandb_cfg is not None and wandb_cfg.enable:
            import wandb

            self.wandb = wandb.init(project=wandb_cfg.project, entity=wandb_cfg.entity, notes=wandb_cfg.notes,
                                    id=wandb_cfg.run_id, mode=wandb_cfg.mode, dir=str(output_dir),
                                    config=run_config, resume="allow")

    def log(self, row: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(row) + "\n")
        if self.wandb is not None:
            self.wandb.log(row, step=int(row["env_step"]))

    def rows(self) -> list[dict]:
        if not self.path.exists():
            return []
        return [json.loads(line) for line in self.path.read_text().splitlines() if line.strip()]

    def truncate_after(self, env_step: int) -> None:
        """On resume: drop rows written after the checkpoint, so the file matches the restored run."""
        kept = [r for r in self.rows() if r["env_step"] <= env_step]
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in kept))
        tmp.replace(self.path)

    def close(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()


def plot_curves(rows: list[dict], evals: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("Evaluation", None),
        ("Coupling beta_t", ["coupling/beta_mean"]),
        ("Dual critic", ["critic/q_task_mean", "critic/q_shaped_mean"]),
        ("TD losses", ["critic/q_task_loss", "critic/q_shaped_loss"]),
        ("Teacher", ["teacher/infonce_accuracy", "teacher/reward_mean"]),
        ("Expert queries", ["queries/used", "queries/takeovers", "queries/labels"]),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7))
    steps = [r["env_step"] for r in rows]
    for ax, (name, keys) in zip(axes.flat, panels):
        if keys is None:
            x = [e["env_step"] for e in evals]
            ax.plot(x, [e["success_once"] for e in evals], "o-", label="success_once")
            ax.plot(x, [e["success_at_end"] for e in evals], "s--", label="success_at_end")
            ax.set_ylim(-0.05, 1.05)
        else:
            for key in keys:
                if any(key in r for r in rows):
                    ax.plot(steps, [r.get(key, np.nan) for r in rows], label=key)
            if name == "TD losses":
                ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("env step")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
