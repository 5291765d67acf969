"""The paper's Fig. 3 configurations (a)-(e) and the diagnostic the sweep runs beside them: one table, read by
configs/make_configs.py (which writes configs/<task>/<name>[_cpu].json from it), the sweep (its --configs), its
figures and tables (labels) and the policy cards (recognising a checkpoint's configuration from its --online
flags). No heavy imports: the sweep CLI and make_configs read it without torch."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Configuration:
    name: str  # configs/<task>/<name>[_cpu].json and the sweep's --configs
    label: str  # figure legends and result tables: what it adds to the one before
    card_label: str | None  # a policy card's configuration line (None: not recognised on cards)
    flags: dict  # the online.* settings that make it
    # A diagnostic is another configuration (`base`) with `flags` changed and no VIP weights, written for `tasks`
    # only (None: every Adroit task) at the CPU scale only.
    base: str | None = None
    tasks: tuple[str, ...] | None = None


# (a) sparse TD-MPC, (b) + BC pre-training, (c) + VIP reward, (d) + balanced sampling, (e) = (d) - sparse reward.
FIG3: dict[str, Configuration] = {c.name: c for c in (
    Configuration("a_sparse", "(a) sparse TD-MPC", "(a) sparse TD-MPC",
                  dict(bc_pretrain=False, use_vip_reward=False, use_sparse_reward=True, demo_schedule="none")),
    Configuration("b_bc", "(b) + BC pre-training", "(b) + BC pre-training",
                  dict(bc_pretrain=True, use_vip_reward=False, use_sparse_reward=True, demo_schedule="none")),
    Configuration("c_vip", "(c) + VIP reward", "(c) + VIP reward",
                  dict(bc_pretrain=True, use_vip_reward=True, use_sparse_reward=True, demo_schedule="none")),
    Configuration("d_balanced", "(d) + balanced sampling", "(d) BC + VIP + sparse reward + balanced sampling",
                  dict(bc_pretrain=True, use_vip_reward=True, use_sparse_reward=True, demo_schedule="linear")),
    Configuration("e_vip_only", "(e) (d) without sparse reward", "(e) (d) without the sparse reward",
                  dict(bc_pretrain=True, use_vip_reward=True, use_sparse_reward=False, demo_schedule="linear")),
)}
# Not Fig. 3's: the ceiling diagnostic, run by the same engine (configs/<task>/oracle_d_cpu.json): (d) with the
# simulator's dense reward (symlog-scaled) in place of VIP's.
DIAGNOSTIC_CONFIGS: dict[str, Configuration] = {c.name: c for c in (
    Configuration("oracle_d", "ceiling: (d) with the simulator's dense reward for VIP", None,
                  dict(use_vip_reward=False, oracle_dense_reward=True, oracle_transform="symlog"),
                  base="d_balanced", tasks=("door", "hammer")),
)}
CONFIGURATIONS: dict[str, Configuration] = {**FIG3, **DIAGNOSTIC_CONFIGS}
FLAG_NAMES = tuple(FIG3["a_sparse"].flags)  # the settings that tell (a)-(e) apart


def recognise(online: dict) -> Configuration | None:
    """The Fig. 3 configuration whose flags these online settings have (None: none of them)."""
    for config in FIG3.values():
        if all(online.get(k) == v for k, v in config.flags.items()):
            return config
    return None
