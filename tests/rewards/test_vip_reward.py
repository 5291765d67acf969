import numpy as np
import pytest
import torch

from lerobot_gcvrl.rewards.vip_model import VIPEncoder, VIPEncoderConfig
from lerobot_gcvrl.rewards.vip_reward import VIPReward, relabel_dataset, rewards_from_values, vip_value


def test_value_is_negative_l2_distance():
    emb = torch.tensor([[0.0, 0.0], [3.0, 4.0], [1.0, 0.0]])
    goal = torch.tensor([0.0, 0.0])
    torch.testing.assert_close(vip_value(emb, goal), torch.tensor([0.0, -5.0, -1.0]))
    with pytest.raises(ValueError, match="dim"):
        vip_value(emb, torch.zeros(3))


def test_reward_modes_and_scale():
    values = np.array([-5.0, -3.0, -4.0, -1.0])
    np.testing.assert_allclose(rewards_from_values(values, "value"), [-3.0, -4.0, -1.0])
    delta = rewards_from_values(values, "delta", scale=2.0)
    np.testing.assert_allclose(delta, [4.0, -2.0, 6.0])
    assert delta.sum() == pytest.approx(2.0 * (values[-1] - values[0]))  # telescopes: V(s_T) - V(s_0)
    with pytest.raises(ValueError, match="mode"):
        rewards_from_values(values, "potential")
    with pytest.raises(ValueError, match="at least 2"):
        rewards_from_values(values[:1], "delta")


class MeanColourEncoder(VIPEncoder):
    """phi(s) = mean RGB of the frame in [0, 1]: rewards are then known in closed form."""

    def __init__(self):
        super().__init__(VIPEncoderConfig(size=18, hidden_dim=3, input_size=16, resize_ratio=1.0))
        self.forward_calls = []

    def forward(self, x):
        self.forward_calls.append(len(x))
        mean = torch.tensor((0.485, 0.456, 0.406)).view(1, 3, 1, 1)
        std = torch.tensor((0.229, 0.224, 0.225)).view(1, 3, 1, 1)
        return (x * std + mean).mean(dim=(2, 3))


def _grey(levels):
    return np.stack([np.full((16, 16, 3), v, np.uint8) for v in levels])


def test_episode_rewards_goal_cache_and_batching():
    enc = MeanColourEncoder()
    reward = VIPReward(enc, mode="delta", scale=1.0, batch_size=4)
    frames, goal = _grey([0, 51, 102, 153, 204, 255]), np.full((16, 16, 3), 255, np.uint8)
    values = reward.values(frames, goal)
    np.testing.assert_allclose(values, -np.sqrt(3) * (1 - np.array([0, 51, 102, 153, 204, 255]) / 255), atol=1e-5)
    r = reward.episode_rewards(frames, goal)
    assert r.shape == (5,) and r.dtype == np.float32
    np.testing.assert_allclose(r, np.sqrt(3) * 0.2, atol=1e-5)
    enc.forward_calls.clear()
    reward.episode_rewards(frames, goal.copy())  # same goal content, new array: no new goal embedding
    assert reward.goal_embeddings_computed == 1
    assert enc.forward_calls == [4, 2]  # frames in batches, no per-frame calls
    value_reward = VIPReward(enc, mode="value", scale=0.5)
    np.testing.assert_allclose(value_reward.episode_rewards(frames, goal), 0.5 * values[1:], atol=1e-6)


def test_goal_and_frame_errors():
    reward = VIPReward(MeanColourEncoder())
    with pytest.raises(ValueError, match="one image"):
        reward.values(_grey([0, 1]), _grey([0]))
    with pytest.raises(TypeError, match="uint8"):
        reward.values(_grey([0, 1]).astype(np.float32), np.zeros((16, 16, 3), np.uint8))
    with pytest.raises(ValueError, match="mode"):
        VIPReward(MeanColourEncoder(), mode="sparse")


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """A 2-episode LeRobotDataset with video image and goal cameras, as the demo recorder writes them."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("ds") / "tiny"
    features = {
        "observation.images.image": {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]},
        "observation.images.goal": {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create("local/tiny", fps=10, features=features, root=root, use_videos=True)
    levels = {0: [20, 60, 100, 140, 180], 1: [200, 150, 100, 50]}
    for ep, lv in levels.items():
        for k, v in enumerate(lv):
            ds.add_frame({
                "observation.images.image": np.full((64, 64, 3), v, np.uint8),
                "observation.images.goal": np.full((64, 64, 3), 240 if ep == 0 else 10, np.uint8),
                "observation.state": np.zeros(2, np.float32), "action": np.zeros(2, np.float32),
                "next.success": np.array([k == len(lv) - 1]), "task": "test",
            })
        ds.save_episode()
    ds.finalize()
    return LeRobotDataset("local/tiny", root=root), levels


def test_relabel_dataset_every_transition(tiny_dataset):
    ds, levels = tiny_dataset
    reward = VIPReward(MeanColourEncoder(), mode="delta")
    res = relabel_dataset(ds, reward, goal="dataset")
    assert len(res.rewards) == ds.meta.total_frames == 9
    assert res.index.tolist() == list(range(9)) and res.episode_index.tolist() == [0] * 5 + [1] * 4
    # Episode 0 brightens towards its bright goal: positive rewards; episode 1 darkens towards its dark goal.
    assert np.all(res.rewards[:4] > 0) and np.all(res.rewards[5:8] > 0)
    assert res.rewards[4] == 0.0 and res.rewards[8] == 0.0  # last row: s_{t+1} := s_t
    # Video compression moves grey levels by a few units only.
    np.testing.assert_allclose(res.values[:5], -np.sqrt(3) * (240 - np.array(levels[0])) / 255, atol=0.05)
    value_mode = relabel_dataset(ds, VIPReward(MeanColourEncoder(), mode="value"), goal="last_frame")
    np.testing.assert_allclose(value_mode.rewards[:4], value_mode.values[1:5], atol=1e-6)
    assert value_mode.values[4] == pytest.approx(0.0, abs=1e-6)
    fixed = relabel_dataset(ds, reward, goal=np.full((64, 64, 3), 255, np.uint8), episodes=[1])
    assert len(fixed.rewards) == 4 and np.all(fixed.rewards[:3] < 0)  # darkening away from a white goal
    assert set(res.as_dict()) == set(range(9))
    with pytest.raises(ValueError, match="goal must be"):
        relabel_dataset(ds, reward, goal="first_frame")
