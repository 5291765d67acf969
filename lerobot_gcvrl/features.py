"""The feature keys every part uses (env configs, datasets, demos, buffer, policy, validation): defined once here.

The names are LeRobot's conventions: `observation.images.<camera>` for images, `observation.state` for the
proprioception the learner sees. The goal image is one more camera key, the same for the whole episode.
"""

IMAGE_KEY = "observation.images.image"  # the env camera (policy view)
GOAL_KEY = "observation.images.goal"  # the goal image
STATE_KEY = "observation.state"  # proprioception (env `agent_pos`)
# Not an observation.* key on purpose: LeRobot turns every observation.* float feature into a STATE policy input
# (lerobot.utils.feature_utils.dataset_to_policy_features) and the learner must never see privileged sim state.
# Keys outside observation./action are skipped by policies but kept in the dataset for re-rendering.
SIM_STATE_KEY = "sim_state"
# Prioritized replay: each sampled window's importance weight, from the online buffer to the policy's loss (never
# in a dataset).
PER_WEIGHT_KEY = "per_weight"
