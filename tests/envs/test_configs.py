"""The LeRobot env type `gcvrl_adroit` and plugin discovery through LeRobot's own machinery."""

import importlib.metadata
import subprocess
import sys

import numpy as np
import pytest

import lerobot_gcvrl  # noqa: F401
from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig


def test_installed_distribution_name_is_discoverable():
    # LeRobot imports distributions whose METADATA Name starts with `lerobot_policy_` and imports that name.
    name = importlib.metadata.distribution("lerobot_policy_gcvrl").metadata["Name"]
    assert name == "lerobot_policy_gcvrl"


def test_register_third_party_plugins_finds_our_types():
    code = (
        "import sys\n"
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "assert 'lerobot_gcvrl' not in sys.modules\n"
        "register_third_party_plugins()\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "print(sorted(EnvConfig.get_known_choices()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "gcvrl_adroit" in out.stdout


@pytest.mark.parametrize("task,action_dim,state_dim", [("door", 28, 30), ("hammer", 26, 36), ("pen", 24, 24)])
def test_features_follow_the_task(task, action_dim, state_dim):
    cfg = GCVRLAdroitEnvConfig(task=task, image_size=64)
    assert cfg.features["action"].shape == (action_dim,)
    assert cfg.features["agent_pos"].shape == (state_dim,)
    assert cfg.features["pixels/image"].shape == (64, 64, 3)
    assert cfg.gym_kwargs["max_episode_steps"] == cfg.episode_length == {"door": 100, "hammer": 125, "pen": 50}[task]


def test_unknown_task_or_option_lists_the_choices():
    with pytest.raises(ValueError, match="door.*hammer.*pen"):
        GCVRLAdroitEnvConfig(task="relocate")
    with pytest.raises(ValueError, match="view_1"):
        GCVRLAdroitEnvConfig(task="door", camera="top")
    with pytest.raises(ValueError, match="modem"):
        GCVRLAdroitEnvConfig(task="door", success_threshold="easy")


def test_lerobot_make_env_and_preprocess_observation_match_the_features():
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import env_to_policy_features, preprocess_observation

    cfg = GCVRLAdroitEnvConfig(task="door", image_size=32, episode_length=3)
    envs = make_env(cfg, n_envs=2, use_async_envs=False)
    vec = envs["gcvrl_adroit"][0]
    try:
        assert vec.call("_max_episode_steps")[0] == 3  # lerobot-eval reads the rollout length here
        obs, _ = vec.reset(seed=[0, 1])
        batch = preprocess_observation(obs)
        policy_features = env_to_policy_features(cfg)
        obs_keys = {k for k in policy_features if k.startswith("observation.")}
        assert obs_keys == set(batch)
        for key in obs_keys:
            assert tuple(batch[key].shape[1:]) == policy_features[key].shape, key
        assert batch["observation.images.image"].dtype.is_floating_point
        assert float(batch["observation.images.image"].max()) <= 1.0
        assert vec.call("task_description")[0]
        done = np.zeros(2, bool)
        for _ in range(3):
            obs, reward, terminated, truncated, info = vec.step(np.zeros((2, 28), np.float32))
            done |= truncated
        assert done.all()
    finally:
        vec.close()


def test_one_task_table_without_mujoco():
    """The task table (task_table.py) is the one definition of the tasks' gym ids, lengths, sizes and success
    thresholds: the env config, the input checks and the sweep read it without importing MuJoCo, and the simulator
    side (envs.tasks) has exactly its tasks."""
    import subprocess
    import sys

    code = ("import sys, lerobot_gcvrl.envs.configs, lerobot_gcvrl.validation, lerobot_gcvrl.sweep.grid; "
            "assert 'mujoco' not in sys.modules, 'mujoco imported'")
    subprocess.run([sys.executable, "-c", code], check=True)

    from lerobot_gcvrl.envs.configs import SUCCESS_THRESHOLD_NAMES
    from lerobot_gcvrl.task_table import SUCCESS_THRESHOLDS, TASK_TABLE
    from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS as SIM_THRESHOLDS
    from lerobot_gcvrl.envs.tasks import TASKS
    from lerobot_gcvrl.sweep.grid import TASKS as SWEEP_TASKS

    assert SUCCESS_THRESHOLD_NAMES == tuple(SUCCESS_THRESHOLDS) and SIM_THRESHOLDS is SUCCESS_THRESHOLDS
    assert tuple(TASKS) == tuple(TASK_TABLE) == SWEEP_TASKS == ("door", "hammer", "pen")
    for name, spec in TASKS.items():
        assert spec.info is TASK_TABLE[name] and spec.episode_length == TASK_TABLE[name].episode_length


def test_the_config_accepts_exactly_the_cameras_the_renderer_draws():
    # One list (task_table.CAMERAS) serves the MuJoCo-free config checks; the renderer must draw each of them.
    from lerobot_gcvrl.envs import camera
    from lerobot_gcvrl.task_table import CAMERAS

    assert camera.CAMERAS is CAMERAS
    assert set(CAMERAS) == set(camera.MODEL_CAMERAS) | {"free", camera.NAIL_VIEW}
    with pytest.raises(ValueError, match="Unknown camera 'top'"):
        GCVRLAdroitEnvConfig(task="door", camera="top")
