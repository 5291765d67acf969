"""Shipping a checkpoint as policies/<name>/: LeRobot's pretrained_model files copied into a hidden temp folder beside
the destination, that copy evaluated on held-out seeds, the card and its numbers written beside it, then the folder
renamed into place. A failure at any point leaves no folder (or the previous one, with force) behind."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

from lerobot_gcvrl.errors import ShipError
from lerobot_gcvrl.shipping.card import CARD, EVAL_INFO, SHIP_INFO, STRIP, card_text, pct, ship_info
from lerobot_gcvrl.shipping.evaluate import eval_precision, evaluate_folder
from lerobot_gcvrl.shipping.source import COPIED, COPIED_GLOBS, check_source
from lerobot_gcvrl.shipping.strip import success_strip


def ship(src: Path, name: str, policies_dir: Path, episodes: int, seed: int, eval_dir: Path, videos: int | None,
         video_size: int, batch: int, force: bool, device: str | None = None, train_command: str | None = None,
         machine: str | None = None, also_fp32: bool = False) -> Path:
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise ShipError(f"--name must be letters, digits, '_', '-' or '.', got {name!r}.")
    if episodes < 1:
        raise ShipError(f"--eval-episodes must be >= 1, got {episodes}.")
    src = Path(src)
    train_cfg = check_source(src)
    dest = Path(policies_dir) / name
    if dest.resolve() == src.resolve():
        raise ShipError(f"{src} is already the shipped folder {dest}.")
    if dest.exists() and not force:
        raise ShipError(f"{dest} exists: pass --force to replace it (the old folder stays until the new one is "
                        "complete).")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.parent / f".tmp_{name}"
    old = dest.parent / f".old_{name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        tmp.mkdir()
        files = [src / f for f in COPIED] + sorted({p for g in COPIED_GLOBS for p in src.glob(g)})
        for f in files:
            shutil.copyfile(f, tmp / f.name)
            os.chmod(tmp / f.name, 0o644)
        videos = episodes if videos is None else videos
        print(f"Evaluating {src} on {episodes} held-out episodes (seeds {seed}-{seed + episodes - 1}) ...",
              flush=True)
        result = evaluate_folder(tmp, train_cfg, episodes, seed, Path(eval_dir), videos, video_size, batch, device)
        result["precision"] = eval_precision(tmp, device)
        fp32 = fp32_eval(tmp, train_cfg, episodes, seed, Path(eval_dir), batch, device, result["precision"]) \
            if also_fp32 else None
        others = [fp32] if fp32 else []
        eps = result["episodes"]
        strip = None
        success_video = next((e["video"] for e in eps if e["success"] and e.get("video")), None)
        if success_video:
            strip = success_strip(Path(success_video), tmp / STRIP)
        info = ship_info(name, src, train_cfg, result, episodes, seed, Path(eval_dir), strip is not None,
                         train_command, machine, others)
        (tmp / EVAL_INFO).write_text(json.dumps({**{k: v for k, v in result.items() if k != "videos"},
                                                 "episodes": info["episodes"]}, indent=2) + "\n")
        (tmp / SHIP_INFO).write_text(json.dumps({k: v for k, v in info.items() if k != "episodes"}, indent=2) + "\n")
        (tmp / CARD).write_text(card_text(info))
        if dest.exists():
            if old.exists():
                shutil.rmtree(old)
            os.rename(dest, old)
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not dest.exists():
            os.rename(old, dest)
        raise
    shutil.rmtree(old, ignore_errors=True)
    e = info["eval"]
    print(f"Shipped {dest}: success {pct(e['success_rate'])} % ({e['successes']}/{episodes}, Wilson 95 % CI "
          f"{pct(e['wilson_ci95'][0])}-{pct(e['wilson_ci95'][1])} %), {info['agent_steps']} agent steps, seed "
          f"{info['seed']}. Card: {dest / CARD}" + (f"; eval videos: {e['videos_dir']}" if e["videos_dir"] else ""))
    return dest


def fp32_eval(folder: Path, train_cfg: dict, episodes: int, seed: int, eval_dir: Path, batch: int,
              device: str | None, main_precision: str) -> dict | None:
    """The same held-out seeds with bf16 autocast off: what the policy does on a CPU without native bf16 (an
    AVX2-only EPYC), where a ~10 % policy can flip on tiny numeric changes. None where the main eval ran fp32."""
    if main_precision == "fp32":
        print("--also-fp32: the eval already ran fp32 on this machine (no native bf16, or bf16_autocast off); "
              "no second eval.", flush=True)
        return None
    print(f"Evaluating again with bf16 autocast off (fp32) on the same {episodes} seeds ...", flush=True)
    result = evaluate_folder(folder, train_cfg, episodes, seed, eval_dir / "fp32", 0, 0, batch, device, fp32=True)
    return {**result, "precision": "fp32"}
