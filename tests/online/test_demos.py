"""demos/loading.py: the demos as the learner sees them (re-rendered from stored sim states through its camera)."""

import numpy as np
import pytest

from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.demos.loading import load_demo_episodes
from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE


def test_a_picked_episode_is_the_same_as_in_the_full_load_and_unknown_ones_are_refused(tiny_door_dataset):
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset("local/tiny_door", root=tiny_door_dataset)
    env = GoalImageAdroitEnv(task="door", image_size=IMAGE_SIZE, episode_length=EPISODE_LENGTH)
    every = load_demo_episodes(dataset, env)
    (second,) = load_demo_episodes(dataset, env, episodes=[1])
    assert len(every) == 2
    np.testing.assert_array_equal(second.frames, every[1].frames)
    np.testing.assert_array_equal(second.actions, every[1].actions)
    assert not np.array_equal(every[0].frames, every[1].frames)
    with pytest.raises(ValueError, match=r"has no episode\(s\) \[7\]"):
        load_demo_episodes(dataset, env, episodes=[1, 7])
    env.close()
