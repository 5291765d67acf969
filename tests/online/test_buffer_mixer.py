"""Sequence buffer windows and the balanced demo/online mixer."""

import numpy as np
import pytest
import torch

from lerobot_gcvrl.online.buffer import GOAL_KEY, SequenceBuffer
from lerobot_gcvrl.online.mixer import BalancedMixer, DemoShareSchedule
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

IMG = "observation.images.image"
SPEC = WindowSpec(observation=(-1, 0, 1, 2, 3), action=(0, 1, 2), reward=(0, 1, 2))


def make_buffer(capacity=100, lengths=(10, 7, 12), offset=0):
    buf = SequenceBuffer(capacity, [IMG], (3, 4, 4), state_dim=2, action_dim=3)
    for e, T in enumerate(lengths):
        t = np.arange(T)
        # Encode (episode, step) in every field so windows can be checked exactly.
        code = (offset + e) * 100 + t
        images = np.broadcast_to((code % 256).astype(np.uint8)[:, None, None, None], (T, 3, 4, 4)).copy()
        states = np.stack([code, code], 1).astype(np.float32)
        actions = np.stack([code] * 3, 1).astype(np.float32) / 1000
        goal = np.full((3, 4, 4), e, np.uint8)
        buf.add_episode({IMG: images}, states, actions, rewards=code.astype(np.float32), goal=goal,
                        sparse_rewards=-np.ones(T, np.float32), successes=t == T - 1)
    return buf


def test_windows_never_cross_episode_boundaries():
    buf = make_buffer()
    batch = buf.windows(np.arange(len(buf)), SPEC)
    ep = batch["episode_index"].numpy()
    codes = batch["observation.state"][..., 0].numpy()
    assert ((codes // 100) == ep[:, None]).all()  # every frame of a window is from the window's episode
    rewards = batch["next.reward"].numpy()
    assert ((rewards // 100) == ep[:, None]).all()


def test_padding_masks_follow_lerobot_conventions():
    buf = make_buffer(lengths=(10,))
    batch = buf.windows(np.array([0, 8, 9]), SPEC)
    pad = batch["observation.state_is_pad"].numpy()
    # Start of episode: offset -1 is padded (clamped to frame 0); end of episode: offsets past frame 9 are padded.
    assert pad[0].tolist() == [True, False, False, False, False]
    assert pad[1].tolist() == [False, False, False, True, True]
    assert batch["observation.state"][1, :, 0].tolist() == [7, 8, 9, 9, 9]
    assert batch["action_is_pad"][2].tolist() == [False, True, True]


def test_batch_format_matches_lerobot_training_batches():
    """LeRobot's window layout, but pixels stay as stored: uint8 frames (B, T, 3, h, w) and one uint8 goal per sample
    (no float32 copy of every frame, no goal repeated over the window); the policy scales them on its first pass."""
    buf = make_buffer()
    batch = buf.sample(6, SPEC, np.random.default_rng(0))
    assert batch[IMG].shape == (6, 5, 3, 4, 4) and batch[IMG].dtype == torch.uint8
    assert batch[GOAL_KEY].shape == (6, 3, 4, 4) and batch[GOAL_KEY].dtype == torch.uint8
    assert batch["observation.state"].shape == (6, 5, 2)
    assert batch["action"].shape == (6, 3, 3) and batch["next.reward"].shape == (6, 3)
    # The goal image is the window's own episode's goal.
    assert batch[GOAL_KEY][:, 0, 0, 0].long().tolist() == batch["episode_index"].tolist()


def test_ring_overwrites_oldest_frames_and_keeps_windows_valid():
    buf = make_buffer(capacity=20, lengths=(10, 7, 12))  # 29 frames into 20 slots
    assert len(buf) == 20 and buf.oldest_frame == 9
    batch = buf.windows(buf.live_frames(), SPEC)
    codes = batch["observation.state"][..., 0].numpy()
    ep = batch["episode_index"].numpy()
    assert ((codes // 100) == ep[:, None]).all()


def test_bad_episodes_are_rejected():
    buf = make_buffer(lengths=())
    with pytest.raises(ValueError, match="uint8"):
        buf.add_episode({IMG: np.zeros((2, 3, 4, 4), np.float32)}, np.zeros((2, 2)), np.zeros((2, 3)),
                        np.zeros(2), goal=np.zeros((3, 4, 4), np.uint8))
    with pytest.raises(ValueError, match="NaN"):
        buf.add_episode({IMG: np.zeros((2, 3, 4, 4), np.uint8)}, np.zeros((2, 2)), np.full((2, 3), np.nan),
                        np.zeros(2), goal=np.zeros((3, 4, 4), np.uint8))
    with pytest.raises(RuntimeError, match="empty"):
        buf.sample(2, SPEC, np.random.default_rng(0))


def test_save_load_round_trip(tmp_path):
    buf = make_buffer(capacity=20)
    buf.save(tmp_path / "buffer.npz")
    loaded = SequenceBuffer.load(tmp_path / "buffer.npz")
    assert len(loaded) == len(buf) and loaded.total_frames == buf.total_frames
    starts = buf.live_frames()
    a, b = buf.windows(starts, SPEC), loaded.windows(starts, SPEC)
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_load_grows_a_buffer_that_never_evicted(tmp_path):
    """A resumed run given more agent steps keeps every old frame and has room for the new ones."""
    buf = make_buffer(capacity=29, lengths=(10, 7, 12))  # exactly full, nothing evicted
    buf.save(tmp_path / "full.npz")
    grown = SequenceBuffer.load(tmp_path / "full.npz", capacity=60)
    assert grown.capacity == 60 and len(grown) == 29 and grown.oldest_frame == 0
    a, b = buf.windows(buf.live_frames(), SPEC), grown.windows(buf.live_frames(), SPEC)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    grown.add_episode({IMG: np.zeros((20, 3, 4, 4), np.uint8)}, np.zeros((20, 2)), np.zeros((20, 3)), np.zeros(20),
                      goal=np.zeros((3, 4, 4), np.uint8))
    assert len(grown) == 49 and grown.oldest_frame == 0  # nothing old was overwritten
    # a buffer that already evicted frames keeps its capacity (the evicted frames cannot come back)
    make_buffer(capacity=20).save(tmp_path / "ring.npz")
    assert SequenceBuffer.load(tmp_path / "ring.npz", capacity=60).capacity == 20


@pytest.mark.parametrize("kind,expected", [("none", [0, 0, 0]), ("fixed", [0.5, 0.5, 0.5]),
                                           ("linear", [0.75, 0.5, 0.25])])
def test_schedules(kind, expected):
    s = DemoShareSchedule(kind, start=0.75 if kind != "fixed" else 0.5, end=0.25, steps=100)
    assert [s(0), s(50), s(200)] == pytest.approx(expected)


def test_mixer_demo_share_follows_the_schedule_exactly():
    demo, online = make_buffer(offset=50), make_buffer()
    mixer = BalancedMixer(online, demo, DemoShareSchedule("linear", 0.75, 0.25, 1000), SPEC)
    for step in (0, 250, 500, 1000, 5000):
        mixer.set_step(step)
        batch = mixer.sample(64)
        n_demo = int(DemoShareSchedule("linear", 0.75, 0.25, 1000)(step) * 64)
        from_demo = (batch["observation.state"][:, 1, 0] // 100 >= 50).sum().item()
        assert from_demo == n_demo == batch["is_demo"].sum().item()


def test_mixer_without_demos_and_before_interaction():
    online_only = BalancedMixer(make_buffer(), None, DemoShareSchedule("none"), SPEC)
    assert online_only.sample(8)["is_demo"].sum() == 0
    with pytest.raises(ValueError, match="demo buffer"):
        BalancedMixer(make_buffer(), None, DemoShareSchedule("fixed", 0.5), SPEC)
    empty_online = SequenceBuffer(10, [IMG], (3, 4, 4), 2, 3)
    mixer = BalancedMixer(empty_online, make_buffer(), DemoShareSchedule("linear"), SPEC)
    assert mixer.sample(8)["is_demo"].all()  # phase 1 / seeding: demos only


def test_sampling_skips_the_last_frames_of_each_episode():
    buf = make_buffer(lengths=(10, 7, 12))
    batch = buf.sample(500, SPEC, np.random.default_rng(0), drop_n_last_frames=3)
    step_in_episode = batch["observation.state"][:, 1, 0].long() % 100
    lengths = torch.tensor([10, 7, 12])[batch["episode_index"]]
    assert (step_in_episode <= lengths - 4).all()
    assert (step_in_episode == 0).any()


# ------------------------------------------------------------------------------------- prioritized replay (MoDem PER)
def test_prioritized_sampling_follows_priorities_and_weights_correct_for_it():
    from lerobot_gcvrl.features import PER_WEIGHT_KEY
    from lerobot_gcvrl.online.buffer import Prioritized

    buf = make_buffer(lengths=(10, 7, 12))
    assert np.all(buf.priorities[:29] == 1.0)  # new frames enter at the highest priority so far (1 at first)
    hot = 100 + 2  # episode 1, step 2: absolute frame 10 + 2
    buf.update_priorities(np.arange(29), np.full(29, 0.01))
    buf.update_priorities(np.array([12]), np.array([100.0]))
    batch = buf.sample(2000, SPEC, np.random.default_rng(0), drop_n_last_frames=3, prioritized=Prioritized(1.0, 1.0))
    codes = batch["observation.state"][:, 1, 0].long()
    share = (codes == hot).float().mean().item()
    p_hot = 100 / (100 + 0.01 * (29 - 3 * 3 - 1))  # 19 other allowed starts at 0.01
    assert share == pytest.approx(p_hot, abs=0.02)
    step_in_episode = codes % 100
    lengths = torch.tensor([10, 7, 12])[batch["episode_index"]]
    assert (step_in_episode <= lengths - 4).all()  # never in the last frames, whatever their priority
    w = batch[PER_WEIGHT_KEY]
    assert w.dtype == torch.float32 and w.max().item() == pytest.approx(1.0)
    # beta = 1: weight ∝ 1 / P(i), so the hot window's is the smallest, 0.01/100 of the others'
    assert w[codes == hot].max().item() == pytest.approx(1e-4, rel=1e-3)
    # Uniform sampling is untouched: no weights, and priorities do not matter.
    assert PER_WEIGHT_KEY not in buf.sample(8, SPEC, np.random.default_rng(0))
    # New data enters at the current maximum (TD-MPC), not at the highest priority ever seen.
    def add4():
        buf.add_episode({IMG: np.zeros((4, 3, 4, 4), np.uint8)}, np.zeros((4, 2), np.float32),
                        np.zeros((4, 3), np.float32), np.zeros(4, np.float32), goal=np.zeros((3, 4, 4), np.uint8))

    add4()
    assert buf.priorities[29:33] == pytest.approx([100.0] * 4)
    buf.update_priorities(np.array([12, 29, 30, 31, 32]), np.array([3.0, 0.5, 0.5, 0.5, 0.5]))
    add4()
    assert buf.max_priority == pytest.approx(3.0) and buf.priorities[33:37] == pytest.approx([3.0] * 4)


def test_priorities_survive_save_load_and_skip_overwritten_frames(tmp_path):
    buf = make_buffer(capacity=20, lengths=(10, 7, 12))  # 29 frames in a ring of 20: frames 0-8 are gone
    buf.update_priorities(np.array([3, 15, 25]), np.array([5.0, 2.0, 0.5]))
    assert buf.priorities[15 % 20] == pytest.approx(2.0, abs=1e-5)
    assert buf.priorities[25 % 20] == pytest.approx(0.5, abs=1e-5)
    assert buf.priorities[3] == pytest.approx(1.0)  # frame 3 was overwritten by frame 23: its update is dropped
    buf.save(tmp_path / "b.npz")
    back = SequenceBuffer.load(tmp_path / "b.npz")
    np.testing.assert_array_equal(back.priorities, buf.priorities)
    assert back.max_priority == buf.max_priority == pytest.approx(2.0, abs=1e-5)  # frame 15: the live maximum
    with pytest.raises(ValueError, match="finite and >= 0"):
        buf.update_priorities(np.array([15]), np.array([np.nan]))


def test_mixer_sends_each_priority_back_to_its_own_buffer():
    from lerobot_gcvrl.online.buffer import Prioritized

    demo, online = make_buffer(offset=50), make_buffer()
    mixer = BalancedMixer(online, demo, DemoShareSchedule("fixed", 0.5), SPEC, prioritized=Prioritized())
    batch = mixer.sample(8)
    assert batch["per_weight"].shape == (8,)
    mixer.update_priorities(batch["index"].numpy(), batch["is_demo"].numpy(), np.arange(8, dtype=np.float64) + 10)
    frames = batch["index"].numpy()
    assert len(set(frames[:4])) == 4 and len(set(frames[4:])) == 4  # (seed 0: no window drawn twice)
    assert demo.priorities[frames[:4]] == pytest.approx(np.arange(4) + 10 + 1e-6)
    assert online.priorities[frames[4:]] == pytest.approx(np.arange(4, 8) + 10 + 1e-6)
