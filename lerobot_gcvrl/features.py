"""The feature keys every part uses (env configs, datasets, demos, buffer, policy, validation): defined once here.

The names are LeRobot's conventions: `observation.images.<camera>` for images, `observation.state` for the
proprioception the learner sees. The goal image is one more camera key, the same for the whole episode.
"""

from lerobot.utils.constants import ACTION, DONE, OBS_STATE, REWARD, SUCCESS

IMAGE_KEY = "observation.images.image"  # the env camera (policy view)
GOAL_KEY = "observation.images.goal"  # the goal image
STATE_KEY = OBS_STATE  # "observation.state": proprioception (env `agent_pos`)
# Per transition t (LeRobot's names: action a_t, then the reward, done and success flags of the step it takes):
ACTION_KEY = ACTION  # "action"
REWARD_KEY = REWARD  # "next.reward": the sparse reward, success - 1
DONE_KEY = DONE  # "next.done": the episode's last transition
SUCCESS_KEY = SUCCESS  # "next.success": whether s_{t+1} solves the task
# Not an observation.* key on purpose: LeRobot turns every observation.* float feature into a STATE policy input
# (lerobot.utils.feature_utils.dataset_to_policy_features) and the learner must never see privileged sim state.
# Keys outside observation./action are skipped by policies but kept in the dataset for re-rendering.
SIM_STATE_KEY = "sim_state"
# Prioritized replay: each sampled window's importance weight, from the online buffer to the policy's loss (never
# in a dataset).
PER_WEIGHT_KEY = "per_weight"

# The columns LeRobotDataset adds to every frame (its DEFAULT_FEATURES): the global frame index, the episode, and
# the frame within it.
INDEX_KEY = "index"
EPISODE_INDEX_KEY = "episode_index"
FRAME_INDEX_KEY = "frame_index"

# The env configs' feature names (EnvConfig.features; features_map turns them into the keys above). LeRobot's
# preprocess_observation reads the env's observation dict by these names: {"pixels": {"image", "goal"}, "agent_pos"}.
ENV_STATE_KEY = "agent_pos"
ENV_PIXELS_KEY = "pixels"  # the dict of camera frames: {ENV_IMAGE: policy view, ENV_GOAL: goal image}
ENV_IMAGE, ENV_GOAL = "image", "goal"
ENV_IMAGE_KEY = f"{ENV_PIXELS_KEY}/{ENV_IMAGE}"  # "pixels/image"
ENV_GOAL_KEY = f"{ENV_PIXELS_KEY}/{ENV_GOAL}"  # "pixels/goal"
