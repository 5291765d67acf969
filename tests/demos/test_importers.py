"""Importers: demo files written here in MoDem's .pt and Minari's hdf5 formats from the real env, and safe loading."""

from __future__ import annotations

import logging
import zipfile

import numpy as np
import pytest
import torch

import lerobot_gcvrl  # noqa: F401  (GL backend before mujoco)
import mujoco
from lerobot_gcvrl.demos.importers import (
    ImportConfig,
    clean_env_state,
    import_demos,
    load_modem_file,
)
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv
from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS, TASKS
from lerobot_gcvrl.errors import ModemAlignmentError, UnsafeDemoFileError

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


def _modem_record(task: str, seed: int = 3, steps: int = STEPS, start_offset: float = 0.0):
    """A demo recorded the way MoDem's code records it, on the real MuJoCo env.

    mj_envs v0's step (tasks/mj_envs/.../{door,hammer,pen}_v0.py in facebookresearch/modem) does
    `env_state = self.get_env_state()` *before* `do_simulation`, and MoDem's AdroitWrapper (tasks/adroit.py) calls it
    action_repeat = 2 times per agent step, keeping the last call's obs and info. `states` holds the reset obs and
    then the obs after each agent step. Also returns the true state after every agent step, and after mj_forward
    (what a frame shows), the success flags. `start_offset` moves the hand's joints away from the reset pose first.
    """
    env = GoalImageAdroitEnv(task=task, image_size=SIZE)
    env.reset(seed=seed)
    sim = env.sim
    if start_offset:
        state = sim.get_env_state()
        k = {"door": slice(1, 28), "hammer": slice(0, 26), "pen": slice(0, 24)}[task]
        state["qpos"][k] = np.clip(state["qpos"][k] + start_offset, *env.model.jnt_range[:env.model.nq][k].T)
        sim.set_env_state(clean_env_state(task, state))
    rng = np.random.default_rng(seed)
    states, infos, actions, rewards = [np.array(sim._get_obs())], [], [], []
    truth, success = [sim.get_env_state()], []
    for _ in range(steps):
        a = rng.uniform(-1, 1, env.action_space.shape)
        reward = 0.0
        for _ in range(2):
            env_state = sim.get_env_state()  # recorded before the physics, as mj_envs v0 does
            obs, *_ = sim.step(a)
            goal = env.spec_task.success(env.task_progress(), SUCCESS_THRESHOLDS["modem"])
            reward += float(goal) - 1.0
            info = {"goal_achieved": goal, "env_state": env_state}
        states.append(np.array(obs))
        infos.append(info)  # the last sub-step's info
        actions.append(a)
        rewards.append(reward)
        truth.append(sim.get_env_state())
        mujoco.mj_forward(env.model, env.data)
        success.append(env.spec_task.success(env.task_progress(), SUCCESS_THRESHOLDS["modem"]))
    env.close()
    demo = {"frames": [f"{i:03d}.png" for i in range(steps + 1)], "states": np.stack(states),
            "actions": np.stack(actions), "rewards": rewards, "infos": infos}
    return demo, truth, np.array(success)


def _save_modem(tmp_path, demo, folder="demos"):
    src = tmp_path / folder
    src.mkdir()
    torch.save(demo, src / "0.pt")
    return src


def _import_modem(tmp_path, src, task, **kw):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = import_demos(ImportConfig(format="modem", source=src, task=task, root=tmp_path / "ds", image_size=SIZE,
                                     repo_id="tester/imported", **kw))
    return LeRobotDataset("tester/imported", root=root, video_backend="pyav")


@pytest.mark.parametrize("task", ["hammer", "pen"])  # hammer's env_state carries target_pos, which 1.4.2 refuses
def test_modem_import_follows_modems_recording(tmp_path, task):
    demo, truth, success = _modem_record(task)
    ds = _import_modem(tmp_path, _save_modem(tmp_path, demo), task)
    assert ds.meta.total_episodes == 1 and len(ds) == STEPS
    table = ds.hf_dataset.with_format("numpy")
    sim = np.stack(table["sim_state"])
    nq = len(truth[0]["qpos"])
    # Frame t is the state before action t: the reset state, then the state after each full agent step.
    np.testing.assert_allclose(sim[:, 1 : 1 + nq], np.stack([s["qpos"] for s in truth[:STEPS]]), atol=1e-9)
    np.testing.assert_allclose(sim[:, 1 + nq : 1 + 2 * nq], np.stack([s["qvel"] for s in truth[:STEPS]]),
                               atol=1e-7)
    # next.success[t] is the success after the whole of action t (including the last action's outcome).
    np.testing.assert_array_equal(np.asarray(table["next.success"]).reshape(-1), success)
    np.testing.assert_allclose(np.stack(table["action"]), demo["actions"].astype(np.float32), atol=1e-7)
    assert ds[0]["task"] == TASKS[task].description


def test_modem_import_refuses_a_misaligned_file(tmp_path, caplog):
    task = "pen"
    demo, truth, _ = _modem_record(task)
    # The assumption the importer used to make: infos[t] holds the state after the whole of action t.
    demo["infos"] = [{"goal_achieved": False, "env_state": s} for s in truth[1:]]
    src = _save_modem(tmp_path, demo)
    with pytest.raises(ModemAlignmentError, match=r"does not reproduce its own record: median position error.*--modem-alignment warn"):
        _import_modem(tmp_path, src, task)
    assert not (tmp_path / "ds").exists()
    with caplog.at_level(logging.WARNING, logger="lerobot_gcvrl.demos.importers"):
        ds = _import_modem(tmp_path, src, task, modem_alignment="warn")
    assert len(ds) == STEPS
    assert any("Importing it anyway" in r.getMessage() for r in caplog.records)


def test_modem_import_refuses_a_file_it_cannot_verify(tmp_path):
    demo, _, _ = _modem_record("pen", steps=2)
    del demo["states"]
    with pytest.raises(ModemAlignmentError, match="no `states`"):
        _import_modem(tmp_path, _save_modem(tmp_path, demo), "pen")
    demo, _, _ = _modem_record("pen", steps=2)
    demo["states"] = demo["states"][:-1]
    with pytest.raises(ModemAlignmentError, match=r"shape \(2, 45\).*3 rows"):
        _import_modem(tmp_path, _save_modem(tmp_path, demo, "short"), "pen")


def test_modem_frame0_takes_the_files_start_pose(tmp_path, caplog):
    task = "door"
    demo, truth, _ = _modem_record(task, start_offset=0.07)
    with caplog.at_level(logging.WARNING, logger="lerobot_gcvrl.demos.importers"):
        ds = _import_modem(tmp_path, _save_modem(tmp_path, demo), task)
    assert any("not the env's reset pose" in r.getMessage() for r in caplog.records)
    sim = np.stack(ds.hf_dataset.with_format("numpy")["sim_state"])
    nq = len(truth[0]["qpos"])
    np.testing.assert_allclose(sim[:, 1 : 1 + nq], np.stack([s["qpos"] for s in truth[:STEPS]]), atol=1e-9)


# ------------------------------------------------------------------------------------------------ safe loading
class _Payload:
    """Unpickling this would create `path` (the kind of thing a crafted .pt file does)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_modem_loader_does_not_run_a_crafted_pickle(tmp_path):
    marker = tmp_path / "pwned"
    demo, _, _ = _modem_record("pen", steps=1)
    demo["infos"][0]["extra"] = _Payload(marker)
    path = tmp_path / "evil.pt"
    torch.save(demo, path)
    assert not marker.exists()  # saving only records the call
    with pytest.raises(UnsafeDemoFileError, match=r"needs (_io|builtins)\.open") as err:
        load_modem_file(path)
    assert not marker.exists()
    assert "weights_only" not in str(err.value)
    with pytest.raises(UnsafeDemoFileError):
        import_demos(ImportConfig(format="modem", source=path, task="pen", root=tmp_path / "ds", image_size=SIZE))
    assert not marker.exists() and not (tmp_path / "ds").exists()


def test_modem_loader_refuses_object_arrays(tmp_path):
    path = tmp_path / "obj.pt"
    torch.save({"actions": np.zeros((1, 24)), "infos": [{"x": np.array([1, "a"], dtype=object)}]}, path)
    with pytest.raises(UnsafeDemoFileError, match=r"Refused.*ObjectDType.*only numeric numpy arrays"):
        load_modem_file(path)


def _as_numpy1_file(src, dst):
    """Rewrite a torch zip file's pickle as numpy 1.x writes it (numpy.core.multiarray, MoDem's numpy)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name.endswith("data.pkl"):
                assert b"numpy._core.multiarray" in data
                data = data.replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
            zout.writestr(name, data)


@pytest.mark.parametrize("numpy1", [False, True])
def test_modem_loader_loads_plain_data(tmp_path, numpy1):
    demo = {
        "frames": ["000.png", "001.png"], "states": np.arange(90, dtype=np.float64).reshape(2, 45),
        "actions": np.ones((1, 24), np.float32), "rewards": [-2.0], "score": np.float64(0.5),
        "infos": [{"goal_achieved": False, "env_state": {"qpos": np.zeros(30), "qvel": np.zeros(30),
                                                          "desired_orien": np.array([1.0, 0, 0, 0])},
                   "steps": np.arange(3), "mask": np.zeros(2, bool), "px": np.zeros(2, np.uint8)}],
    }
    path = tmp_path / "0.pt"
    torch.save(demo, path, pickle_protocol=2)  # MoDem's torch 1.11 saved with protocol 2
    if numpy1:
        _as_numpy1_file(path, tmp_path / "1.pt")
        path = tmp_path / "1.pt"
    out = load_modem_file(path)
    assert out["frames"] == demo["frames"] and out["rewards"] == [-2.0] and out["score"] == 0.5
    np.testing.assert_array_equal(out["states"], demo["states"])
    assert out["actions"].dtype == np.float32
    info = out["infos"][0]
    np.testing.assert_array_equal(info["env_state"]["desired_orien"], [1.0, 0, 0, 0])
    assert info["mask"].dtype == bool and info["px"].dtype == np.uint8 and info["steps"].tolist() == [0, 1, 2]


def test_modem_loader_names_bad_files(tmp_path):
    bad = tmp_path / "junk.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="not a readable torch .pt file"):
        load_modem_file(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": np.zeros(3)}, other)
    with pytest.raises(ValueError, match="not a MoDem demo"):
        load_modem_file(other)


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
