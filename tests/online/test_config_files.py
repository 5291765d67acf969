"""configs/<task>/<config>.json: the five configurations parse, differ as Fig. 3 says, and take CLI overrides."""

import json
from pathlib import Path

import draccus
import pytest

import lerobot_gcvrl  # noqa: F401
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def parse(path, *overrides):
    with draccus.config_type("json"):
        return draccus.parse(GCVRLTrainConfig, config_path=str(path), args=list(overrides))


@pytest.mark.parametrize("task", ["door", "hammer", "pen"])
def test_five_configurations_per_task(task):
    cfgs = {p.stem: parse(p) for p in sorted((CONFIGS / task).glob("[a-e]_*.json")) if "cpu" not in p.stem}
    assert sorted(cfgs) == ["a_sparse", "b_bc", "c_vip", "d_balanced", "e_vip_only"]
    o = {k: c.online for k, c in cfgs.items()}
    assert not o["a_sparse"].bc_pretrain and not o["a_sparse"].use_vip_reward and o["a_sparse"].demo_schedule == "none"
    assert o["b_bc"].bc_pretrain and not o["b_bc"].use_vip_reward and o["b_bc"].demo_schedule == "none"
    assert o["c_vip"].use_vip_reward and o["c_vip"].use_sparse_reward and o["c_vip"].demo_schedule == "none"
    assert o["d_balanced"].use_vip_reward and o["d_balanced"].use_sparse_reward and o["d_balanced"].demo_schedule == "linear"
    assert o["e_vip_only"].use_vip_reward and not o["e_vip_only"].use_sparse_reward
    assert o["e_vip_only"].demo_schedule == "linear"
    for c in cfgs.values():
        assert c.online.agent_steps == 100_000 and c.env.task == task and c.policy.type == "gcvrl_tdmpc"
        assert Path(c.dataset.root).name == f"gcvrl_adroit_{task}"


def test_cli_overrides_any_field():
    cfg = parse(CONFIGS / "door" / "d_balanced.json", "--online.agent_steps=123", "--seed=7",
                "--policy.num_samples=64", "--env.image_size=64")
    assert cfg.online.agent_steps == 123 and cfg.seed == 7 and cfg.policy.num_samples == 64
    assert cfg.env.image_size == 64 and cfg.env.features["pixels/image"].shape == (64, 64, 3)


def test_cpu_scale_config():
    cfg = parse(CONFIGS / "door" / "d_balanced_cpu.json")
    assert cfg.policy.device == "cpu" and cfg.online.agent_steps < 100_000 and cfg.online.demo_schedule == "linear"


def test_bad_online_option_is_a_clear_error(tmp_path):
    bad = json.loads((CONFIGS / "door" / "d_balanced.json").read_text())
    bad["online"]["demo_schedule"] = "cosine"
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(Exception) as err:
        parse(tmp_path / "bad.json")
    chain, e = [], err.value
    while e is not None:
        chain.append(str(e))
        e = e.__cause__ or e.__context__
    assert any("cosine" in m and "'none', 'fixed', 'linear'" in m for m in chain), chain


def test_oracle_dense_reward_is_a_diagnostic_that_replaces_the_vip_reward():
    from lerobot_gcvrl.online.configuration import OnlineConfig

    ok = OnlineConfig(oracle_dense_reward=True, bc_pretrain=False, demo_schedule="none", use_vip_reward=False,
                      use_sparse_reward=False)
    assert ok.oracle_dense_reward
    # the ceiling run: (d)'s BC pre-training, balanced sampling and sparse reward, the oracle in place of VIP
    ceiling = OnlineConfig(oracle_dense_reward=True, use_vip_reward=False)
    assert ceiling.bc_pretrain and ceiling.uses_demos_online and ceiling.use_sparse_reward
    with pytest.raises(ValueError, match="replaces the VIP reward"):
        OnlineConfig(oracle_dense_reward=True)  # defaults = (d): VIP on


def test_keep_buffers_keeps_at_least_the_newest_checkpoints_buffer():
    from lerobot_gcvrl.online.configuration import OnlineConfig

    assert OnlineConfig().keep_buffers == 2 and OnlineConfig(keep_buffers=None).keep_buffers is None
    with pytest.raises(ValueError, match="the newest checkpoint needs its buffer to resume"):
        OnlineConfig(keep_buffers=0)


def test_save_every_min_is_off_by_default_and_positive_when_set():
    from lerobot_gcvrl.online.configuration import OnlineConfig

    assert OnlineConfig().save_every_min is None and OnlineConfig(save_every_min=10).save_every_min == 10
    with pytest.raises(ValueError, match="online.save_every_min must be > 0"):
        OnlineConfig(save_every_min=0)


@pytest.mark.parametrize("task", ["door", "hammer"])
def test_oracle_ceiling_configs_are_d_with_the_oracle_in_place_of_vip(task):
    """configs/<task>/oracle_d_cpu.json (issue 11's ceiling run) = d_balanced_cpu.json but for the reward."""
    oracle, d = parse(CONFIGS / task / "oracle_d_cpu.json").online, parse(CONFIGS / task / "d_balanced_cpu.json").online
    assert oracle.oracle_dense_reward and not oracle.use_vip_reward and oracle.use_sparse_reward
    differ = {k for k in vars(d) if getattr(d, k) != getattr(oracle, k)}
    assert differ <= {"oracle_dense_reward", "use_vip_reward", "vip_path", "oracle_transform"}, differ
    assert oracle.oracle_transform == "symlog"  # the linear-scaled ceiling hid the approach shaping (test_rewards)
