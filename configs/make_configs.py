"""Writes configs/<task>/<config>.json: the five configurations of the paper's Fig. 3 at paper scale (GPU), plus
a CPU scale of every configuration (configs/<task>/<config>_cpu.json, the cells of the Fig. 3 sweep) and of the
diagnostics (configs/<task>/oracle_d_cpu.json). The configurations and their flags are the table in
lerobot_gcvrl/configurations.py. Run `python configs/make_configs.py` after changing a default here or there; the
JSONs are committed.

    lerobot-gcvrl-train --config_path configs/door/d_balanced.json --seed 1 --output_dir outputs/door_d_s1
"""

import json
from pathlib import Path

from lerobot_gcvrl.configurations import DIAGNOSTIC_CONFIGS, FIG3
from lerobot_gcvrl.task_table import TASK_TABLE

TASKS = tuple(TASK_TABLE)  # door, hammer, pen


def paper_scale(task: str, name: str) -> dict:
    """100K agent steps, MoDem's Adroit settings (224 px view_1, B=256, 512x8 MPPI); a GPU run."""
    online = dict(agent_steps=100_000, seed_steps=5_000, utd=1.0, eval_freq=5_000, eval_episodes=20, eval_videos=2,
                  save_freq=10_000, demo_share_start=0.75, demo_share_end=0.25, demo_share_steps=50_000,
                  vip_path=f"outputs/vip/{task}", vip_mode="value", **FIG3[name].flags)
    if not online["use_vip_reward"]:
        online["vip_path"] = None
    return {
        "job_name": f"{task}_{name}",
        "seed": 1,
        "batch_size": 256,
        # Our expert's demos for every task; MoDem's (datasets/gcvrl_adroit_<task>_modem) were no better in (d) at
        # 20K on door or hammer, only in BC on hammer (results/demos/README.md, "Defaults").
        "dataset": {"repo_id": f"lerobot_gcvrl/gcvrl_adroit_{task}", "root": f"datasets/gcvrl_adroit_{task}"},
        "env": {"type": "gcvrl_adroit", "task": task, "image_size": 224, "camera": "view_1"},
        "policy": {"type": "gcvrl_tdmpc", "device": "cuda", "push_to_hub": False},
        "online": online,
    }


def cpu_scale(task: str, name: str) -> dict:
    """One Fig. 3 cell on one CPU core (two side by side on a 2-core machine): 64 px, batch 64, training horizon 3,
    bf16 autocast (AMX), a 128 x 4 planner, 20K agent steps (~60-80 min of one core; door (d) first opened the door
    at 15K and succeeded from 17K on in a 30K run, README), demo share 0.75 -> 0.25 over the first 10K, eval every
    1K on 10 held-out seeds, a checkpoint every 2K (~8 min of work lost at most on a kill), VIP weights trained on
    this machine by `lerobot-gcvrl-train-vip` (outputs/vip/<task>; the sweep points them at its own root)."""
    cfg = paper_scale(task, name)
    cfg["job_name"] = f"{task}_{name}_cpu"
    cfg["batch_size"] = 64
    cfg["env"]["image_size"] = 64
    cfg["policy"].update(device="cpu", horizon=3, bf16_autocast=True, num_samples=128, num_elites=16,
                         num_pi_trajs=8, iterations=4, drop_n_last_frames=3)
    cfg["online"].update(agent_steps=20_000, seed_steps=500, eval_freq=1_000, eval_episodes=10, save_freq=2_000,
                         demo_share_steps=10_000, utd=1.0)
    return cfg


def diagnostic_cpu_scale(task: str, name: str) -> dict:
    """A diagnostic cell: its base configuration's CPU scale with the diagnostic's flags, and no VIP weights."""
    diag = DIAGNOSTIC_CONFIGS[name]
    cfg = cpu_scale(task, diag.base)
    cfg["job_name"] = f"{task}_{name}_cpu"
    del cfg["online"]["vip_path"]
    cfg["online"].update(diag.flags)
    return cfg


# The learner's fidelity benchmark (results/fidelity): DMControl from state with TD-MPC's published settings
# (nicklashansen/tdmpc cfgs/default.yaml, state modality), configuration (a) on the env's own dense reward.
# Budget in env steps; agent steps = env steps / action repeat (cartpole 8, reacher 4).
DMC_TASKS = {"cartpole-swingup": (8, 60_000), "reacher-easy": (4, 40_000)}


def dmc_tdmpc(task: str) -> dict:
    """TD-MPC's state settings: batch 512, lr 1e-3, horizon 5, MPPI 512 samples x 6 iterations with 64 elites and
    25 policy trajectories (mixture 0.05), planner std floor 0.5 -> 0.05 and planning horizon 1 -> 5 over 25K agent
    steps, 5000 random seed steps (agent steps, as TD-MPC counts them) then 5000 updates at once, PER (0.6, 0.4),
    tau 0.01 every 2 updates, eval every 10K env steps on 10 episodes."""
    repeat, env_steps = DMC_TASKS[task]
    return {
        "job_name": f"dmc_{task}",
        "seed": 1,
        "batch_size": 512,
        "dataset": None,
        "env": {"type": "dmc", "task": task, "action_repeat": repeat},
        "policy": {"type": "gcvrl_tdmpc", "device": "cpu", "push_to_hub": False, "frame_stack": 1,
                   "optimizer_lr": 1e-3, "horizon": 5, "iterations": 6, "num_samples": 512, "num_elites": 64,
                   "num_pi_trajs": 25, "std_schedule": [0.5, 0.05, 25000], "horizon_schedule": [1, 5, 25000],
                   "drop_n_last_frames": 5, "bf16_autocast": False},
        "online": {"agent_steps": env_steps // repeat, "seed_steps": 5000, "utd": 1.0, "bc_pretrain": False,
                   "use_vip_reward": False, "use_sparse_reward": True, "demo_schedule": "none",
                   "prioritized_replay": True, "per_alpha": 0.6, "per_beta": 0.4,
                   "eval_freq": 10_000 // repeat, "eval_episodes": 10, "eval_videos": 1, "save_freq": 10_000 // repeat,
                   "save_every_min": 10},
    }


def dmc_cpu_scale(task: str) -> dict:
    """The same task at the Adroit CPU-scale learner settings (cpu_scale above): batch 64, training horizon 3, a
    128 x 4 planner with 16 elites and 8 prior trajectories, 500 seed steps: what the CPU scale itself costs on a task
    with a published curve."""
    cfg = dmc_tdmpc(task)
    cfg["job_name"] = f"dmc_{task}_cpu"
    cfg["batch_size"] = 64
    cfg["policy"].update(horizon=3, num_samples=128, num_elites=16, num_pi_trajs=8, iterations=4,
                         drop_n_last_frames=3)
    cfg["online"].update(seed_steps=500)
    return cfg


def main() -> None:
    root = Path(__file__).parent
    (root / "dmc").mkdir(exist_ok=True)
    for task in DMC_TASKS:
        (root / "dmc" / f"{task}.json").write_text(json.dumps(dmc_tdmpc(task), indent=2) + "\n")
        (root / "dmc" / f"{task}_cpu.json").write_text(json.dumps(dmc_cpu_scale(task), indent=2) + "\n")
    for task in TASKS:
        (root / task).mkdir(exist_ok=True)
        for name in FIG3:
            (root / task / f"{name}.json").write_text(json.dumps(paper_scale(task, name), indent=2) + "\n")
        for name in FIG3:
            (root / task / f"{name}_cpu.json").write_text(json.dumps(cpu_scale(task, name), indent=2) + "\n")
        for name, diag in DIAGNOSTIC_CONFIGS.items():
            if diag.tasks is None or task in diag.tasks:
                cfg = diagnostic_cpu_scale(task, name)
                (root / task / f"{name}_cpu.json").write_text(json.dumps(cfg, indent=2) + "\n")


if __name__ == "__main__":
    main()
