"""Image preprocessing for VIP encoders, with an explicit input contract.

Contract (the same for the official ResNet-50 VIP and for in-domain encoders):
- input: uint8 frames in [0, 255], batched, either NHWC (env observations, decoded videos) or NCHW (torch images),
  as a numpy array or a torch tensor; the layout is named by the caller, never guessed from the values
  (VIP's own forward guesses "pixels are 0-255 when max > 2", which a dark frame breaks);
- output: float32 NCHW on `device`, scaled by 1/255, resized to the encoder's `input_size` the way VIP does it
  (Resize(256) + CenterCrop(224) for 224 px, the same 256/224 ratio for other sizes; in-domain encoders may
  use ratio 1, a plain resize) when the frames are not already input_size x input_size, then ImageNet mean/std
  normalised.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
RESIZE_RATIO = 256 / 224  # VIP: Resize(256) then CenterCrop(224)

Layout = Literal["NHWC", "NCHW"]


def as_uint8_nchw(frames: np.ndarray | torch.Tensor, layout: Layout = "NHWC") -> torch.Tensor:
    """Check the contract and return the frames as a uint8 NCHW tensor (no copy when already NCHW)."""
    if layout not in ("NHWC", "NCHW"):
        raise ValueError(f"layout must be 'NHWC' or 'NCHW', got {layout!r}.")
    if isinstance(frames, np.ndarray):
        if frames.dtype != np.uint8:
            raise TypeError(f"Frames must be uint8 in [0, 255], got numpy dtype {frames.dtype}.")
        frames = torch.from_numpy(np.ascontiguousarray(frames))
    elif isinstance(frames, torch.Tensor):
        if frames.dtype != torch.uint8:
            raise TypeError(
                f"Frames must be uint8 in [0, 255], got torch dtype {frames.dtype} "
                "(LeRobotDataset returns float [0, 1] frames unless built with return_uint8=True)."
            )
    else:
        raise TypeError(f"Frames must be a numpy array or torch tensor, got {type(frames).__name__}.")
    if frames.ndim != 4:
        hint = " (one frame: add a batch axis, e.g. frame[None])" if frames.ndim == 3 else ""
        raise ValueError(f"Frames must be batched ({layout}, 4 dims), got shape {tuple(frames.shape)}{hint}.")
    channel_axis = 3 if layout == "NHWC" else 1
    if frames.shape[channel_axis] != 3:
        raise ValueError(
            f"Frames in {layout} layout must have 3 (RGB) channels on axis {channel_axis}, "
            f"got shape {tuple(frames.shape)}."
        )
    if frames.shape[0] == 0:
        raise ValueError("Frames batch is empty.")
    return frames.permute(0, 3, 1, 2) if layout == "NHWC" else frames


def resize_center_crop(x: torch.Tensor, size: int, ratio: float = RESIZE_RATIO) -> torch.Tensor:
    """VIP's Resize(round(size*ratio)) (shorter side, antialiased bilinear) + CenterCrop(size) on float NCHW.

    ratio 256/224 is VIP's own; ratio 1.0 is a plain resize of square frames (in-domain encoders use it so that
    224 px demos and 84 px env frames show the same field of view)."""
    h, w = x.shape[-2:]
    if (h, w) == (size, size):
        return x
    if ratio < 1.0:
        raise ValueError(f"resize ratio must be >= 1 (resize then crop), got {ratio}.")
    short = round(size * ratio)
    if h <= w:
        new_h, new_w = short, max(short, round(w * short / h))
    else:
        new_h, new_w = max(short, round(h * short / w)), short
    x = F.interpolate(x, size=(new_h, new_w), mode="bilinear", align_corners=False, antialias=True)
    top, left = (new_h - size) // 2, (new_w - size) // 2
    return x[..., top : top + size, left : left + size]


def imagenet_normalize(x: torch.Tensor) -> torch.Tensor:
    mean = torch.tensor(IMAGENET_MEAN, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def uint8_to_float(frames: torch.Tensor, device: torch.device | str = "cpu") -> torch.Tensor:
    """uint8 NCHW -> float32 NCHW in [0, 1] on device."""
    return frames.to(device=device, non_blocking=True).to(torch.float32).div_(255.0)


def preprocess(
    frames: np.ndarray | torch.Tensor,
    input_size: int = 224,
    layout: Layout = "NHWC",
    device: torch.device | str = "cpu",
    resize_ratio: float = RESIZE_RATIO,
) -> torch.Tensor:
    """uint8 frames (see the module contract) -> normalised float32 NCHW input of a VIP encoder."""
    x = uint8_to_float(as_uint8_nchw(frames, layout), device)
    return imagenet_normalize(resize_center_crop(x, input_size, resize_ratio))


def resize_uint8(
    frames: np.ndarray | torch.Tensor, size: int, layout: Layout = "NHWC", resize_ratio: float = RESIZE_RATIO
) -> torch.Tensor:
    """Frames brought to size x size by the same resize + centre crop, kept as uint8 NCHW (for training buffers)."""
    x = as_uint8_nchw(frames, layout)
    if tuple(x.shape[-2:]) == (size, size):
        return x.contiguous()
    y = resize_center_crop(x.to(torch.float32), size, resize_ratio)
    return y.round_().clamp_(0, 255).to(torch.uint8).contiguous()
