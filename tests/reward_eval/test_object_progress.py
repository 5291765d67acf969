"""Object-progress videos (issue 11): the object goes monotonically to the episode's goal state, the hand takes
demo poses that say nothing about time, and the real env renders it; on the shipped demos of all three tasks."""

import mujoco
import numpy as np
import pytest

from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.envs.tasks import qpos_address
from lerobot_gcvrl.reward_eval.object_progress import demo_qpos, object_progress_episode, object_progress_qpos


OBJECT_JOINTS = {"door": ("door_hinge", "latch"), "hammer": ("nail_dir",), "pen": ("OBJRx", "OBJRy", "OBJRz")}


def _progress(env, q) -> float:
    """True task progress of qpos q (larger = closer to the goal), as the reward benchmark defines it."""
    env.data.qpos[:] = q
    mujoco.mj_forward(env.model, env.data)
    p = env.task_progress()
    return {"door": lambda: p["door_hinge"], "hammer": lambda: -p["nail_dist"],
            "pen": lambda: float(np.clip(p["pen_orien"], -1, 1))}[env.task]()


@pytest.fixture(scope="module", params=["door", "hammer", "pen"])
def task_env(request):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    task = request.param
    env = GoalImageAdroitEnv(task, image_size=32)
    ds = LeRobotDataset(f"lerobot_gcvrl/gcvrl_adroit_{task}", root=f"datasets/gcvrl_adroit_{task}")
    yield env, demo_qpos(ds, env)
    env.close()


def test_object_reaches_the_goal_monotonically_while_the_hand_takes_demo_poses(task_env):
    env, poses = task_env
    for seed in (0, 1, 2):
        qpos = object_progress_qpos(env, poses, seed, length=30, redraw=0.5)
        progress = np.array([_progress(env, q) for q in qpos])
        assert np.all(np.diff(progress) >= -1e-6), f"{env.task} seed {seed}: progress goes back"
        assert progress[-1] > progress[0] + 1e-3
        # the last frame's object is the goal state the env renders as its goal image
        env.reset(seed=seed)
        with env._goal_state():
            goal_progress = _progress(env, env.data.qpos.copy())
        assert progress[-1] == pytest.approx(goal_progress, abs=1e-4)
        # every frame's hand is one of the demo poses, and they change (redraw > 0) without following time
        obj = [qpos_address(env.model, j) for j in OBJECT_JOINTS[env.task]]
        hand = np.setdiff1d(np.arange(env.model.nq), obj)
        for q in qpos:
            assert np.min(np.abs(poses[:, hand] - q[hand]).max(1)) < 1e-12
        assert len({tuple(q[hand]) for q in qpos}) > 3


def test_episode_is_rendered_with_its_goal_image_and_leaves_the_env_as_it_was(task_env):
    env, poses = task_env
    env.reset(seed=7)
    before = env.get_sim_state()
    ep = object_progress_episode(env, poses, seed=4, length=12)
    assert ep.frames.shape == (12, 32, 32, 3) and ep.frames.dtype == np.uint8
    env.reset(seed=4)
    np.testing.assert_array_equal(ep.goal, env.goal_image)
    assert ep.success[-1] and list(ep.success) == sorted(ep.success)  # success, once reached, stays
    # same seed, same video
    np.testing.assert_array_equal(object_progress_episode(env, poses, seed=4, length=12).frames, ep.frames)


def test_bad_input_is_refused():
    env = GoalImageAdroitEnv("hammer", image_size=16)
    try:
        with pytest.raises(ValueError, match="poses must be"):
            object_progress_qpos(env, np.zeros((4, 30)), seed=0)
        with pytest.raises(ValueError, match="redraw"):
            object_progress_qpos(env, np.zeros((4, env.model.nq)), seed=0, redraw=2.0)
    finally:
        env.close()


def test_train_vip_cli_makes_object_progress_videos():
    from lerobot_gcvrl.scripts.train_vip import build_parser, training_videos

    args = build_parser().parse_args([
        "--dataset", "datasets/gcvrl_adroit_pen", "--repo-id", "lerobot_gcvrl/gcvrl_adroit_pen", "--task", "pen",
        "--train-episodes", "0", "--object-progress", "2", "--episode-length", "6", "--env-image-size", "16",
        "--append-goal", "1", "--output-dir", "unused"])
    videos, sources, n_dataset = training_videos(args)
    assert n_dataset == 1 and len(videos) == 3
    assert [v.shape for v in videos[1:]] == [(7, 16, 16, 3)] * 2 and sources[1].startswith("object-progress-pen")
    wrong = build_parser().parse_args([
        "--dataset", "datasets/gcvrl_adroit_pen", "--repo-id", "lerobot_gcvrl/gcvrl_adroit_pen", "--task", "hammer",
        "--train-episodes", "0", "--object-progress", "1", "--output-dir", "unused"])
    with pytest.raises(SystemExit, match="another task"):
        training_videos(wrong)
