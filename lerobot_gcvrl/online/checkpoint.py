"""Checkpoints in LeRobot's layout plus what the online loop needs to resume after a crash or kill -9.

    checkpoints/<step>/pretrained_model/   config.json, model.safetensors, train_config.json, processors
                                            (loadable by lerobot-eval --policy.path=...)
    checkpoints/<step>/training_state/     optimizer, RNG, training_step.json (LeRobot's save_training_state)
                                            + online_buffer.npz (the interaction data) + online_state.json
    checkpoints/last -> <step>

Only the newest `keep_buffers` checkpoints keep online_buffer.npz (it holds every frame so far: 15 GB at paper
scale); in older ones it is replaced by online_buffer.pruned, which says why. They stay loadable for evaluation but
are not resumable: a resume that falls back to one of them would silently restart with an empty buffer.

Each checkpoint is written into a hidden temp folder and renamed into place, and `last` moves only after that,
so a kill at any moment leaves the previous checkpoint intact. Non-finite weights are never written
(`NonFiniteCheckpointError`). On resume, `resumable_checkpoint` reads every file of the checkpoint first; a damaged
one (truncated, unreadable, NaN weights) is named, and the newest earlier complete checkpoint is taken instead.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import zipfile
from pathlib import Path

import torch

from lerobot.common.train_utils import get_step_checkpoint_dir, save_checkpoint, update_last_checkpoint

from lerobot_gcvrl.errors import DamagedCheckpointError, NonFiniteCheckpointError
from lerobot_gcvrl.online.buffer import SequenceBuffer

log = logging.getLogger(__name__)
BUFFER_FILE = "online_buffer.npz"
PRUNED_FILE = "online_buffer.pruned"
STATE_FILE = "online_state.json"
INTERIM_FILE = "interim"  # in a checkpoint written by the wall-clock cadence: deleted once a newer one is complete
REQUIRED_FILES = ("pretrained_model/config.json", "pretrained_model/model.safetensors",
                  "pretrained_model/train_config.json", "training_state/training_step.json",
                  "training_state/optimizer_state.safetensors", f"training_state/{STATE_FILE}")


def _non_finite(tensors: dict) -> list[str]:
    return [k for k, v in tensors.items()
            if isinstance(v, torch.Tensor) and v.is_floating_point() and not torch.isfinite(v).all()]


def _check_finite(policy, optimizer, step: int) -> None:
    bad = _non_finite(policy.state_dict())
    for i, state in enumerate(optimizer.state.values()):
        bad += [f"optimizer state {i}.{k}" for k in _non_finite(state)]
    if bad:
        raise NonFiniteCheckpointError(
            f"Not saving the checkpoint of step {step}: {len(bad)} tensors hold NaN/inf (e.g. {bad[:3]}). "
            "checkpoints/last still points at the last good checkpoint.")


def save_online_checkpoint(output_dir: Path, step: int, total_steps: int, cfg, policy, optimizer, scheduler,
                           preprocessor, postprocessor, buffer: SequenceBuffer | None, loop_state: dict,
                           keep_buffers: int | None = None, interim: bool = False) -> Path:
    """Write the step checkpoint atomically and point `last` at it. `interim`: a wall-clock checkpoint between two
    step milestones (online.save_every_min), only there to resume from; every earlier interim one is deleted once
    this one is complete, so they do not pile up (the milestones stay). Then prune old buffers (keep_buffers)."""
    _check_finite(policy, optimizer, step)
    final = get_step_checkpoint_dir(Path(output_dir), total_steps, step)
    tmp = final.parent / f".tmp_{final.name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    save_checkpoint(tmp, step, cfg, policy, optimizer, scheduler, preprocessor, postprocessor)
    state_dir = tmp / "training_state"
    if buffer is not None:
        buffer.save(state_dir / BUFFER_FILE)
    (state_dir / STATE_FILE).write_text(json.dumps(loop_state, indent=2))
    if interim:
        (tmp / INTERIM_FILE).write_text("Written by online.save_every_min to resume from; deleted once a newer "
                                        "checkpoint is complete.\n")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    update_last_checkpoint(final)
    for old in final.parent.iterdir():
        if old != final and old.is_dir() and not old.is_symlink() and (old / INTERIM_FILE).is_file():
            shutil.rmtree(old)
    if keep_buffers is not None:
        prune_old_buffers(final.parent, keep_buffers)
    return final


def prune_old_buffers(checkpoints_dir: Path, keep: int) -> list[Path]:
    """Delete the online buffer of every step checkpoint but the newest `keep` (only once a newer complete one
    exists: called after `last` moved), leaving PRUNED_FILE in its place. Returns the checkpoints pruned."""
    steps = sorted((p for p in Path(checkpoints_dir).iterdir() if p.is_dir() and not p.is_symlink()
                    and p.name.isdigit()), key=lambda p: int(p.name), reverse=True)
    pruned = []
    for ckpt in steps[keep:]:
        buffer = ckpt / "training_state" / BUFFER_FILE
        if buffer.is_file():
            (ckpt / "training_state" / PRUNED_FILE).write_text(
                f"The online buffer of this checkpoint was deleted to save disk once {keep} newer checkpoints "
                "held theirs (online.keep_buffers). The weights, optimizer and loop state are intact: evaluate "
                "it with lerobot-eval / lerobot-gcvrl-eval; resume from a newer checkpoint.\n")
            buffer.unlink()
            pruned.append(ckpt)
    return pruned


def load_online_state(checkpoint_dir: Path, capacity: int | None = None) -> tuple[dict, SequenceBuffer | None]:
    state_dir = Path(checkpoint_dir) / "training_state"
    state_file = state_dir / STATE_FILE
    if not state_file.is_file():
        raise FileNotFoundError(f"{state_file} not found: {checkpoint_dir} is not a lerobot-gcvrl-train checkpoint.")
    try:
        state = json.loads(state_file.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DamagedCheckpointError(state_file, f"not valid JSON ({exc}).") from exc
    buffer_file = state_dir / BUFFER_FILE
    if not buffer_file.is_file():
        return state, None
    try:
        return state, SequenceBuffer.load(buffer_file, capacity)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise DamagedCheckpointError(buffer_file, f"unreadable online buffer ({type(exc).__name__}: {exc}).") from exc


def _verify_file(path: Path) -> None:
    if path.suffix == ".json":
        try:
            json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DamagedCheckpointError(path, f"not valid JSON ({exc}).") from exc
    elif path.suffix == ".safetensors":
        from safetensors import SafetensorError, safe_open

        try:
            with safe_open(str(path), framework="pt") as f:
                tensors = {k: f.get_tensor(k) for k in f.keys()}
        except (SafetensorError, OSError, RuntimeError) as exc:
            raise DamagedCheckpointError(path, f"not a readable safetensors file ({exc}).") from exc
        if path.name == "model.safetensors" and (bad := _non_finite(tensors)):
            raise DamagedCheckpointError(path, f"{len(bad)} weight tensors hold NaN/inf (e.g. {bad[:3]}).")
    elif path.suffix == ".npz":
        try:  # the zip directory is at the end: any truncation loses it
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
        except (zipfile.BadZipFile, OSError) as exc:
            raise DamagedCheckpointError(path, f"not a readable .npz ({exc}).") from exc
        if "meta.npy" not in names:
            raise DamagedCheckpointError(path, "not an online buffer (no 'meta' array).")


def verify_checkpoint(checkpoint_dir: Path) -> None:
    """Read every file of a checkpoint (JSON, safetensors, the buffer's zip directory) and raise
    DamagedCheckpointError naming the first missing or damaged one."""
    checkpoint_dir = Path(checkpoint_dir)
    if (pruned := checkpoint_dir / "training_state" / PRUNED_FILE).is_file():
        raise DamagedCheckpointError(pruned, "its online buffer was deleted to save disk (online.keep_buffers): "
                                     "resuming here would restart with an empty buffer; resume from a newer "
                                     f"checkpoint, e.g. {checkpoint_dir.parent / 'last'}.")
    for rel in REQUIRED_FILES:
        if not (checkpoint_dir / rel).is_file():
            raise DamagedCheckpointError(checkpoint_dir / rel, "missing; the checkpoint is incomplete.")
    for path in sorted(checkpoint_dir.rglob("*")):
        if path.is_file():
            _verify_file(path)


def _step_of(checkpoint_dir: Path) -> int | None:
    name = Path(checkpoint_dir).resolve().name
    return int(name) if name.isdigit() else None


def resumable_checkpoint(checkpoint_dir: Path) -> Path:
    """`checkpoint_dir` if every file of it reads; else the newest earlier complete checkpoint beside it, with a
    warning naming the damaged file; else DamagedCheckpointError naming it."""
    checkpoint_dir = Path(checkpoint_dir)
    try:
        verify_checkpoint(checkpoint_dir)
        return checkpoint_dir
    except DamagedCheckpointError as exc:
        damaged = exc
    if damaged.path.name == PRUNED_FILE:  # not damaged: an older checkpoint, asked for by name
        raise damaged
    step = _step_of(checkpoint_dir)
    resolved = checkpoint_dir.resolve()
    earlier = sorted((p for p in checkpoint_dir.parent.iterdir()
                      if p.is_dir() and not p.is_symlink() and p.name.isdigit() and p.resolve() != resolved
                      and (step is None or int(p.name) < step)), key=lambda p: int(p.name), reverse=True)
    skipped = []
    for candidate in earlier:
        try:
            verify_checkpoint(candidate)
        except DamagedCheckpointError as exc:
            skipped.append(str(exc))
            continue
        msg = (f"Checkpoint {resolved} is damaged: {damaged} Resuming from the previous complete checkpoint "
               f"{candidate} (step {int(candidate.name)}) instead; the run redoes the steps after it"
               + (f" (also skipped: {'; '.join(skipped)})" if skipped else "") + ".")
        log.warning(msg)
        return candidate
    raise DamagedCheckpointError(damaged.path, f"{damaged.reason} No earlier complete checkpoint in "
                                 f"{checkpoint_dir.parent} to resume from"
                                 + (f" (damaged too: {'; '.join(skipped)})" if skipped else "")
                                 + "; start a new run with another --output_dir.")
