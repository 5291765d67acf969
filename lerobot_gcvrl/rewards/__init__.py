"""VIP goal-conditioned rewards: the encoder phi and its loader, preprocessing, the reward V(s; g) =
-||phi(s) - phi(g)||, in-domain VIP training (Eq. 3) and reward-quality measures."""

from lerobot_gcvrl.rewards.preprocessing import preprocess
from lerobot_gcvrl.rewards.reward_quality import Clip, evaluate_reward_quality, spearman_rho, value_order_rho
from lerobot_gcvrl.rewards.vip_model import (
    OFFICIAL_CONFIG_URL,
    OFFICIAL_MODEL_URL,
    VIPEncoder,
    VIPEncoderConfig,
    VIPEnsemble,
    VIPWeightsUnavailableError,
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
    "OFFICIAL_CONFIG_URL", "OFFICIAL_MODEL_URL", "Clip", "RelabelResult", "VIPEncoder", "VIPEncoderConfig", "VIPEnsemble",
    "VIPReward", "VIPTrainingConfig", "VIPWeightsUnavailableError", "evaluate_reward_quality", "load_vip_encoder",
    "preprocess", "relabel_dataset", "rewards_from_values", "save_official_format", "save_vip_encoder", "save_vip_ensemble",
    "spearman_rho", "train_vip", "value_order_rho", "vip_loss", "vip_value",
]
