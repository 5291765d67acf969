"""Where `bf16_autocast` can run: bf16 convs and matmuls need hardware support.

On CPU, oneDNN's bf16 convolutions need AVX512-BF16 / AMX or AVX-NE-CONVERT (Xeons since Cooper Lake); elsewhere
(e.g. an AVX2-only AMD EPYC, 2026-12-17) the fused no-grad convs fail ("mkldnn_convolution: bf16 path needs the cpu
support ...") and the rest is emulated: BC updates ran ~8x slower than fp32 there (1.16 s vs 0.14 s). So the policy
runs fp32 on such a device: the same method, numbers within bf16 tolerance (tests/policies/test_learning_unchanged.py).
"""

from __future__ import annotations

import contextlib
import functools
import logging

import torch

log = logging.getLogger(__name__)


@functools.cache
def bf16_runs_natively(device_type: str) -> bool:
    if device_type == "cpu":
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    if device_type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    return False


def resolve_bf16(requested: bool, device_type: str) -> bool:
    """bf16_autocast as it will run on this device: off (with one warning) where bf16 is not native."""
    if requested and not bf16_runs_natively(device_type):
        _warn_once(device_type)
        return False
    return requested


@functools.cache
def _warn_once(device_type: str) -> None:
    log.warning("policy.bf16_autocast=true, but this %s has no native bf16 (oneDNN needs AVX512-BF16/AMX or "
                "AVX-NE-CONVERT): running fp32 instead (same method, numbers within bf16 tolerance).", device_type)


_FULL_PRECISION_DEPTH = [0]  # full_precision() regions open now (BF16Rounding leaves them fp32 too)


@contextlib.contextmanager
def full_precision(device_type: str):
    """fp32 inside bf16 autocast: autocast off here, and BF16Rounding (its emulation) pauses here too, so the
    emulated A/B measures the same code. Inputs must be cast to fp32 by the caller (autocast leaves bf16 as is)."""
    _FULL_PRECISION_DEPTH[0] += 1
    try:
        with torch.autocast(device_type, enabled=False):
            yield
    finally:
        _FULL_PRECISION_DEPTH[0] -= 1


# The matmul and conv ops that bf16 autocast runs in bf16 (their aten forms, as a dispatch mode sees them).
_BF16_OPS = {"aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm", "aten::convolution", "aten::_convolution",
             "aten::mkldnn_convolution", "mkldnn::_convolution_pointwise", "aten::linear", "aten::matmul"}


def _round_bf16(x):
    return x.to(torch.bfloat16).to(torch.float32) if isinstance(x, torch.Tensor) and x.dtype == torch.float32 else x


class BF16Rounding(torch.utils._python_dispatch.TorchDispatchMode):
    """bf16 autocast's rounding, in fp32, on a CPU without native bf16: every matmul / conv takes its fp32 operands
    rounded to bf16 (round-to-nearest-even) and rounds its result to bf16, as autocast's bf16 kernels do (fp32
    accumulation); elementwise ops stay fp32. Products of bf16 values are exact in fp32, so this equals a native bf16
    kernel up to the order of its fp32 sums. For A/B measurements of what bf16 rounding costs (benchmarks/), not
    for speed: it runs at fp32 speed plus one cast per operand.

    fp32_modules: modules whose forward calls stay fp32 inside the mode (e.g. the Q and reward heads, to measure
    where rounding costs); their backward is still rounded, so for acting A/Bs, not training ones."""

    def __init__(self, fp32_modules=()):
        super().__init__()
        self.fp32_modules, self._depth, self._hooks = tuple(fp32_modules), 0, []

    def __enter__(self):
        for m in self.fp32_modules:
            self._hooks += [m.register_forward_pre_hook(self._pause), m.register_forward_hook(self._resume)]
        return super().__enter__()

    def __exit__(self, *exc):
        for h in self._hooks:
            h.remove()
        self._hooks, self._depth = [], 0
        return super().__exit__(*exc)

    def _pause(self, *_):
        self._depth += 1

    def _resume(self, *_):
        self._depth -= 1

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func._schema.name not in _BF16_OPS or self._depth or _FULL_PRECISION_DEPTH[0]:
            return func(*args, **kwargs)
        args = tuple(_round_bf16(a) for a in args)
        kwargs = {k: _round_bf16(v) for k, v in kwargs.items()}
        return _round_bf16(func(*args, **kwargs))
