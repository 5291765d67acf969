"""The reward benchmark's results files: results/rewards/<task>.json (merged model by model) and the table of all
of them that `lerobot-gcvrl-reward-benchmark` rewrites between two markers of results/rewards/README.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

TABLE_START, TABLE_END = "<!-- reward-benchmark-table:start -->", "<!-- reward-benchmark-table:end -->"


def merge_results(path: Path, header: dict, new: dict[str, dict]) -> dict:
    """Add/replace models in results/rewards/<task>.json; results made on another held-out set are dropped."""
    old = json.loads(path.read_text()) if path.exists() else {}
    same = old.get("heldout", {}).get("episodes") == header["heldout"]["episodes"] and \
        old.get("heldout", {}).get("image_size") == header["heldout"]["image_size"]
    models = dict(old.get("models", {})) if same else {}
    for name, res in new.items():
        prev = models.get(name, {})
        kept = prev.get("goals", {}) if prev.get("sources") == res.get("sources") else {}  # other goals, same seeds
        models[name] = {**res, "goals": {**kept, **res["goals"]}}
    data = {**header, "models": models}
    path.write_text(json.dumps(_finite(data), indent=1) + "\n")
    return data


def _finite(obj):
    if isinstance(obj, float):
        return None if not np.isfinite(obj) else round(obj, 4)
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _fmt(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.2f}"


def results_table(folder: Path) -> str:
    """Markdown table of every results/rewards/<task>.json."""
    lines = ["| task | reward model | goal | seeds | rho_progress mean | rho_progress min | pair accuracy mean "
             "| AUC (value return) mean | AUC min | AUC (delta return) mean | held-out episodes (ok / failed) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in sorted(folder.glob("*.json")):
        data = json.loads(f.read_text())
        if "models" not in data or "task" not in data:
            continue
        for model, res in data["models"].items():
            for goal, agg in res["goals"].items():
                ps = agg["per_seed"][0]
                lines.append(
                    f"| {data['task']} | {model} | {goal} | {agg['n_seeds']} | {_fmt(agg['mean']['rho_progress'])} "
                    f"| {_fmt(agg['min']['rho_progress'])} | {_fmt(agg['mean'].get('pair_accuracy'))} "
                    f"| {_fmt(agg['mean']['auc_value_return'])} "
                    f"| {_fmt(agg['min']['auc_value_return'])} | {_fmt(agg['mean']['auc_delta_return'])} "
                    f"| {ps['n_successful']} / {ps['n_failed']} |")
    return "\n".join(lines)


def update_readme_table(readme: Path, folder: Path) -> Path:
    """Rewrite the table between the markers of results/rewards/README.md (the markers are added if missing)."""
    table = results_table(folder)
    block = f"{TABLE_START}\n{table}\n{TABLE_END}"
    text = readme.read_text() if readme.exists() else "# Reward benchmark (issue 11)\n\n"
    if TABLE_START in text and TABLE_END in text:
        pre, rest = text.split(TABLE_START, 1)
        text = pre + block + rest.split(TABLE_END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    readme.write_text(text)
    return readme
