"""Push a fine-tuned policy to the Hugging Face Hub in LeRobot format, with a model card that states
how it was made (preset, task, steps, success before and after, beta_t statistics)."""

from __future__ import annotations

from pathlib import Path

from huggingface_hub import HfApi, ModelCard, ModelCardData


def model_card(repo_id: str, summary: dict) -> ModelCard:
    beta = summary["beta"]
    before, after = summary["success_before"], summary["success_after"]
    fmt = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
    content = f"""---
{ModelCardData(library_name="lerobot", license="apache-2.0", pipeline_tag="robotics",
               tags=["lerobot", "robotics", "magic", "maniskill", summary["task"]]).to_yaml()}
---

# MAGIC policy `{repo_id}`

A [MAGIC](https://github.com/huggingface/lerobot) policy (`--policy.type=magic`, plugin
`lerobot_policy_magic`) fine-tuned online with `magic-finetune`.

| | |
|---|---|
| preset | {summary["preset"]}: {summary["description"]} |
| task | {summary["task"]} (ManiSkill3) |
| env steps | {summary["env_steps"]} |
| Learner updates | {summary["learner_updates"]} |
| success before (once / at end) | {before["success_once"]:.0%} / {before["success_at_end"]:.0%} over {summary["eval_episodes"]} episodes |
| success after (once / at end) | {after["success_once"]:.0%} / {after["success_at_end"]:.0%} over {summary["eval_episodes"]} episodes |
| beta_t (mean / std over logged updates, last) | {fmt(beta["mean"])} / {fmt(beta["std"])}, {fmt(beta["last"])} |
| expert queries used | {summary["queries"]["used"]} |

Load it with `MagicPolicy.from_pretrained("{repo_id}")` after `import lerobot_policy_magic`, or
evaluate it with `lerobot-eval --policy.path={repo_id} --env.type=maniskill --env.task={summary["task"]}`.
"""
    return ModelCard(content)


def push_policy(folder: Path, repo_id: str, summary: dict, private: bool = False) -> str:
    card = model_card(repo_id, summary)
    card.validate()
    card.save(Path(folder) / "README.md")
    api = HfApi()
    api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
    info = api.upload_folder(repo_id=repo_id, folder_path=str(folder), repo_type="model",
                             commit_message=f"magic-finetune {summary['preset']} on {summary['task']}")
    return str(getattr(info, "commit_url", info))
