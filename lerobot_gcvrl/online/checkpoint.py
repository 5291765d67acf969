"""Checkpoints in LeRobot's layout plus what the online loop needs to resume after a crash or kill -9.

    checkpoints/<step>/pretrained_model/   config.json, model.safetensors, train_config.json, processors
                                            (loadable by lerobot-eval --policy.path=...)
    checkpoints/<step>/training_state/     optimizer, RNG, training_step.json (LeRobot's save_training_state)
                                            + online_buffer.npz (the interaction data) + online_state.json
    checkpoints/last -> <step>

Each checkpoint is written into a hidden temp folder and renamed into place, and `last` moves only after that,
so a kill at any moment leaves the previous checkpoint intact.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from lerobot.common.train_utils import get_step_checkpoint_dir, save_checkpoint, update_last_checkpoint

from lerobot_gcvrl.online.buffer import SequenceBuffer

BUFFER_FILE = "online_buffer.npz"
STATE_FILE = "online_state.json"


def save_online_checkpoint(output_dir: Path, step: int, total_steps: int, cfg, policy, optimizer, scheduler,
                           preprocessor, postprocessor, buffer: SequenceBuffer | None, loop_state: dict) -> Path:
    final = get_step_checkpoint_dir(Path(output_dir), total_steps, step)
    tmp = final.parent / f".tmp_{final.name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    save_checkpoint(tmp, step, cfg, policy, optimizer, scheduler, preprocessor, postprocessor)
    state_dir = tmp / "training_state"
    if buffer is not None:
        buffer.save(state_dir / BUFFER_FILE)
    (state_dir / STATE_FILE).write_text(json.dumps(loop_state, indent=2))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    update_last_checkpoint(final)
    return final


def load_online_state(checkpoint_dir: Path, capacity: int | None = None) -> tuple[dict, SequenceBuffer | None]:
    state_dir = Path(checkpoint_dir) / "training_state"
    state_file = state_dir / STATE_FILE
    if not state_file.is_file():
        raise FileNotFoundError(f"{state_file} not found: {checkpoint_dir} is not a lerobot-gcvrl-train checkpoint.")
    state = json.loads(state_file.read_text())
    buffer_file = state_dir / BUFFER_FILE
    return state, (SequenceBuffer.load(buffer_file, capacity) if buffer_file.is_file() else None)
