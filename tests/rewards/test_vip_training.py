import json

import numpy as np
import pytest
import torch

from lerobot_gcvrl.reward_eval.reward_quality import value_order_rho
from lerobot_gcvrl.rewards.vip_model import load_vip_encoder
from lerobot_gcvrl.rewards.vip_reward import VIPReward
from lerobot_gcvrl.rewards.vip_training import (
    VIPTrainingConfig,
    WeightAverage,
    random_resized_crop_same,
    sample_vip_indices,
    save_training_run,
    train_vip,
    vip_loss,
)


def _reference_loss(emb, gamma, perms, l1w, l2w):
    """Eq. 3 as VIP's trainer computes it, written out term by term for a check."""
    e0, eg, es0, es1 = emb[:, 0], emb[:, 1], emb[:, 2], emb[:, 3]
    sim = lambda a, b: -np.linalg.norm(a - b, axis=-1)  # noqa: E731
    loss = (1 - gamma) * np.mean(-sim(e0, eg)) + np.log(1e-8 + np.mean(np.exp(-(-1 + gamma * sim(es1, eg) - sim(es0, eg)))))
    if perms:
        v = np.concatenate([sim(es0[p], eg) for p in perms])
        vn = np.concatenate([sim(es1[p], eg) for p in perms])
        loss += np.log(1e-8 + np.mean(np.exp(-(-1 + gamma * vn - v))))
    flat = emb.reshape(-1, emb.shape[-1])
    return loss + l1w * np.abs(flat).sum(-1).mean() + l2w * np.linalg.norm(flat, axis=-1).mean()


@pytest.mark.parametrize("num_negatives", [0, 3])
def test_vip_loss_matches_the_official_formula(num_negatives):
    emb = torch.randn(6, 4, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    gen = torch.Generator().manual_seed(7)
    loss, metrics = vip_loss(emb, 0.98, num_negatives, 0.001, 0.001, generator=gen)
    gen = torch.Generator().manual_seed(7)
    perms = [torch.randperm(6, generator=gen).numpy() for _ in range(num_negatives)]
    assert loss.item() == pytest.approx(_reference_loss(emb.numpy(), 0.98, perms, 0.001, 0.001), rel=1e-9)
    assert set(metrics) >= {"loss", "vip_loss", "start_term", "td_term", "negatives_term", "l1", "l2"}
    with pytest.raises(ValueError, match="start, goal, s0, s1"):
        vip_loss(emb[:, :3])


def test_vip_loss_gradient_pulls_start_towards_goal():
    """The gradient Eq. 3 must have, per embedding: the start term pulls e_0 straight towards its goal with weight
    (1 - gamma) / B; the TD term pulls s_1 towards the goal and pushes s_0 away, each by its softmax weight w_i of
    exp(-(r + gamma V(s_1) - V(s_0))). A descent step lowers the loss."""
    gamma, b = 0.98, 8
    emb = torch.randn(b, 4, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0), requires_grad=True)
    loss, _ = vip_loss(emb, gamma, num_negatives=0, l1weight=0, l2weight=0)
    loss.backward()
    e0, eg, s0, s1 = emb.detach().unbind(1)

    def unit(x):  # d ||x - g|| / dx
        return (x - eg) / torch.linalg.vector_norm(x - eg, dim=-1, keepdim=True)

    v0, v1 = -torch.linalg.vector_norm(s0 - eg, dim=-1), -torch.linalg.vector_norm(s1 - eg, dim=-1)
    x = torch.exp(-(-1.0 + gamma * v1 - v0))
    w = (x / (b * (1e-8 + x.mean())))[:, None]
    torch.testing.assert_close(emb.grad[:, 0], (1 - gamma) / b * unit(e0))
    torch.testing.assert_close(emb.grad[:, 2], -w * unit(s0))
    torch.testing.assert_close(emb.grad[:, 3], gamma * w * unit(s1))
    stepped, _ = vip_loss(emb.detach() - 0.05 * emb.grad, gamma, num_negatives=0, l1weight=0, l2weight=0)
    assert stepped < loss


def test_sampling_follows_the_official_buffer():
    rng = np.random.default_rng(0)
    idx = sample_vip_indices([5, 40, 3], 4000, rng)
    video, start, goal, s0, s1 = idx.T
    n = np.array([5, 40, 3])[video]
    assert set(np.unique(video)) == {0, 1, 2}
    assert np.all(start >= 0) and np.all(start <= n - 3)
    assert np.all(goal > start) and np.all(goal <= n - 1)
    assert np.all(s0 >= start) and np.all(s0 < goal)
    assert np.all(s1 == np.minimum(s0 + 1, goal))
    with pytest.raises(ValueError, match=">= 3 frames"):
        sample_vip_indices([2, 10], 4, rng)


def test_weighted_sampling_gives_each_video_its_share():
    from lerobot_gcvrl.errors import VideoSourceError
    from lerobot_gcvrl.reward_eval.videos import video_weights

    w = video_weights(5, 2, 0.5)  # 2 demos share half the samples, 3 env-made episodes the other half
    assert w == pytest.approx([0.25, 0.25, 1 / 6, 1 / 6, 1 / 6])
    video = sample_vip_indices([10] * 5, 20000, np.random.default_rng(0), w)[:, 0]
    assert np.mean(video < 2) == pytest.approx(0.5, abs=0.02)
    assert np.bincount(video, minlength=5) / 20000 == pytest.approx(w, abs=0.02)
    with pytest.raises(ValueError, match="video_weights"):
        sample_vip_indices([10, 10], 4, np.random.default_rng(0), [1.0, -1.0])
    with pytest.raises(VideoSourceError, match="demo-share"):
        video_weights(5, 2, 1.0)
    assert video_weights(5, 2, None) is None


def test_random_resized_crop_is_shared_by_a_samples_frames():
    frame = torch.rand(1, 1, 3, 16, 16).expand(2, 4, 3, 16, 16).contiguous()
    out = random_resized_crop_same(frame, (0.2, 0.5), np.random.default_rng(0))
    assert out.shape == frame.shape
    for k in range(1, 4):
        torch.testing.assert_close(out[:, k], out[:, 0])
    assert not torch.allclose(out, frame)


def _mean_rho(encoder, videos):
    reward = VIPReward(encoder, batch_size=64)
    return float(np.mean([value_order_rho(reward.values(v, v[-1])) for v in videos]))


# ResNet-18 for 60 steps is a long run (`make test-all`); the small convnet's 150 steps stay in `make test`.
@pytest.mark.parametrize("backbone", [pytest.param("resnet", marks=pytest.mark.slow), "conv"])
def test_training_on_tiny_videos_lowers_loss_and_raises_rho(square_videos, tmp_path, backbone, saved_figures):
    train, held_out = square_videos[:6], square_videos[6:]
    steps = 60 if backbone == "resnet" else 150  # the small convnet takes more, ~15x cheaper, steps
    config = VIPTrainingConfig(
        size=18, backbone=backbone, hidden_dim=32, image_size=32, steps=steps, batch_size=8, lr=1e-3, crop_scale=None, log_every=10,
        eval_every=steps, num_threads=1, ema_decay=None,  # the objective itself, as the official trainer (no average)
    )
    result = train_vip(train, config, eval_fn=lambda enc: {"rho": _mean_rho(enc, held_out)}, progress=False)
    loss = result.history["loss"]
    assert len(loss) == steps // 10 and loss[-1] < loss[0]
    rho0, rho1 = result.evals[0]["rho"], result.evals[-1]["rho"]
    print("rho", rho0, rho1, "loss", loss)
    assert rho1 > rho0 and rho1 > 0.8, (rho0, rho1)
    folder = save_training_run(result, config, tmp_path / "run")
    assert (folder / "loss_curve.png").is_file()
    loss_ax, terms_ax = saved_figures["loss_curve.png"]["axes"]  # the logged history, every term against its step
    assert (loss_ax["title"], loss_ax["xlabel"], terms_ax["xlabel"]) == ("VIP training loss", "step", "step")
    h = result.history
    drawn = {ln["label"]: ln for ax in (loss_ax, terms_ax) for ln in ax["lines"]}
    for label, key in [("total", "loss"), ("VIP (Eq. 3)", "vip_loss"), ("(1-γ)·E[-V(s0;g)]", "start_term"),
                       ("log E exp(TD)", "td_term"), ("negatives", "negatives_term")]:
        assert drawn[label]["x"] == h["step"] and drawn[label]["y"] == pytest.approx(h[key]), label
    assert loss_ax["legend"] == ["total", "VIP (Eq. 3)"] and len(terms_ax["legend"]) == 3
    assert json.loads((folder / "history.json").read_text())["history"]["step"][-1] == steps
    loaded = load_vip_encoder(folder)
    assert loaded.config.extra["training"]["steps"] == steps and loaded.config.backbone == backbone
    frames = held_out[0]
    torch.testing.assert_close(loaded.embed(frames), result.encoder.embed(frames))


def test_config_validation():
    with pytest.raises(ValueError, match="gamma"):
        VIPTrainingConfig(gamma=1.0)
    with pytest.raises(ValueError, match="crop_scale"):
        VIPTrainingConfig(crop_scale=(0.0, 1.0))
    with pytest.raises(ValueError, match="batch_size"):
        VIPTrainingConfig(batch_size=1)
    with pytest.raises(ValueError, match="ema_decay"):
        VIPTrainingConfig(ema_decay=1.0)


def test_weight_average_is_a_polyak_average_of_params_and_batchnorm_stats():
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
    avg = WeightAverage(net, decay=0.75)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    with torch.no_grad():
        net[0].weight.add_(1.0)
    net(torch.randn(8, 3))  # train-mode forward moves the BN running stats and num_batches_tracked
    avg.update(net)
    after = net.state_dict()
    for k, v in avg.module.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(v, 0.75 * before[k] + 0.25 * after[k])
        else:
            assert torch.equal(v, after[k])  # counters are copied, not averaged
    assert not any(p.requires_grad for p in avg.module.parameters())


def test_training_returns_the_average_when_ema_is_on(square_videos):
    config = VIPTrainingConfig(size=18, hidden_dim=16, image_size=32, steps=3, batch_size=4, crop_scale=None,
                               num_threads=1, ema_decay=0.5)
    live = VIPTrainingConfig(**{**config.__dict__, "ema_decay": None})
    avg_res, live_res = train_vip(square_videos[:2], config, progress=False), train_vip(square_videos[:2], live,
                                                                                      progress=False)
    # Same seed, same data, same steps: the live iterates agree, so the returned weights differ only by averaging.
    w_avg = avg_res.encoder.state_dict()["convnet.fc.weight"]
    w_live = live_res.encoder.state_dict()["convnet.fc.weight"]
    assert not torch.allclose(w_avg, w_live)
    assert not avg_res.encoder.training
