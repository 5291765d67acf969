"""The card's success strip: frames of a successful held-out episode beside its goal image, in one JPEG."""

from __future__ import annotations

import os
from pathlib import Path

import av
import numpy as np
from PIL import Image, ImageDraw


def success_strip(video: Path, out: Path, n_frames: int = 6, height: int = 160) -> Path | None:
    """A JPEG strip of `n_frames` frames (policy view, the last one at the first success) of a success video,
    followed by the goal image, labelled with the agent step."""
    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    if not frames:
        return None
    w = frames[0].shape[1] // 2
    idx = np.linspace(0, len(frames) - 1, n_frames).round().astype(int)
    tiles = [(frames[i][:, :w], f"t={i}") for i in idx] + [(frames[0][:, w:], "goal")]
    scale = height / frames[0].shape[0]
    width = max(1, round(w * scale))
    strip = Image.new("RGB", (width * len(tiles), height))
    for j, (tile, label) in enumerate(tiles):
        img = Image.fromarray(tile).resize((width, height), Image.BILINEAR)
        draw = ImageDraw.Draw(img)
        draw.rectangle((0, 0, 7 * len(label) + 6, 14), fill=(0, 0, 0))
        draw.text((3, 2), label, fill=(255, 255, 255))
        strip.paste(img, (j * width, 0))
    tmp = out.with_name(f".{out.name}.tmp")
    strip.save(tmp, format="JPEG", quality=85)
    os.replace(tmp, out)
    return out
