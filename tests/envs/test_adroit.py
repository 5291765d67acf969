"""The goal-image Adroit env on the real simulator with real offscreen rendering."""

import numpy as np
import pytest

import lerobot_gcvrl  # noqa: F401  (chooses the GL backend before mujoco is imported)
from lerobot_gcvrl.envs.adroit import GoalImageAdroitEnv

TASKS = {"door": (28, 30, 100), "hammer": (26, 36, 125), "pen": (24, 24, 50)}


@pytest.fixture(scope="module", params=sorted(TASKS))
def env(request):
    env = GoalImageAdroitEnv(task=request.param, image_size=48)
    yield env
    env.close()


def test_spaces_shapes_and_dtypes(env):
    action_dim, state_dim, episode_length = TASKS[env.task]
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (action_dim,)
    assert env.episode_length == episode_length
    assert obs["pixels"]["image"].shape == (48, 48, 3) and obs["pixels"]["image"].dtype == np.uint8
    assert obs["pixels"]["goal"].shape == (48, 48, 3) and obs["pixels"]["goal"].dtype == np.uint8
    assert obs["agent_pos"].shape == (state_dim,) and obs["agent_pos"].dtype == np.float32
    assert env.observation_space.contains(obs)
    assert info["is_success"] is False
    obs, reward, terminated, truncated, info = env.step(np.zeros(action_dim, np.float32))
    assert env.observation_space.contains(obs)
    assert reward == -1.0 and terminated is False and truncated is False
    assert {"is_success", "success_sticky", "dense_reward"} <= set(info)
    assert isinstance(env.task_description, str) and env.task_description
    frame = env.render()
    assert frame.shape == (48, 48, 3) and frame.dtype == np.uint8 and frame.std() > 5  # a real picture, not blank


def test_goal_image_shows_the_goal(env):
    obs, info = env.reset(seed=1)
    goal, first = obs["pixels"]["goal"], obs["pixels"]["image"]
    diff = np.abs(goal.astype(int) - first.astype(int))
    assert diff.max() > 50, "goal image should differ visibly from the first frame"
    assert not info["is_success"]  # false at reset ...
    assert env.is_goal_state_successful()  # ... and true in the state the goal image shows


def test_goal_rendering_leaves_the_episode_untouched(env):
    env.reset(seed=2)
    before = env.get_sim_state()
    env.render_goal_state()
    np.testing.assert_array_equal(env.get_sim_state(), before)


def test_goal_rendering_does_not_change_the_trajectory():
    """Stepping after a goal render matches stepping in a twin env that never rendered a goal state."""
    actions = np.random.default_rng(0).uniform(-1, 1, (5, 28)).astype(np.float32)
    with_goal = GoalImageAdroitEnv(task="door", image_size=32)
    given = GoalImageAdroitEnv(task="door", image_size=32, goal_image=np.zeros((32, 32, 3), np.uint8))
    with_goal.reset(seed=3)
    given.reset(seed=3)
    for a in actions:
        o1, *_ = with_goal.step(a)
        o2, *_ = given.step(a)
        np.testing.assert_array_equal(o1["agent_pos"], o2["agent_pos"])
        np.testing.assert_array_equal(o1["pixels"]["image"], o2["pixels"]["image"])


def test_reset_is_deterministic_by_seed(env):
    o1, _ = env.reset(seed=7)
    o2, _ = env.reset(seed=7)
    assert o1["pixels"]["goal"].tobytes() == o2["pixels"]["goal"].tobytes()
    assert o1["pixels"]["image"].tobytes() == o2["pixels"]["image"].tobytes()
    np.testing.assert_array_equal(o1["agent_pos"], o2["agent_pos"])
    o3, _ = env.reset(seed=8)
    # Each seed randomises the scene (door position, board height, pen target): the goal image changes.
    assert o1["pixels"]["goal"].tobytes() != o3["pixels"]["goal"].tobytes()


def test_episode_length_and_sparse_reward(env):
    env.reset(seed=0)
    n = 0
    truncated = False
    while not truncated:
        _, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        n += 1
        assert reward == float(info["is_success"]) - 1.0 and not terminated
    assert n == TASKS[env.task][2]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.action_space.shape, np.float32))


def test_sim_state_round_trip(env):
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(3):
        env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
    state = env.get_sim_state()
    assert state.shape == (env.sim_state_size,) and state.dtype == np.float64
    frame = env.render()
    env.reset(seed=5)  # another episode: another randomisation
    env.set_sim_state(state)
    np.testing.assert_array_equal(env.get_sim_state(), state)
    np.testing.assert_array_equal(env.render(), frame)


def test_success_when_sim_is_set_to_goal_state():
    env = GoalImageAdroitEnv(task="door", image_size=32)
    env.reset(seed=0)
    assert env.task_progress()["door_hinge"] < 0.1
    env.spec_task.goal_state(env.sim)
    env.set_sim_state(env.get_sim_state())  # mj_forward
    assert env.task_progress()["door_hinge"] >= 1.35  # beyond both thresholds
    env.close()


def test_success_thresholds():
    from lerobot_gcvrl.envs.tasks import SUCCESS_THRESHOLDS, door_success, hammer_success

    modem, gym = SUCCESS_THRESHOLDS["modem"], SUCCESS_THRESHOLDS["gymnasium"]
    assert door_success({"door_hinge": 1.1}, modem) and not door_success({"door_hinge": 1.1}, gym)
    assert hammer_success({"nail_dist": 0.015}, modem) and not hammer_success({"nail_dist": 0.015}, gym)
    assert hammer_success({"nail_dist": 0.005}, gym)


def test_bad_actions_are_clear_errors():
    env = GoalImageAdroitEnv(task="pen", image_size=32)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(24, np.nan))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        env.step(np.full(24, 1.5))
    env.step(np.full(24, 1.0 + 1e-7))  # float32 round-off of a clamped policy is accepted
    env.close()


def test_bad_options_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="door"):
        GoalImageAdroitEnv(task="drawer")
    with pytest.raises(ValueError, match="success_threshold"):
        GoalImageAdroitEnv(task="door", success_threshold="easy")
    with pytest.raises(ValueError, match="camera"):
        GoalImageAdroitEnv(task="door", camera="top")
    with pytest.raises(ValueError, match="pen"):
        GoalImageAdroitEnv(task="door", hide_target=True)
    with pytest.raises(ValueError, match="uint8"):
        GoalImageAdroitEnv(task="door", goal_image=np.zeros((32, 32, 3), np.float32))
    with pytest.raises(ValueError, match="HxWx3"):
        GoalImageAdroitEnv(task="door", goal_image=np.zeros((32, 32), np.uint8))
    with pytest.raises(FileNotFoundError):
        GoalImageAdroitEnv(task="door", goal_image=tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ValueError, match="readable"):
        GoalImageAdroitEnv(task="door", goal_image=bad)


def test_goal_image_from_png_file_and_array(tmp_path):
    from PIL import Image

    env = GoalImageAdroitEnv(task="door", image_size=32)
    obs, _ = env.reset(seed=0)
    rendered_goal = obs["pixels"]["goal"]
    png = tmp_path / "goal.png"
    Image.fromarray(np.full((100, 80, 3), 200, np.uint8)).save(png)  # other size: resized
    env.set_goal_image(png)
    assert env.goal_image.shape == (32, 32, 3) and (env.goal_image == 200).all()
    obs, _ = env.reset(seed=0)
    assert (obs["pixels"]["goal"] == 200).all()  # a user goal stays for later episodes
    env.set_goal_image(None)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["pixels"]["goal"], rendered_goal)
    env.close()


def test_cameras_and_pen_target_hiding():
    shown = GoalImageAdroitEnv(task="pen", image_size=64)
    hidden = GoalImageAdroitEnv(task="pen", image_size=64, hide_target=True)
    free = GoalImageAdroitEnv(task="pen", image_size=64, camera="free")
    o_shown, _ = shown.reset(seed=0)
    o_hidden, _ = hidden.reset(seed=0)
    o_free, _ = free.reset(seed=0)
    assert o_shown["pixels"]["image"].tobytes() != o_hidden["pixels"]["image"].tobytes()
    assert o_shown["pixels"]["image"].tobytes() != o_free["pixels"]["image"].tobytes()
    # Hiding the target pen does not change the physics.
    np.testing.assert_array_equal(shown.get_sim_state(), hidden.get_sim_state())
    for e in (shown, hidden, free):
        e.close()


def _changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a.astype(int) - b.astype(int)).sum(-1) > 30).sum())


def test_hammer_nail_view_shows_the_nail_go_in_and_follows_the_board():
    """The reward question of issue 11: in view_1 the driven nail changes ~30 pixels at 64 px; the board-mounted
    nail_view shows it (the shaft disappears into the board) in several times more, on boards at any height."""
    near = GoalImageAdroitEnv(task="hammer", image_size=64, camera="nail_view")
    far = GoalImageAdroitEnv(task="hammer", image_size=64)
    for seed in (0, 5000):  # board heights 0.196 m and 0.108 m
        o_near, _ = near.reset(seed=seed)
        o_far, _ = far.reset(seed=seed)
        changed_near = _changed_pixels(o_near["pixels"]["image"], o_near["pixels"]["goal"])
        changed_far = _changed_pixels(o_far["pixels"]["image"], o_far["pixels"]["goal"])
        assert changed_near > 100 and changed_near > 3 * changed_far, (seed, changed_near, changed_far)
    for e in (near, far):
        e.close()


def test_nail_view_is_hammer_only():
    from lerobot_gcvrl.envs.configs import GCVRLAdroitEnvConfig

    with pytest.raises(ValueError, match="only in the hammer scene"):
        GCVRLAdroitEnvConfig(task="door", camera="nail_view")
    with pytest.raises(ValueError, match="no camera 'nail_view'"):
        GoalImageAdroitEnv(task="door", image_size=32, camera="nail_view")


def test_render_size_for_videos():
    env = GoalImageAdroitEnv(task="hammer", image_size=32, render_size=96)
    env.reset(seed=0)
    assert env.render().shape == (96, 96, 3)
    assert env.metadata["render_fps"] == 50
    env.close()


@pytest.mark.parametrize("task", ["door", "hammer", "pen"])
def test_oracle_reward_corrects_the_palm_term_and_replays_from_stored_states(task):
    """info["oracle_reward"] = the sim's dense reward with gymnasium-robotics 1.4.2's +0.1 x palm distance turned
    into mj_envs' -0.1 x palm distance (door: to the handle, hammer: to the hammer; pen has no such term), and
    oracle_reward_of(state, action) gives the same number from a stored state (how demos are labelled)."""
    env = GoalImageAdroitEnv(task, image_size=16)
    sim = env.sim
    rng = np.random.default_rng(0)
    env.reset(seed=3)
    states, actions, infos = [], [], []
    for _ in range(5):
        states.append(env.get_sim_state())
        actions.append(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        infos.append(env.step(actions[-1])[-1])
    states.append(env.get_sim_state())

    def palm_distance(state):
        env.set_sim_state(state)
        palm = env.data.site_xpos[sim.grasp_site_id if task == "door" else sim.S_grasp_site_id]
        target = env.data.site_xpos[sim.handle_site_id] if task == "door" else env.data.xpos[sim.obj_body_id]
        return float(np.linalg.norm(palm - target))

    for t, (a, info) in enumerate(zip(actions, infos)):
        if task == "pen":
            assert info["oracle_reward"] == info["dense_reward"]
        else:
            # two sim steps per agent step, each -0.2 x the palm distance of that sim step: ~0.2 x (before + after)
            before, after = palm_distance(states[t]), palm_distance(states[t + 1])
            assert info["dense_reward"] - info["oracle_reward"] == pytest.approx(0.2 * (before + after), rel=0.1)
        assert env.oracle_reward_of(states[t], a) == pytest.approx(info["oracle_reward"], abs=1e-9)
    env.close()
