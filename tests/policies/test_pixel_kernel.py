"""The C++ pixel kernel of shifted_stacks: it builds here, and gives the PyTorch path's numbers bit for bit."""

from __future__ import annotations

import pytest
import torch

from lerobot_gcvrl.policies.gcvrl_tdmpc import pixel_kernel
from lerobot_gcvrl.policies.gcvrl_tdmpc.world_model import shifted_stacks


def _both_paths(monkeypatch, frames, fs, pad, **kw):
    outs = []
    for on in ("1", "0"):
        monkeypatch.setenv("LEROBOT_GCVRL_PIXEL_KERNEL", on)
        torch.manual_seed(3)  # the same shifts for both
        outs.append(shifted_stacks(frames, fs, pad, channels_last=True, **kw))
    return outs


def test_the_kernel_builds_on_this_machine():
    assert pixel_kernel.load() is not None, pixel_kernel._STATE.get("failed")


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
