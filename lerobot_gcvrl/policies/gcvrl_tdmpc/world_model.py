"""The TOLD world model of Eq. 1 (TD-MPC as used by MoDem): encoder h, dynamics d, reward R, twin Q, policy prior pi.

    z_t = h(o_t, s_t)        z_{t+1} = d(z_t, a_t)        r_t = R(z_t, a_t)        Q1, Q2 (z_t, a_t)        a_t = pi(z_t)

Shapes: images (N, C, H, W) float in [0, 1] with C = 3 x frame_stack x cameras (+3 with the goal image); state (N, S);
z (N, latent_dim); a (N, action_dim). Leading dims of MLP inputs may be anything.
"""

from __future__ import annotations

import copy
import math
import weakref

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn
from torch.optim.optimizer import register_optimizer_step_post_hook

from lerobot_gcvrl.policies.gcvrl_tdmpc import pixel_kernel
from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import full_precision


def _orthogonal_init(module: nn.Module) -> None:
    """TD-MPC's init: orthogonal weights (ReLU gain for convs), zero biases."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Conv2d):
        nn.init.orthogonal_(module.weight, nn.init.calculate_gain("relu"))
        if module.bias is not None:
            nn.init.zeros_(module.bias)


def mlp(in_dim: int, hidden: int, out_dim: int, n_hidden: int = 2) -> nn.Sequential:
    """Linear -> ELU (x n_hidden) -> Linear."""
    layers: list[nn.Module] = []
    dim = in_dim
    for _ in range(n_hidden):
        layers += [nn.Linear(dim, hidden), nn.ELU()]
        dim = hidden
    layers.append(nn.Linear(dim, out_dim))
    return nn.Sequential(*layers)


def fp32_op(fn, *tensors: Tensor) -> Tensor:
    """fn on fp32 copies of its inputs with autocast off: R's and Q's last layers (fp32_value_out). Under bf16
    autocast their outputs would be bf16, rounding a Q of ~100 to 0.5, the size of the Q gaps between actions;
    their inputs keep bf16's rounding, which costs nothing measurable (results/fidelity, "Precision")."""
    with full_precision(tensors[0].device.type):
        return fn(*(t.float() for t in tensors))


def conv_out_size(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


def conv_layout(image_size: int, num_3x3: int = 0) -> list[tuple[int, int]]:
    """(kernel, stride) of each conv: 7s2, 5s2, then 3s2 convs (automatic: while the map stays >= 2 px)."""
    layout = [(7, 2), (5, 2)]
    size = conv_out_size(conv_out_size(image_size, 7, 2), 5, 2)
    if size < 1:
        raise ValueError(f"image_size {image_size} is too small for the encoder (needs >= 17).")
    if num_3x3 > 0:
        layout += [(3, 2)] * num_3x3
    else:
        while conv_out_size(size, 3, 2) >= 2:
            layout.append((3, 2))
            size = conv_out_size(size, 3, 2)
    return layout


class Encoder(nn.Module):
    """h: conv stack on the stacked frames -> Linear(latent), plus a state MLP added to it, then a fuse MLP (MoDem).
    Without images (in_channels 0: TD-MPC's state modality, e.g. DMControl) h is the state MLP alone:
    Linear(S, enc_dim) -> ELU -> Linear(latent)."""

    def __init__(self, in_channels: int, image_size: int, state_dim: int, cfg):
        super().__init__()
        self.state_dim, self.channels_last = state_dim, cfg.channels_last
        self.has_images = in_channels > 0
        if not self.has_images:
            if state_dim < 1:
                raise ValueError("The encoder needs images or a state (both are missing).")
            self.state_enc = mlp(state_dim, cfg.enc_dim, cfg.latent_dim, n_hidden=1)
            return
        convs: list[nn.Module] = []
        channels, size = in_channels, image_size
        for kernel, stride in conv_layout(image_size, cfg.num_3x3_convs):
            # In-place ReLU: no second activation-sized allocation per conv (the conv's backward does not need its
            # output), which on CPU costs as much as the ReLU itself (page faults of a fresh buffer).
            convs += [nn.Conv2d(channels, cfg.num_channels, kernel, stride), nn.ReLU(inplace=True)]
            channels, size = cfg.num_channels, conv_out_size(size, kernel, stride)
        self.convs = nn.Sequential(*convs)
        self.image_proj = nn.Linear(channels * size * size, cfg.latent_dim)
        if state_dim > 0:
            self.state_enc = mlp(state_dim, cfg.enc_dim, cfg.latent_dim, n_hidden=1)
            self.fuse = mlp(cfg.latent_dim, cfg.enc_dim, cfg.latent_dim, n_hidden=1)

    def forward(self, image: Tensor | None, state: Tensor | None) -> Tensor:
        if not self.has_images:
            return self.state_enc(state)
        if self.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)
        z = self.image_proj(self._conv_features(image).flatten(1))
        if self.state_dim > 0:
            z = self.fuse(z + self.state_enc(state))
        return z


    def _conv_features(self, image: Tensor) -> Tensor:
        """Conv stack. Without autograd on CPU (the target encoder and the no-grad next-step encodes: ~90% of the
        update's conv work), bf16 convs run as oneDNN's conv with a fused ReLU post-op: the same numbers without a
        separate pass over the activations (slow in bf16, ~10% of the bf16 update). With autograd, in fp32, or
        where the op is missing: the plain nn.Sequential."""
        dtype = torch.get_autocast_dtype("cpu") if torch.is_autocast_enabled("cpu") else image.dtype
        if torch.is_grad_enabled() or image.device.type != "cpu" or dtype != torch.bfloat16 or _FUSED_CONV is None:
            return self.convs(image)  # fp32: the separate in-place ReLU is cheap, keep the exact eager path
        x = image.to(dtype)
        for conv in self.convs[::2]:
            w, b = conv.weight.to(dtype), conv.bias.to(dtype)
            x = _FUSED_CONV(x, w, b, conv.padding, conv.stride, conv.dilation, conv.groups, "relu", [None], "")
        return x


# oneDNN conv + pointwise post-op (what torch.compile uses on CPU); None in builds without mkldnn.
_FUSED_CONV = getattr(torch.ops.mkldnn, "_convolution_pointwise", None) if torch.backends.mkldnn.is_available() else None


class TwinQ(nn.Module):
    """Q1, Q2 fused into batched matmuls: Linear -> LayerNorm -> Tanh -> Linear -> ELU -> Linear, per head."""

    def __init__(self, in_dim: int, hidden: int, n_heads: int = 2, fp32_out: bool = False):
        super().__init__()
        self.n_heads, self.hidden, self.fp32_out = n_heads, hidden, fp32_out
        self.w1 = nn.Parameter(torch.empty(in_dim, n_heads * hidden))  # both heads' first layers in one matmul
        self.b1 = nn.Parameter(torch.zeros(n_heads * hidden))
        self.ln_w = nn.Parameter(torch.ones(n_heads, hidden))
        self.ln_b = nn.Parameter(torch.zeros(n_heads, hidden))
        self.w2 = nn.Parameter(torch.empty(n_heads, hidden, hidden))
        self.b2 = nn.Parameter(torch.zeros(n_heads, 1, hidden))
        self.w3 = nn.Parameter(torch.zeros(n_heads, hidden, 1))  # last layer zero-init, as TD-MPC
        self.b3 = nn.Parameter(torch.zeros(n_heads, 1, 1))
        with torch.no_grad():
            for i in range(n_heads):
                w = torch.empty(hidden, in_dim)
                nn.init.orthogonal_(w)
                self.w1[:, i * hidden : (i + 1) * hidden] = w.T
                w2 = torch.empty(hidden, hidden)
                nn.init.orthogonal_(w2)
                self.w2[i] = w2.T

    def forward(self, x: Tensor, detach_params: bool = False) -> Tensor:
        """x (..., in_dim) -> (n_heads, ..., 1). detach_params: no gradient into Q (the policy loss)."""
        params = [self.w1, self.b1, self.ln_w, self.ln_b, self.w2, self.b2, self.w3, self.b3]
        if detach_params:
            params = [p.detach() for p in params]
        return self.head_forward(x, params, self.n_heads, self.hidden, fp32_out=self.fp32_out)

    @staticmethod
    def head_forward(x: Tensor, params: list[Tensor], n_heads: int, hidden: int, act=F.elu,
                     fp32_out: bool = False) -> Tensor:
        w1, b1, ln_w, ln_b, w2, b2, w3, b3 = params
        lead = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        h = torch.addmm(b1, x, w1).view(-1, n_heads, hidden)
        h = torch.tanh(F.layer_norm(h, (hidden,)) * ln_w + ln_b).transpose(0, 1)  # (heads, N, hidden)
        h = act(torch.baddbmm(b2, h, w2))
        q = fp32_op(torch.baddbmm, b3, h, w3) if fp32_out else torch.baddbmm(b3, h, w3)  # (heads, N, 1)
        return q.view(n_heads, *lead, 1)


class WorldModel(nn.Module):
    """The five components of Eq. 1 with TD-MPC's forward methods: encode, next, pi, Q."""

    def __init__(self, in_channels: int, image_size: int, state_dim: int, action_dim: int, cfg):
        super().__init__()
        self.action_dim, self.latent_dim = action_dim, cfg.latent_dim
        self.encoder = Encoder(in_channels, image_size, state_dim, cfg)
        self.dynamics = mlp(cfg.latent_dim + action_dim, cfg.mlp_dim, cfg.latent_dim)
        self.reward = mlp(cfg.latent_dim + action_dim, cfg.mlp_dim, 1)
        self.pi_net = mlp(cfg.latent_dim, cfg.mlp_dim, action_dim)
        self.apply(_orthogonal_init)
        self.q = TwinQ(cfg.latent_dim + action_dim, cfg.mlp_dim, fp32_out=bool(getattr(cfg, "fp32_value_out", False)))
        self.straight_through = bool(getattr(cfg, "pi_straight_through", False))
        nn.init.zeros_(self.reward[-1].weight)  # zero-init reward head, as TD-MPC
        nn.init.zeros_(self.reward[-1].bias)

    @property
    def fp32_value_out(self) -> bool:
        """R's and Q's last layers in fp32 under autocast (config fp32_value_out; settable for A/Bs)."""
        return self.q.fp32_out

    @fp32_value_out.setter
    def fp32_value_out(self, value: bool) -> None:
        self.q.fp32_out = bool(value)

    def encode(self, image: Tensor, state: Tensor | None) -> Tensor:
        return self.encoder(image, state)

    def next(self, z: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        """(d(z, a), R(z, a)) with R squeezed to (...,)."""
        x = torch.cat([z, a], dim=-1)
        if not self.fp32_value_out:
            return self.dynamics(x), self.reward(x).squeeze(-1)
        *hidden, last = self.reward
        h = x
        for layer in hidden:
            h = layer(h)
        return self.dynamics(x), fp32_op(F.linear, h, last.weight, last.bias).squeeze(-1)

    def pi(self, z: Tensor, std: float = 0.0, clip: float = 0.3) -> Tensor:
        """tanh policy prior; std > 0 adds N(0, std) noise clipped to +-clip, then clamps to [-1, 1]."""
        return self.prior_noise(torch.tanh(self.pi_net(z)), std, clip, self.straight_through)

    @staticmethod
    def prior_noise(mu: Tensor, std: float, clip: float, straight_through: bool = False) -> Tensor:
        """straight_through: the clamp passes the gradient as if it were the identity (TD-MPC's TruncatedNormal);
        the values are the clamp's either way."""
        if std > 0:
            eps = (torch.randn_like(mu) * std).clamp(-clip, clip)
            noisy = mu + eps
            mu = noisy.clamp(-1.0, 1.0)
            if straight_through and noisy.requires_grad:
                mu = noisy + (mu - noisy).detach()
        return mu

    def Q(self, z: Tensor, a: Tensor, detach_params: bool = False) -> Tensor:  # noqa: N802
        """(2, ..., ) Q1 and Q2."""
        return self.q(torch.cat([z, a], dim=-1), detach_params=detach_params).squeeze(-1)


def _elu_table(device: torch.device) -> Tensor:
    """F.elu of every bf16 value, indexed by the value's 16 bits: bf16 ELU as one gather (CPU's F.elu on bf16 is a
    float expm1 per element, ~35% of the planner's elementwise time). Built with F.elu itself, so it is F.elu's own
    result; its vector and scalar paths agree on every non-NaN bf16 input (checked exhaustively, test_planner_fast)."""
    table = _ELU_TABLES.get(device)
    if table is None:
        bits = torch.arange(65536, dtype=torch.int32, device=device).to(torch.uint16)
        table = _ELU_TABLES[device] = F.elu(bits.view(torch.bfloat16))
    return table


_ELU_TABLES: dict[torch.device, Tensor] = {}


def elu_bf16(x: Tensor) -> Tensor:
    """F.elu(x) for bf16 x by table look-up (same values; NaN stays NaN)."""
    idx = x.view(torch.uint16).to(torch.int32).reshape(-1)
    return _elu_table(x.device).index_select(0, idx).view(x.shape)


class PlannerView:
    """The planner's next / pi / Q with the matmul weights already cast to autocast's dtype, kept between plans.

    Under autocast every F.linear / addmm / baddbmm casts its fp32 weights to bf16; autocast caches those casts only
    until its context exits (one action) and not at all under torch.inference_mode (LeRobot's eval loop). Here the
    casts are made once per weight change (key: the process's optimizer step count, and every weight's version
    counter and storage, so an optimizer step, load_state_dict, an in-place change or .to() refreshes them; only
    writes through `.data` would go unseen) and passed in bf16, which autocast leaves as they are: the same ops on
    the same bf16 operands, so the same numbers. The twin Q's LayerNorm scale and shift stay fp32 (plain mul/add,
    which autocast does not cast: fp32 by type promotion, as in TwinQ.forward). On CPU bf16, ELU is a table look-up (elu_bf16: F.elu's own values).
    """

    def __init__(self, model: WorldModel, dtype: torch.dtype):
        self.action_dim = model.action_dim
        cast = lambda t: t.detach().to(dtype)  # noqa: E731
        self._mlps = {name: [(cast(m.weight), cast(m.bias)) for m in getattr(model, name) if isinstance(m, nn.Linear)]
                      for name in ("dynamics", "reward", "pi_net")}
        q, self._fp32_out = model.q, model.fp32_value_out
        out = (lambda t: t.detach()) if self._fp32_out else cast  # R's and Q's last layers: fp32 (fp32_op)
        if self._fp32_out:
            self._mlps["reward"][-1] = tuple(out(t) for t in (model.reward[-1].weight, model.reward[-1].bias))
        self._q = [cast(q.w1), cast(q.b1), q.ln_w.detach(), q.ln_b.detach(), cast(q.w2), cast(q.b2), out(q.w3),
                   out(q.b3)]
        self._q_shape = (q.n_heads, q.hidden)
        self._act = elu_bf16 if dtype == torch.bfloat16 and q.w1.device.type == "cpu" else F.elu

    def _mlp(self, name: str, x: Tensor) -> Tensor:
        layers = self._mlps[name]
        for w, b in layers[:-1]:
            x = self._act(F.linear(x, w, b))
        w, b = layers[-1]
        return fp32_op(F.linear, x, w, b) if name == "reward" and self._fp32_out else F.linear(x, w, b)

    def next(self, z: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([z, a], dim=-1)
        return self._mlp("dynamics", x), self._mlp("reward", x).squeeze(-1)

    def pi(self, z: Tensor, std: float = 0.0, clip: float = 0.3) -> Tensor:
        return WorldModel.prior_noise(torch.tanh(self._mlp("pi_net", z)), std, clip)

    def Q(self, z: Tensor, a: Tensor) -> Tensor:  # noqa: N802
        n_heads, hidden = self._q_shape
        return TwinQ.head_forward(torch.cat([z, a], dim=-1), self._q, n_heads, hidden, self._act,
                                  fp32_out=self._fp32_out).squeeze(-1)


_PLANNER_VIEWS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # WorldModel -> (key, PlannerView)
# Optimizer steps seen in this process: torch's fused Adam (the policy's preset) updates the weights without bumping
# their version counters, so every optimizer step (any optimizer) also invalidates the views.
_OPTIMIZER_STEPS = [0]


def _count_step(optimizer, args, kwargs) -> None:
    _OPTIMIZER_STEPS[0] += 1


register_optimizer_step_post_hook(_count_step)


def planner_view(model: WorldModel) -> WorldModel | PlannerView:
    """What plan() rolls out: a PlannerView under autocast (cached while the weights stay the same), else the model."""
    device = model.q.w1.device.type
    if not torch.is_autocast_enabled(device) or torch.is_grad_enabled():
        return model
    dtype = torch.get_autocast_dtype(device)
    params = [p for name in ("dynamics", "reward", "pi_net", "q") for p in getattr(model, name).parameters()]
    versions = tuple((p._version, p.data_ptr(), p.dtype, p.device) for p in params)
    key = (dtype, model.fp32_value_out, _OPTIMIZER_STEPS[0], versions)
    cached = _PLANNER_VIEWS.get(model)
    if cached is None or cached[0] != key:
        cached = _PLANNER_VIEWS[model] = (key, PlannerView(model, dtype))
    return cached[1]


class TargetModel(nn.Module):
    """EMA copies of the encoder (consistency targets) and the twin Q (TD targets)."""

    def __init__(self, model: WorldModel):
        super().__init__()
        self.encoder = copy.deepcopy(model.encoder)
        self.q = copy.deepcopy(model.q)
        self.requires_grad_(False)

    def Q(self, z: Tensor, a: Tensor) -> Tensor:  # noqa: N802
        return self.q(torch.cat([z, a], dim=-1)).squeeze(-1)

    @torch.no_grad()
    def ema_(self, model: WorldModel, tau: float) -> None:
        """target <- (1 - tau) target + tau online."""
        for mine, theirs in ((self.encoder, model.encoder), (self.q, model.q)):
            tgt = list(mine.parameters())
            src = [p.detach() for p in theirs.parameters()]
            torch._foreach_lerp_(tgt, src, tau)

    @torch.no_grad()
    def copy_(self, model: WorldModel) -> None:
        self.encoder.load_state_dict(model.encoder.state_dict())
        self.q.load_state_dict(model.q.state_dict())


_SCALE_CHUNK = 16  # samples per uint8 -> float pass: a 224 px window of 16 samples is ~60 MB of float32


def _replicate_padded(
    frames: Tensor, pad: int, dtype: torch.dtype, channels_last: bool, reuse: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """(B, T, C, h, w) -> (padded, storage): `padded` is the logical (B, T, C, h+2p, w+2p) replicate-padded copy in
    `dtype`, a view of `storage`, which is laid out (B, h+2p, w+2p, T, C) if channels_last. One pass over the frames that also casts and changes the layout. `reuse`: a previous result
    to overwrite if it has the same shape, dtype and device (saves page-faulting ~100 MB of fresh memory per call)."""
    b, t, c, h, w = frames.shape
    hp, wp = h + 2 * pad, w + 2 * pad
    shape = (b, hp, wp, t, c) if channels_last else (b, t, c, hp, wp)
    if reuse is not None and reuse.is_contiguous() and reuse.shape == shape and reuse.dtype == dtype and reuse.device == frames.device:
        buf = reuse
    else:
        buf = torch.empty(shape, dtype=dtype, device=frames.device)
    out = buf.permute(0, 3, 4, 1, 2) if channels_last else buf
    if frames.dtype == torch.uint8:  # pixels as stored: scale as float32 x / 255 (the numbers of a float batch), in
        for i in range(0, b, _SCALE_CHUNK):  # chunks, so no float32 copy of the whole window ever exists
            out[i : i + _SCALE_CHUNK, ..., pad : pad + h, pad : pad + w].copy_(
                frames[i : i + _SCALE_CHUNK].to(torch.float32).div_(255.0))
    else:
        out[..., pad : pad + h, pad : pad + w].copy_(frames)
    if pad > 0:  # edge rows (interior columns), then edge columns (all rows, so corners are right)
        out[..., :pad, pad : pad + w].copy_(out[..., pad : pad + 1, pad : pad + w].expand(b, t, c, pad, w))
        out[..., pad + h :, pad : pad + w].copy_(out[..., pad + h - 1 : pad + h, pad : pad + w].expand(b, t, c, pad, w))
        out[..., :pad].copy_(out[..., pad : pad + 1].expand(b, t, c, hp, pad))
        out[..., pad + w :].copy_(out[..., pad + w - 1 : pad + w].expand(b, t, c, hp, pad))
    return out, buf


def _crops(
    padded: Tensor, sample: Tensor, frame: Tensor, top: Tensor, left: Tensor, length: int, h: int, w: int, cl: bool
) -> Tensor:
    """(N, length*C, h, w) crops of a _replicate_padded tensor: crop i = frames frame[i] .. frame[i]+length-1 of sample
    sample[i], rows top[i] .. top[i]+h-1, cols left[i] .. left[i]+w-1 (all (N,) long); NHWC-strided if cl. One
    index_select over an overlapping as_strided view whose dim 0 is the start element: no per-pixel index tensor."""
    s_b, s_t, s_c, s_r, s_w = padded.stride()
    k = length * padded.shape[2]  # frames and channels merge into one channel dim (s_t == C * s_c in both layouts)
    n_start = padded.numel() - ((k - 1) * s_c + (h - 1) * s_r + (w - 1) * s_w)  # last valid start + 1
    offsets = sample * s_b + frame * s_t + top * s_r + left * s_w
    if cl:  # select (h, w, k) blocks -> contiguous NHWC crops
        view = padded.as_strided((n_start, h, w, k), (1, s_r, s_w, s_c))
        return view.index_select(0, offsets).permute(0, 3, 1, 2)
    view = padded.as_strided((n_start, k, h, w), (1, s_c, s_r, s_w))
    return view.index_select(0, offsets)


def shifted_stacks(
    frames: Tensor,
    frame_stack: int,
    pad: int,
    goal: Tensor | None = None,
    n_stacks: int | None = None,
    dtype: torch.dtype | None = None,
    channels_last: bool = False,
    workspace: dict[str, Tensor] | None = None,
) -> Tensor:
    """Frame stacks straight from a window, each randomly shifted (pad 0: no augmentation).

    frames (B, T, C, h, w) -> (B, n, frame_stack*C (+ C_goal), h, w): stack j = frames j .. j+fs-1 (oldest first),
    plus goal[:, j+fs-1] if given (goal (B, 1, C, h, w): the same goal for every stack); each (sample, stack) gets its
    own shift (DrQ replicate-pad + crop). uint8 frames are scaled to [0, 1] on the way (float32 if no dtype).
    The result is a (B, n) view of a step-major (n, B, ...) buffer, so stacks[:, 1:] flattens to (n-1)*B images
    without a copy; with channels_last each image is NHWC (what oneDNN's fast bf16 convs want), and `dtype` casts
    on the way. uint8 windows on CPU go through the C++ pixel kernel (pixel_kernel.py, one pass); otherwise one padded
    copy + one crop copy per input, with `workspace` (a dict the caller keeps) holding the padded copies between calls
    so their memory is not faulted in afresh each time. Both paths give the same numbers.
    """
    b, t, c, h, w = frames.shape
    n = t - frame_stack + 1 if n_stacks is None else n_stacks
    frames = frames[:, : n + frame_stack - 1]  # don't pad frames no stack uses (e.g. the BC phase's n = 1)
    dtype = (torch.float32 if frames.dtype == torch.uint8 else frames.dtype) if dtype is None else dtype
    dev = frames.device
    if pad > 0:  # same draws, same order as a (B*n, 2) randint: (row, col) shift of each (sample, stack)
        shift = torch.randint(-pad, pad + 1, (b * n, 2), device=dev).view(b, n, 2).transpose(0, 1) + pad
        top, left = shift[..., 0].reshape(-1), shift[..., 1].reshape(-1)
    else:
        top = left = torch.zeros(n * b, dtype=torch.long, device=dev)
    step = torch.arange(n, device=dev).repeat_interleave(b)  # step-major order of the crops
    sample = torch.arange(b, device=dev).repeat(n)
    one_goal = goal is not None and goal.shape[1] == 1  # one goal per sample (the buffer's), else one per frame
    goal_frame = None if goal is None else torch.zeros_like(step) if one_goal else step + frame_stack - 1
    kernel = _pixel_kernel(frames, goal, dtype, channels_last)
    if kernel is not None:  # the same crops in one C++ pass (pixel_kernel.py)
        empty = torch.empty(0, dtype=torch.uint8)
        out = kernel.shifted_stacks_uint8(frames.contiguous(), empty if goal is None else goal.contiguous(), sample,
                                          step, step if goal_frame is None else goal_frame, top.contiguous(),
                                          left.contiguous(), frame_stack, pad, dtype == torch.bfloat16)
        return out.permute(0, 3, 1, 2).view(n, b, out.shape[3], h, w).transpose(0, 1)

    def crops(name: str, x: Tensor, frame: Tensor, length: int) -> Tensor:
        reuse = None if workspace is None else workspace.get(name)
        padded, buf = _replicate_padded(x, pad, dtype, channels_last, reuse)
        if workspace is not None:
            workspace[name] = buf
        return _crops(padded, sample, frame, top, left, length, h, w, channels_last)

    out = crops("frames", frames, step, frame_stack)  # (n*B, fs*C, h, w), step-major
    if goal is not None:
        out = torch.cat([out, crops("goal", goal, goal_frame, 1)], dim=1)
    return out.view(n, b, *out.shape[1:]).transpose(0, 1)


def _pixel_kernel(frames: Tensor, goal: Tensor | None, dtype: torch.dtype, channels_last: bool):
    """The compiled kernel where it applies (uint8 CPU windows, NHWC out, bf16 or fp32) and could be built, else None."""
    if not (channels_last and frames.dtype == torch.uint8 and frames.device.type == "cpu"
            and dtype in (torch.bfloat16, torch.float32) and (goal is None or goal.dtype == torch.uint8)):
        return None
    return pixel_kernel.load()


def linear_schedule(schedule: tuple[float, float, float], step: int) -> float:
    """MoDem's linear(init, final, duration)."""
    init, final, duration = schedule
    mix = min(max(step / max(duration, 1.0), 0.0), 1.0)
    return init + mix * (final - init)


def shift_pad(image_size: int, ratio: float) -> int:
    return int(math.floor(image_size * ratio + 1e-9))
