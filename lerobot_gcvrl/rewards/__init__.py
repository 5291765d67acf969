"""VIP goal-conditioned rewards, as the method trains with them: the encoder phi and its loader, preprocessing, the
reward V(s; g) = -||phi(s) - phi(g)|| and in-domain VIP training (Eq. 3). How good a reward is (reward quality, the
held-out benchmark, the clips it is judged on) is lerobot_gcvrl/reward_eval/."""

from lerobot_gcvrl.errors import VIPWeightsUnavailableError
from lerobot_gcvrl.rewards.preprocessing import preprocess
from lerobot_gcvrl.rewards.vip_model import (
    OFFICIAL_CONFIG_URL,
    OFFICIAL_MODEL_URL,
    VIPEncoder,
    VIPEncoderConfig,
    VIPEnsemble,
    load_vip_encoder,
    save_official_format,
    save_vip_encoder,
    save_vip_ensemble,
)
from lerobot_gcvrl.rewards.vip_reward import (
    RelabelResult,
    VIPReward,
    relabel_dataset,
    rewards_from_values,
    vip_value,
)
from lerobot_gcvrl.rewards.vip_training import VIPTrainingConfig, train_vip, vip_loss

__all__ = [
    "OFFICIAL_CONFIG_URL", "OFFICIAL_MODEL_URL", "RelabelResult", "VIPEncoder", "VIPEncoderConfig", "VIPEnsemble",
    "VIPReward", "VIPTrainingConfig", "VIPWeightsUnavailableError", "load_vip_encoder", "preprocess", "relabel_dataset",
    "rewards_from_values", "save_official_format", "save_vip_encoder", "save_vip_ensemble", "train_vip", "vip_loss",
    "vip_value",
]
