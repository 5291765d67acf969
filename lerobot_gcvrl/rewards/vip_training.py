"""In-domain VIP: train phi with the VIP objective (Eq. 3 of the paper, as VIP's official trainer computes it).

Per sample (one video drawn uniformly):  start ~ U{0..T-3},  goal ~ U{start+1..T-1},  s0 ~ U{start..goal-1},
s1 = min(s0+1, goal);  reward r = -1 (s0 never equals the goal).  With S(x, g) = -||x - g||_2 and gamma = 0.98:

    L_VIP = (1-gamma) * mean(-S(e_start, e_goal)) + log(eps + mean(exp(-(r + gamma*S(e_s1, e_goal) - S(e_s0, e_goal)))))
            + [num_negatives > 0] log(eps + mean over shuffled (s0, s1) pairs of the same exp term)
    L = L_VIP + l1weight * mean ||e||_1 + l2weight * mean ||e||_2      (over all 4 embeddings of every sample)

Augmentation "rctraj": one random resized crop per sample, the same for its 4 frames. Everything is a knob of
VIPTrainingConfig; the defaults are the official ones except the backbone, input size, batch, step count,
learning rate and crop range, which are sized for minutes on a CPU (ResNet-18 at 64 px, lr 1e-3);
`size=50, image_size=224, batch_size=32, lr=1e-4, crop_scale=(0.2, 1.0), resize_ratio=256/224` is the official
recipe (use a GPU).
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from lerobot_gcvrl.rewards.preprocessing import Layout, imagenet_normalize, resize_uint8
from lerobot_gcvrl.rewards.vip_model import VIPEncoder, VIPEncoderConfig, save_vip_encoder
from lerobot_gcvrl.rewards.vip_reward import vip_value  # S(x, g) = V(x; g) = -||x - g||_2, defined once

EPSILON = 1e-8  # inside VIP's log(eps + mean(exp(...)))


@dataclass
class VIPTrainingConfig:
    # ResNet depth (18/34/50). 18 trains on a CPU in minutes; 50 is the official architecture (use a GPU).
    size: int = 18
    # "resnet" (ResNet-<size>) or "conv" (vip_model.small_convnet: for many more steps on a CPU).
    backbone: str = "resnet"
    # Embedding dimension (official 1024).
    hidden_dim: int = 1024
    # Square input side the encoder is trained and used at (official 224; 64 keeps CPU training to minutes and
    # still shows the door, latch and hand clearly).
    image_size: int = 64
    # Resize ratio for frames of another size (1.0 = plain resize; VIP's 256/224 resizes then centre-crops).
    resize_ratio: float = 1.0
    # Optimiser steps and samples per step (official: 2,000,000 steps of batch 32; each sample = 4 frames).
    steps: int = 300
    batch_size: int = 16
    # Adam learning rate. Official 1e-4 (over 2M steps); 1e-3 for the few hundred steps a CPU affords (measured on
    # door: held-out rho 0.52 after 100 steps at 1e-4, 0.91 after 50 steps at 1e-3).
    lr: float = 1e-3
    # Discount of the implicit value function (official 0.98; VIP's load_vip never overrides it).
    gamma: float = 0.98
    # Extra shuffled (s0, s1) pairings per batch in the contrastive term (official 3).
    num_negatives: int = 3
    # Weights of the L1 / L2 norm penalties on the embeddings (official 0.001 each).
    l1weight: float = 0.001
    l2weight: float = 0.001
    # Random resized crop scale range applied identically to a sample's 4 frames (official (0.2, 1.0); the milder
    # (0.5, 1.0) is what the measured CPU runs used); None turns augmentation off.
    crop_scale: tuple[float, float] | None = (0.5, 1.0)
    # Polyak average of the weights (and BatchNorm statistics) kept during training and saved instead of the last
    # iterate: e <- decay * e + (1 - decay) * w after every step. At lr 1e-3 over a few hundred steps the last
    # iterate's quality swings from checkpoint to checkpoint (door demo rho 0.54-0.80 every 50 steps); the
    # average smooths that out. None = save the last iterate (the official trainer).
    ema_decay: float | None = 0.99
    seed: int = 0
    # Torch device ("cpu", "cuda"); threads for CPU torch (None = leave torch's setting).
    device: str = "cpu"
    num_threads: int | None = None
    # Record the loss every `log_every` steps (mean over the window) and call eval_fn every `eval_every` steps.
    log_every: int = 10
    eval_every: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.steps < 1 or self.batch_size < 2:
            raise ValueError(f"steps must be >= 1 and batch_size >= 2, got {self.steps}, {self.batch_size}.")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}.")
        if self.crop_scale is not None:
            lo, hi = self.crop_scale
            if not 0.0 < lo <= hi <= 1.0:
                raise ValueError(f"crop_scale must satisfy 0 < lo <= hi <= 1, got {self.crop_scale}.")
        if self.ema_decay is not None and not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1) or None, got {self.ema_decay}.")

    def encoder_config(self) -> VIPEncoderConfig:
        return VIPEncoderConfig(
            size=self.size, backbone=self.backbone, hidden_dim=self.hidden_dim, input_size=self.image_size,
            resize_ratio=self.resize_ratio,
        )


# ----------------------------------------------------------------------------------------------- the objective
def vip_loss(
    embeddings: torch.Tensor,
    gamma: float = 0.98,
    num_negatives: int = 3,
    l1weight: float = 0.001,
    l2weight: float = 0.001,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The VIP loss of a batch of embeddings (B, 4, D) ordered (start, goal, s0, s1); returns (loss, metrics)."""
    if embeddings.ndim != 3 or embeddings.shape[1] != 4:
        raise ValueError(f"embeddings must be (B, 4, D) = (start, goal, s0, s1), got {tuple(embeddings.shape)}.")
    e0, eg, es0, es1 = embeddings.unbind(1)
    reward = -1.0  # R(s; g) = 1[s == g] - 1, and s0 < goal always
    v0 = vip_value(e0, eg)
    v_s, v_next = vip_value(es0, eg), vip_value(es1, eg)
    start_term = (1.0 - gamma) * (-v0).mean()
    td_term = torch.log(EPSILON + torch.exp(-(reward + gamma * v_next - v_s)).mean())
    vip = start_term + td_term
    negatives = torch.zeros((), device=embeddings.device)
    if num_negatives > 0:
        neg_s, neg_next = [], []
        for _ in range(num_negatives):
            perm = torch.randperm(len(es0), generator=generator).to(embeddings.device)
            neg_s.append(vip_value(es0[perm], eg))
            neg_next.append(vip_value(es1[perm], eg))
        neg_s, neg_next = torch.cat(neg_s), torch.cat(neg_next)
        negatives = torch.log(EPSILON + torch.exp(-(reward + gamma * neg_next - neg_s)).mean())
        vip = vip + negatives
    flat = embeddings.reshape(-1, embeddings.shape[-1])
    l1 = torch.linalg.vector_norm(flat, ord=1, dim=-1).mean()
    l2 = torch.linalg.vector_norm(flat, ord=2, dim=-1).mean()
    loss = vip + l1weight * l1 + l2weight * l2
    metrics = {
        "loss": loss.item(), "vip_loss": vip.item(), "start_term": start_term.item(), "td_term": td_term.item(),
        "negatives_term": negatives.item(), "l1": l1.item(), "l2": l2.item(),
    }
    return loss, metrics


# ----------------------------------------------------------------------------------------------- sampling
def sample_vip_indices(lengths: Sequence[int], batch_size: int, rng: np.random.Generator,
                       video_weights: Sequence[float] | None = None) -> np.ndarray:
    """(B, 5) int array of (video, start, goal, s0, s1) drawn as VIP's official buffer does.

    Videos are drawn uniformly (official), or in proportion to `video_weights` (e.g. to keep the few demos from
    being drowned by many env-made episodes)."""
    lengths = np.asarray(lengths)
    if np.any(lengths < 3):
        raise ValueError(f"Every training video needs >= 3 frames, got lengths {lengths.tolist()}.")
    if video_weights is None:
        video = rng.integers(0, len(lengths), batch_size)
    else:
        w = np.asarray(video_weights, np.float64)
        if w.shape != lengths.shape or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"video_weights must be {len(lengths)} non-negative numbers with a positive sum.")
        video = rng.choice(len(lengths), batch_size, p=w / w.sum())
    n = lengths[video]
    start = rng.integers(0, n - 2)  # U{0..T-3}
    goal = rng.integers(start + 1, n)  # U{start+1..T-1}
    s0 = rng.integers(start, goal)  # U{start..goal-1}
    s1 = np.minimum(s0 + 1, goal)
    return np.stack([video, start, goal, s0, s1], axis=1)


def random_resized_crop_same(frames: torch.Tensor, scale: tuple[float, float], rng: np.random.Generator) -> torch.Tensor:
    """One RandomResizedCrop (aspect ratio 3/4..4/3) per sample of (B, K, C, S, S) float frames, shared by its K frames."""
    b, k, c, h, w = frames.shape
    out = torch.empty_like(frames)
    log_ratio = (math.log(3 / 4), math.log(4 / 3))
    for i in range(b):
        ch, cw = h, w
        for _ in range(10):
            area = h * w * rng.uniform(*scale)
            ratio = math.exp(rng.uniform(*log_ratio))
            cw_try, ch_try = round(math.sqrt(area * ratio)), round(math.sqrt(area / ratio))
            if 0 < cw_try <= w and 0 < ch_try <= h:
                ch, cw = ch_try, cw_try
                break
        top, left = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
        crop = frames[i, :, :, top : top + ch, left : left + cw]
        out[i] = F.interpolate(crop, size=(h, w), mode="bilinear", align_corners=False, antialias=True)
    return out


# ----------------------------------------------------------------------------------------------- training
class WeightAverage:
    """Exponential moving average of a module's floating-point parameters and buffers (integer buffers copied)."""

    def __init__(self, module: torch.nn.Module, decay: float):
        self.decay = decay
        self.module = copy.deepcopy(module).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, module: torch.nn.Module) -> None:
        live = module.state_dict()
        for name, avg in self.module.state_dict().items():
            if avg.is_floating_point():
                avg.lerp_(live[name], 1.0 - self.decay)
            else:
                avg.copy_(live[name])


@dataclass
class VIPTrainingResult:
    encoder: VIPEncoder
    history: dict[str, list[float]]  # "step" and each metric of vip_loss, averaged per log window
    evals: list[dict]  # eval_fn outputs, each with its "step"
    seconds: float


def prepare_videos(videos: Sequence, image_size: int, layout: Layout = "NHWC", resize_ratio: float = 1.0) -> list[torch.Tensor]:
    """uint8 videos (T, H, W, 3) or (T, 3, H, W) -> uint8 (T, 3, S, S) tensors at the training size."""
    return [resize_uint8(v, image_size, layout, resize_ratio) for v in videos]


def train_vip(
    videos: Sequence,
    config: VIPTrainingConfig | None = None,
    layout: Layout = "NHWC",
    eval_fn: Callable[[VIPEncoder], dict] | None = None,
    progress: bool = True,
    video_weights: Sequence[float] | None = None,
) -> VIPTrainingResult:
    """Train an encoder with the VIP objective on uint8 videos (each one episode, frames in time order); videos are
    sampled uniformly or in proportion to `video_weights`."""
    config = config or VIPTrainingConfig()
    if config.num_threads:
        torch.set_num_threads(config.num_threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    data = prepare_videos(videos, config.image_size, layout, config.resize_ratio)
    if not data:
        raise ValueError("No training videos.")
    lengths = [len(v) for v in data]

    encoder = VIPEncoder(config.encoder_config()).to(config.device)
    optimizer = torch.optim.Adam(encoder.parameters(), lr=config.lr)
    average = WeightAverage(encoder, config.ema_decay) if config.ema_decay is not None else None

    def current() -> VIPEncoder:  # the encoder that evals see and that is returned: the average when there is one
        return average.module if average is not None else encoder

    history: dict[str, list[float]] = {"step": []}
    window: list[dict[str, float]] = []
    evals: list[dict] = []
    if eval_fn is not None and config.eval_every:
        evals.append({"step": 0, **eval_fn(current())})
    t0 = time.perf_counter()
    bar = tqdm(range(1, config.steps + 1), desc="VIP training", disable=not progress, dynamic_ncols=True)
    for step in bar:
        encoder.train()
        idx = sample_vip_indices(lengths, config.batch_size, rng, video_weights)
        batch = torch.stack([data[v][list(frames)] for v, *frames in idx.tolist()])  # (B, 4, 3, S, S) uint8
        x = batch.to(config.device).float().div_(255.0)
        if config.crop_scale is not None:
            x = random_resized_crop_same(x, config.crop_scale, rng)
        b, k = x.shape[:2]
        emb = encoder(imagenet_normalize(x.reshape(b * k, *x.shape[2:]))).reshape(b, k, -1)
        loss, metrics = vip_loss(
            emb, config.gamma, config.num_negatives, config.l1weight, config.l2weight, generator=generator
        )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if average is not None:
            average.update(encoder)
        window.append(metrics)
        if step % config.log_every == 0 or step == config.steps:
            history["step"].append(step)
            for key in metrics:
                history.setdefault(key, []).append(float(np.mean([m[key] for m in window])))
            bar.set_postfix(loss=f"{history['loss'][-1]:.3f}")
            window = []
        if eval_fn is not None and config.eval_every and (step % config.eval_every == 0 or step == config.steps):
            evals.append({"step": step, **eval_fn(current())})
    final = current().eval()
    return VIPTrainingResult(final, history, evals, time.perf_counter() - t0)


def save_training_run(result: VIPTrainingResult, config: VIPTrainingConfig, folder: str | Path) -> Path:
    """Checkpoint (model.safetensors + config.json, loadable by load_vip_encoder), history.json, loss_curve.png."""
    folder = Path(folder)
    result.encoder.config.extra = {"training": _jsonable(asdict(config)), "train_seconds": round(result.seconds, 1)}
    save_vip_encoder(result.encoder, folder)
    (folder / "history.json").write_text(json.dumps({"history": result.history, "evals": result.evals}, indent=1))
    plot_loss_curve(result.history, folder / "loss_curve.png")
    return folder


def plot_loss_curve(history: dict[str, list[float]], path: str | Path, title: str = "VIP training loss") -> Path:
    import matplotlib  # lazy: matplotlib takes ~1 s to import, for plots only; Agg before pyplot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3), dpi=90)
    axes[0].plot(history["step"], history["loss"], label="total")
    axes[0].plot(history["step"], history["vip_loss"], label="VIP (Eq. 3)", alpha=0.7)
    axes[0].set_xlabel("step")
    axes[0].set_title(title)
    axes[0].legend()
    axes[1].plot(history["step"], history["start_term"], label="(1-γ)·E[-V(s0;g)]")
    axes[1].plot(history["step"], history["td_term"], label="log E exp(TD)")
    axes[1].plot(history["step"], history["negatives_term"], label="negatives")
    axes[1].set_xlabel("step")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj
