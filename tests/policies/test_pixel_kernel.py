"""The C++ pixel kernel of shifted_stacks: it builds here, and gives the PyTorch path's numbers bit for bit (called
directly, and through shifted_stacks)."""

from __future__ import annotations

import pytest
import torch

from lerobot_gcvrl.policies.gcvrl_tdmpc import pixel_kernel
from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import shifted_stacks


def _spy_on_the_kernel(monkeypatch) -> list:
    """The built module, wrapped so that each call's arguments and output are recorded (a list returned)."""
    module = pixel_kernel.load()
    assert module is not None, pixel_kernel._STATE.get("failed")
    calls, real = [], module.shifted_stacks_uint8

    def spy(*args):
        calls.append((args, real(*args)))
        return calls[-1][1]

    monkeypatch.setattr(module, "shifted_stacks_uint8", spy)
    return calls


def _both_paths(monkeypatch, frames, fs, pad, **kw):
    calls, outs = _spy_on_the_kernel(monkeypatch), []
    for on in ("1", "0"):
        monkeypatch.setenv("LEROBOT_GCVRL_PIXEL_KERNEL", on)
        torch.manual_seed(3)  # the same shifts for both
        outs.append(shifted_stacks(frames, fs, pad, channels_last=True, **kw))
        assert len(calls) == 1, on  # the first went through the C++ kernel, the second did not
    return outs


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_the_kernel_builds_on_this_machine_and_computes_the_pytorch_paths_stacks(monkeypatch, dtype):
    """The compiled module itself, called directly, against the PyTorch path (the kernel switched off) on the same
    window, goal and shifts: bit for bit, as (N, h, w, K) NHWC crops in the step-major order shifted_stacks uses."""
    calls = _spy_on_the_kernel(monkeypatch)
    gen = torch.Generator().manual_seed(1)
    b, t, fs, pad, h, w = 3, 5, 2, 2, 7, 9  # h != w: rows and columns cannot be swapped unseen
    frames = torch.randint(0, 256, (b, t, 3, h, w), generator=gen, dtype=torch.uint8)
    goal = torch.randint(0, 256, (b, 1, 3, h, w), generator=gen, dtype=torch.uint8)
    torch.manual_seed(5)
    shifted_stacks(frames, fs, pad, goal=goal, dtype=dtype, channels_last=True)  # records the kernel's inputs
    ((args, _),) = calls
    monkeypatch.setenv("LEROBOT_GCVRL_PIXEL_KERNEL", "0")
    assert pixel_kernel.load() is None
    torch.manual_seed(5)  # the same shifts
    reference = shifted_stacks(frames, fs, pad, goal=goal, dtype=dtype, channels_last=True)  # (B, n, K, h, w)
    assert len(calls) == 1  # the reference did not go through the kernel
    n, k = t - fs + 1, 3 * fs + 3
    sample, step, goal_frame, top, left = args[2:7]
    assert torch.equal(sample, torch.arange(b).repeat(n)) and torch.equal(step, torch.arange(n).repeat_interleave(b))
    assert torch.equal(goal_frame, torch.zeros(n * b, dtype=torch.long))  # one goal per sample
    assert args[7:] == (fs, pad, dtype == torch.bfloat16)
    assert top.min() >= 0 and top.max() <= 2 * pad and left.min() >= 0 and left.max() <= 2 * pad
    monkeypatch.undo()  # the real module function again, the kernel switched back on
    kernel_out = pixel_kernel.load().shifted_stacks_uint8(*args)  # the compiled function on the same inputs
    assert kernel_out.shape == (n * b, h, w, k) and kernel_out.dtype == dtype
    expected = reference.transpose(0, 1).reshape(n * b, k, h, w).permute(0, 2, 3, 1)  # step-major, NHWC
    assert torch.equal(kernel_out, expected)
    assert not torch.equal(kernel_out[0], kernel_out[1])  # (not a constant: the crops differ)


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float32])
@pytest.mark.parametrize("goal_kind", ["none", "one per sample", "one per frame"])
@pytest.mark.parametrize("fs,pad,n_stacks", [(2, 3, None), (1, 0, None), (3, 2, 1), (2, 5, 2)])
def test_kernel_matches_the_pytorch_path(monkeypatch, dtype, goal_kind, fs, pad, n_stacks):
    gen = torch.Generator().manual_seed(0)
    b, t, size = 5, 6, 17
    frames = torch.randint(0, 256, (b, t + 1, 3, size, size), generator=gen, dtype=torch.uint8)[:, 1:]  # a view
    goal = {"none": None, "one per sample": torch.randint(0, 256, (b, 1, 3, size, size), generator=gen,
                                                          dtype=torch.uint8),
            "one per frame": torch.randint(0, 256, (b, t, 3, size, size), generator=gen, dtype=torch.uint8)}[goal_kind]
    fast, ref = _both_paths(monkeypatch, frames, fs, pad, goal=goal, n_stacks=n_stacks, dtype=dtype)
    assert fast.shape == ref.shape and fast.dtype == ref.dtype == dtype
    assert torch.equal(fast, ref)
    assert fast.stride() == ref.stride()  # same NHWC layout, so the encoder sees the same tensor
    # and it is the float32 path's numbers: the window scaled to [0, 1] first
    torch.manual_seed(3)
    as_float = shifted_stacks(frames.float() / 255, fs, pad, goal=None if goal is None else goal.float() / 255,
                              n_stacks=n_stacks, dtype=dtype, channels_last=True)
    assert torch.equal(fast, as_float)


def test_kernel_rejects_bad_inputs():
    mod = pixel_kernel.load()
    idx = torch.zeros(2, dtype=torch.long)
    with pytest.raises(RuntimeError, match="contiguous uint8"):
        mod.shifted_stacks_uint8(torch.zeros(1, 2, 3, 4, 4), torch.empty(0, dtype=torch.uint8), idx, idx, idx, idx,
                                 idx, 1, 0, True)
    with pytest.raises(RuntimeError, match="int64"):
        mod.shifted_stacks_uint8(torch.zeros(1, 2, 3, 4, 4, dtype=torch.uint8), torch.empty(0, dtype=torch.uint8),
                                 idx.int(), idx, idx, idx, idx, 1, 0, True)


def test_a_stale_build_lock_is_cleared_and_a_fresh_one_kept(tmp_path, monkeypatch):
    """torch's build lock is waited on forever: one left by a process killed mid-build must not hang later runs."""
    import os
    import time

    import torch.utils.cpp_extension as cpp

    monkeypatch.setattr(cpp, "_get_build_directory", lambda name, verbose: str(tmp_path))
    lock = tmp_path / "lock"
    lock.write_text("")
    pixel_kernel._clear_stale_lock("x")
    assert lock.exists()  # a build may be running right now
    old = time.time() - 3600
    os.utime(lock, (old, old))
    pixel_kernel._clear_stale_lock("x")
    assert not lock.exists()
