"""Does MoDem's separate BC optimizer matter? One BC phase, then the first phase-2 updates twice from the same point:
with the Adam state BC left (ours by default) and with a fresh one (`--online.separate_bc_optimizer=true`, MoDem).

The run is the real one (make_run, bc_pretrain, seeding episodes with the BC prior, TDMPCAlgorithm updates through
LeRobot's RLTrainer, the balanced mixer); both arms start from the same weights, the same seeding data, the same
mixer and torch RNG states, so they differ only in the optimizer state. Every --every updates the table gives, per
arm: the BC loss of the prior on a fixed demo batch (how much of phase 1 survives), how far the encoder and pi have
moved from the BC weights (relative L2), and the update's TD-MPC losses; at the end the prior's success on
--eval-episodes held-out episodes (pi alone, no noise, as the BC-only eval).

    .venv/bin/python benchmarks/bc_optimizer_handoff.py --config configs/hammer/b_bc_cpu.json \\
        --dataset-root datasets/gcvrl_adroit_hammer_modem --updates 1000 --every 100 --eval-episodes 20
"""

import argparse
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser as lerobot_parser

import lerobot_gcvrl  # noqa: F401  (registers gcvrl_adroit and gcvrl_tdmpc)
from lerobot_gcvrl.online.configuration import GCVRLTrainConfig
from lerobot_gcvrl.online.loop import bc_pretrain, collect_episode, evaluate, seed_actor
from lerobot_gcvrl.online.mixer import DemoSampler
from lerobot_gcvrl.online.run import check_inputs, make_run

ARMS = ("shared", "separate")
LOSSES = ("consistency", "reward", "value", "pi")


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="a Fig. 3 config with BC, e.g. configs/hammer/b_bc_cpu.json")
    p.add_argument("--dataset-root", help="another demo set than the config's (its repo id: lerobot_gcvrl/<name>)")
    p.add_argument("--updates", type=int, default=1000, help="phase-2 updates per arm")
    p.add_argument("--every", type=int, default=100, help="a table row every this many updates")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes of the prior's eval, per arm and at BC")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--fp32", action="store_true", help="force fp32 (bf16 autocast off)")
    args, args.flags = p.parse_known_args()  # the rest go to the config, e.g. --online.bc_steps=50
    return args


def make_config(args, out: Path) -> GCVRLTrainConfig:
    flags = [f"--config_path={args.config}", f"--output_dir={out}", f"--seed={args.seed}",
             f"--online.eval_episodes={args.eval_episodes}", "--online.eval_videos=0"]
    if args.dataset_root:
        root = Path(args.dataset_root)
        flags += [f"--dataset.root={root}", f"--dataset.repo_id=lerobot_gcvrl/{root.name}"]
    if args.fp32:
        flags.append("--policy.bf16_autocast=false")
    flags += args.flags
    sys.argv = [sys.argv[0], *flags]  # LeRobot's parser reads --config_path from sys.argv

    @lerobot_parser.wrap()
    def parsed(cfg: GCVRLTrainConfig) -> GCVRLTrainConfig:
        return cfg

    return parsed()


def seed_online_buffer(run) -> None:
    """The seeding phase as the loop runs it: seed_steps agent steps with the BC prior + noise into D_online."""
    act = seed_actor(run)
    while run.state.step < run.oc.seed_steps:
        collect_episode(run, act)
    run.state.seeded = True


def bc_loss_on(run, batch: dict) -> float:
    """The prior's BC loss on a fixed demo batch (fixed random shift), without touching the training RNGs."""
    policy = run.policy
    rng = torch.get_rng_state()
    torch.manual_seed(12345)
    policy.set_phase("bc")
    policy.eval()
    with torch.no_grad():
        _, info = policy.forward(run.pre(copy.copy(batch)), check_finite=False)
    policy.set_phase("tdmpc")
    torch.set_rng_state(rng)
    return info["bc"]


def flat(module) -> torch.Tensor:
    return torch.cat([p.detach().float().flatten() for p in module.parameters()])


def run_arm(run, arm: str, start: dict, args, demo_batch: dict) -> tuple[list[dict], float]:
    """`args.updates` phase-2 updates from `start` (weights, optimizer, RNG states), with BC's Adam state or a
    fresh one."""
    run.policy.load_state_dict(start["policy"])
    run.optimizer.load_state_dict(copy.deepcopy(start["optimizer"]))  # load_state_dict may keep its tensors
    if arm == "separate":
        run.optimizer.state.clear()
    run.mixer.rng = np.random.default_rng(start["mixer_seed"])
    torch.set_rng_state(start["torch_rng"])
    run.trainer.set_data_mixer(run.mixer)
    run.mixer.set_step(run.state.step)
    model = run.policy.model
    enc0, pi0 = start["encoder"], start["pi"]
    rows = [{"update": 0, "bc": bc_loss_on(run, demo_batch), "enc": 0.0, "pi_move": 0.0}]
    for k in range(1, args.updates + 1):
        losses = run.trainer.training_step().losses
        if k % args.every == 0 or k == args.updates:
            rows.append({"update": k, "bc": bc_loss_on(run, demo_batch),
                         "enc": float((flat(model.encoder) - enc0).norm() / enc0.norm()),
                         "pi_move": float((flat(model.pi_net) - pi0).norm() / pi0.norm()),
                         **{k_: losses.get(k_, float("nan")) for k_ in LOSSES}})
    success = evaluate(run, f"prior_{arm}_{args.updates}", use_prior=True, std=0.0)["success_rate"]
    return rows, success


def print_table(results: dict, bc_success: float, args) -> None:
    print(f"\n{args.config} on {args.dataset_root or 'its own demos'}, seed {args.seed}: BC prior success "
          f"{100 * bc_success:.0f}% over {args.eval_episodes} episodes before phase 2")
    cols = ["bc", "enc", "pi_move", *LOSSES]
    print("| update | " + " | ".join(f"{c} {a}" for c in cols for a in ARMS) + " |")
    print("|---" * (1 + 2 * len(cols)) + "|")
    for shared, separate in zip(results["shared"][0], results["separate"][0]):
        cells = [f"{row.get(c, float('nan')):.4g}" for c in cols for row in (shared, separate)]
        print(f"| {shared['update']} | " + " | ".join(cells) + " |")
    print("\nprior success after the updates: " + ", ".join(
        f"{arm} {100 * results[arm][1]:.0f}%" for arm in ARMS) + f" (of {args.eval_episodes} episodes each)")


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = make_config(args, Path(tmp) / "run")
        if not cfg.online.bc_pretrain:
            raise SystemExit("the config has no BC phase (online.bc_pretrain=false): nothing to hand over")
        run = make_run(cfg, check_inputs(cfg))
        bc_pretrain(run)  # one Adam, as ours runs; the 'separate' arm drops its state below
        seed_online_buffer(run)
        demo_batch = DemoSampler(run.demo_buffer, run.spec, seed=777).sample(512)
        start = {"policy": copy.deepcopy(run.policy.state_dict()),
                 "optimizer": copy.deepcopy(run.optimizer.state_dict()), "mixer_seed": 4242,
                 "torch_rng": torch.get_rng_state(), "encoder": flat(run.policy.model.encoder),
                 "pi": flat(run.policy.model.pi_net)}
        results = {arm: run_arm(run, arm, start, args, demo_batch) for arm in ARMS}
        print_table(results, run.state.bc_success, args)


if __name__ == "__main__":
    main()
