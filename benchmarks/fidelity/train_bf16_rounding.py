"""lerobot-gcvrl-train with bf16 autocast's rounding (precision.BF16Rounding) over the whole run: the learning half of
the bf16 A/B on a CPU without native bf16, where `policy.bf16_autocast` resolves to fp32. Same flags as
lerobot-gcvrl-train; run_one.sh runs it with TRAIN=benchmarks/fidelity/train_bf16_rounding.py. Every matmul and
conv forward of acting, updates and evals, and every matmul of the backward pass, rounds its operands and result
to bf16 (conv backward stays fp32; the DMC state models have no conv); Adam's weights stay fp32, as under autocast.
The run's summary.json says so ("precision")."""

import json
import sys
from pathlib import Path

from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import BF16Rounding
from lerobot_gcvrl.scripts import train


def flag(argv: list[str], name: str) -> str | None:
    for i, a in enumerate(argv):
        if a.startswith(f"{name}="):
            return a.split("=", 1)[1]
        if a == name and i + 1 < len(argv):
            return argv[i + 1]
    return None


def run_dir(argv: list[str]) -> Path | None:
    """--output_dir, or the run of a resumed checkpoint's
    <run>/checkpoints/<step>/pretrained_model/train_config.json."""
    if out := flag(argv, "--output_dir"):
        return Path(out)
    config = flag(argv, "--config_path")
    return Path(config).resolve().parents[3] if config and "checkpoints" in Path(config).parts else None


if __name__ == "__main__":
    with BF16Rounding():
        try:
            train.main()
        finally:
            out = run_dir(sys.argv[1:])
            if out is not None and (out / "summary.json").exists():
                summary = json.loads((out / "summary.json").read_text())
                summary["precision"] = "bf16 rounding emulated in fp32 (BF16Rounding)"
                (out / "summary.json").write_text(json.dumps(summary, indent=2))
