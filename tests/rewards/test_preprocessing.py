import numpy as np
import pytest
import torch

from lerobot_gcvrl.rewards.preprocessing import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    as_uint8_nchw,
    preprocess,
    resize_center_crop,
    resize_uint8,
)


def _frames(n=2, h=224, w=224, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, h, w, 3)).astype(np.uint8)


def test_224_is_scaled_and_normalised_only():
    frames = _frames()
    x = preprocess(frames, 224, "NHWC")
    expected = (torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255 - torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)) / torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    assert x.dtype == torch.float32 and x.shape == (2, 3, 224, 224)
    torch.testing.assert_close(x, expected)


def test_nhwc_and_nchw_agree_and_numpy_torch_agree():
    frames = _frames(h=84, w=84)
    a = preprocess(frames, 224, "NHWC")
    b = preprocess(torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous(), 224, "NCHW")
    c = preprocess(torch.from_numpy(frames), 224, "NHWC")
    assert a.shape == (2, 3, 224, 224)
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(a, c)


def test_other_sizes_resize_256_then_center_crop_224():
    x = torch.zeros(1, 3, 100, 200)
    x[..., :, 100:] = 1.0  # right half bright
    y = resize_center_crop(x, 224)
    assert y.shape == (1, 3, 224, 224)
    # Shorter side to 256 -> (256, 512); the centre crop keeps columns 144..368, the boundary sits at column 112.
    assert y[0, 0, 100, 100].item() < 0.05 and y[0, 0, 100, 130].item() > 0.95
    # ratio 1: plain resize of a square frame.
    sq = torch.rand(1, 3, 64, 64)
    assert resize_center_crop(sq, 32, ratio=1.0).shape == (1, 3, 32, 32)


def test_dark_frames_are_still_divided_by_255():
    frames = np.ones((1, 224, 224, 3), np.uint8)  # max 1: VIP's "max > 2" guess would skip the /255
    x = preprocess(frames, 224, "NHWC")
    expected = (1 / 255 - IMAGENET_MEAN[0]) / IMAGENET_STD[0]
    assert abs(x[0, 0, 0, 0].item() - expected) < 1e-5


@pytest.mark.parametrize(
    "frames, layout, error, match",
    [
        (np.zeros((2, 8, 8, 3), np.float32), "NHWC", TypeError, "uint8"),
        (torch.zeros(2, 3, 8, 8), "NCHW", TypeError, "return_uint8"),
        (np.zeros((8, 8, 3), np.uint8), "NHWC", ValueError, r"frame\[None\]"),
        (np.zeros((2, 3, 8, 8), np.uint8), "NHWC", ValueError, "3 \\(RGB\\) channels"),
        (np.zeros((2, 8, 8, 3), np.uint8), "NCHW", ValueError, "3 \\(RGB\\) channels"),
        (np.zeros((0, 8, 8, 3), np.uint8), "NHWC", ValueError, "empty"),
        (np.zeros((2, 8, 8, 3), np.uint8), "HWC", ValueError, "layout"),
        ([[1, 2, 3]], "NHWC", TypeError, "numpy array or torch tensor"),
    ],
)
def test_bad_inputs_are_clear_errors(frames, layout, error, match):
    with pytest.raises(error, match=match):
        as_uint8_nchw(frames, layout)


def test_resize_uint8_keeps_dtype_and_passes_through_right_size():
    frames = _frames(n=3, h=64, w=64)
    same = resize_uint8(frames, 64)
    assert same.dtype == torch.uint8 and same.shape == (3, 3, 64, 64)
    assert torch.equal(same, torch.from_numpy(frames).permute(0, 3, 1, 2))
    small = resize_uint8(frames, 32, resize_ratio=1.0)
    assert small.dtype == torch.uint8 and small.shape == (3, 3, 32, 32)
