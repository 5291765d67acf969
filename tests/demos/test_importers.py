"""Importers round trip: demo files written here in MoDem's .pt and Minari's hdf5 formats, from our own env."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import lerobot_gcvrl  # noqa: F401  (GL backend before mujoco)
from lerobot_gcvrl.demos.importers import ImportConfig, clean_env_state, import_demos
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

SIZE, STEPS = 32, 3


def _rollout(task: str, seed: int = 3):
    """Agent steps with random actions; the env_state dict and obs after every env step, and our frames."""
    env = GoalImageAdroitEnv(task=task, image_size=SIZE)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    record = {"proprio": [obs["agent_pos"]], "qpos": [env.data.qpos.copy()], "images": [obs["pixels"]["image"]],
              "goal": obs["pixels"]["goal"], "actions": [], "env_states": [env.sim.get_env_state()],
              "full_obs": [env.sim._get_obs()], "env_actions": []}
    for _ in range(STEPS):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        for _ in range(env.action_repeat):  # what an action-repeat-1 recorder (Minari) sees
            env.sim.step(a)
            record["env_states"].append(env.sim.get_env_state())
            record["env_actions"].append(a)
        env._t += 1
        record["actions"].append(a)
        record["proprio"].append(env.proprioception())
        record["qpos"].append(env.data.qpos.copy())
        record["full_obs"].append(env.sim._get_obs())
        record["images"].append(env.render())
    env.close()
    return record


def _check(root, record, task):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("tester/imported", root=root, video_backend="pyav")
    assert ds.meta.total_episodes == 1 and len(ds) == STEPS
    table = ds.hf_dataset.with_format("numpy")
    sim = np.stack(table["sim_state"])
    nq = len(record["qpos"][0])
    np.testing.assert_allclose(sim[:, 1 : 1 + nq], np.stack(record["qpos"][:STEPS]), atol=1e-9)
    np.testing.assert_allclose(np.stack(table["observation.state"]), np.stack(record["proprio"][:STEPS]), atol=1e-2)
    # (joint angles agree exactly; the palm site differs by the env's one-substep lag of positions after mj_step)
    np.testing.assert_allclose(np.stack(table["action"]), np.stack(record["actions"]), atol=1e-7)
    for t in range(STEPS):
        img = (ds[t]["observation.images.image"].numpy().transpose(1, 2, 0) * 255).astype(np.float32)
        assert np.abs(img - record["images"][t]).mean() < 12.0  # AV1 at 32 px + one-substep render lag
    assert ds[0]["task"] == GoalImageAdroitEnv(task=task, image_size=SIZE).task_description


def test_clean_env_state_drops_refused_keys():
    state = {"qpos": np.zeros(33), "qvel": np.zeros(33), "board_pos": np.zeros(3), "target_pos": np.zeros(3)}
    assert sorted(clean_env_state("hammer", state)) == ["board_pos", "qpos", "qvel"]
    with pytest.raises(KeyError, match="door_body_pos"):
        clean_env_state("door", {"qpos": np.zeros(30), "qvel": np.zeros(30)})


def test_modem_pt_round_trip(tmp_path):
    task = "hammer"  # its env_state carries target_pos, which 1.4.2's set_env_state refuses
    rec = _rollout(task)
    # MoDem's layout: one frame/state per observation, one info per action with the state after it.
    post = rec["env_states"][2 :: 2]
    demo = {
        "frames": [f"{i}.png" for i in range(STEPS + 1)],
        "states": np.stack(rec["full_obs"]),
        "actions": np.stack(rec["actions"]),
        "rewards": [-2.0] * STEPS,
        "infos": [{"goal_achieved": False, "env_state": s} for s in post],
    }
    src = tmp_path / "demos"
    src.mkdir()
    torch.save(demo, src / "0.pt")
    root = import_demos(ImportConfig(format="modem", source=src, task=task, root=tmp_path / "ds", image_size=SIZE,
                                     repo_id="tester/imported"))
    _check(root, rec, task)


def test_minari_hdf5_round_trip(tmp_path):
    h5py = pytest.importorskip("h5py")
    task = "door"
    rec = _rollout(task)
    path = tmp_path / "main_data.hdf5"
    with h5py.File(path, "w") as f:
        ep = f.create_group("episode_0")
        ep["actions"] = np.stack(rec["env_actions"])
        ep["observations"] = np.zeros((len(rec["env_states"]), 39))
        state = ep.create_group("infos").create_group("state")
        for key in rec["env_states"][0]:
            state[key] = np.stack([s[key] for s in rec["env_states"]])
    root = import_demos(ImportConfig(format="minari", source=path, task=task, root=tmp_path / "ds", image_size=SIZE,
                                     repo_id="tester/imported", frame_step=2))
    _check(root, rec, task)
