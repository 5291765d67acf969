"""Does this checkout learn exactly what another one does? A short real run of a Fig. 3 configuration in each, side by
side, compared episode by episode.

Each checkout (this one and --peer, e.g. a git worktree of the commit whose results you trust) runs
`lerobot-gcvrl-train --config_path configs/<task>/<config>_cpu.json` for --steps agent steps (BC shortened to
--bc-steps, seeding to --seed-steps, one eval episode at the end, no videos), in fp32 so that the numbers do not
depend on bf16 support, from the same seed, in its own process. The table lists every logged episode: return, VIP
return, losses, ours beside the peer's, and whether they agree bit for bit (or within --rtol). A refactor that keeps
learning unchanged keeps every row identical; the first differing row says where behaviour changed.

    git worktree add /tmp/peer 9d13b7e    # the code of the door (d) run that reached 40 % at 30K
    .venv/bin/python benchmarks/same_learning.py --peer /tmp/peer --ours-flag=--policy.optimizer_fused=false

(Fused Adam, 53c40d7, is the same update in a different float order: with it on, the BC loss after 50 steps already
differs in the 4th digit (0.04456 vs 0.04461 on door) and the runs drift apart from there, as any two float orders do
over chaotic rollouts. --ours-flag / --peer-flag pass extra lerobot-gcvrl-train flags to one side only.) Exit status
0 when every row agrees.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from lerobot_gcvrl.task_table import TASK_TABLE

HERE = Path(__file__).resolve().parents[1]
COLUMNS = ["return", "vip_return", "success", "loss_total", "loss_consistency", "loss_reward", "loss_value", "loss_pi",
           "loss_bc"]


def run_checkout(checkout: Path, out: Path, args, extra: list[str]) -> list[dict]:
    """One short run of the configuration in `checkout` (its own code first on sys.path); its train_log rows."""
    cmd = [sys.executable, "-m", "lerobot_gcvrl.scripts.train",
           f"--config_path=configs/{args.task}/{args.config}_cpu.json", f"--output_dir={out}", f"--seed={args.seed}",
           f"--online.agent_steps={args.steps}", f"--online.seed_steps={args.seed_steps}",
           f"--online.bc_steps={args.bc_steps}", f"--online.eval_freq={args.steps}", "--online.eval_episodes=1",
           "--online.eval_videos=0", f"--online.save_freq={args.steps}", f"--online.vip_path={args.vip_path}",
           "--policy.bf16_autocast=false", *extra]
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    env.setdefault("MUJOCO_GL", "egl")
    log = out.with_suffix(".log")
    with open(log, "w") as f:
        rc = subprocess.run(cmd, cwd=checkout, env=env, stdout=f, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        tail = log.read_text().splitlines()[-5:]
        raise SystemExit(f"{checkout}: lerobot-gcvrl-train exited with {rc}; last lines of {log}:\n" + "\n".join(tail))
    with open(out / "train_log.csv", newline="") as f:
        return list(csv.DictReader(f))


def agree(a: str | None, b: str | None, rtol: float) -> bool:
    """Equal strings, both empty, or numbers within rtol (0: bit for bit as logged)."""
    if (a or "") == (b or ""):
        return True
    try:
        x, y = float(a), float(b)
    except (TypeError, ValueError):
        return False
    return math.isclose(x, y, rel_tol=rtol, abs_tol=0.0) if rtol > 0 else x == y


def compare(ours: list[dict], peer: list[dict], rtol: float) -> tuple[list[str], bool]:
    """Table lines (one per episode) and whether every row agrees on every compared column both logs have."""
    cols = [c for c in COLUMNS if ours and peer and c in ours[0] and c in peer[0]]
    lines = ["| step | phase | " + " | ".join(f"{c} ours / peer" for c in cols) + " | same |",
             "|---:|---|" + "---|" * len(cols) + "---|"]
    all_same = len(ours) == len(peer)
    for a, b in zip(ours, peer):
        same = [agree(a.get(c), b.get(c), rtol) for c in cols]
        all_same &= all(same)
        cells = [(a.get(c) or "") if ok else f"**{a.get(c)} / {b.get(c)}**" for c, ok in zip(cols, same)]
        cells = [_short(x) for x in cells]
        lines.append(f"| {a['step']} | {a['phase']} | " + " | ".join(cells) + f" | {'yes' if all(same) else 'NO'} |")
    if len(ours) != len(peer):
        lines.append(f"(ours logged {len(ours)} episodes, the peer {len(peer)})")
    return lines, all_same


def _short(x: str) -> str:
    try:
        return f"{float(x):.6g}"
    except ValueError:
        return x


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--peer", type=Path, required=True, help="the other checkout (e.g. a git worktree)")
    p.add_argument("--task", default="door", choices=list(TASK_TABLE))
    p.add_argument("--config", default="d_balanced", help="configs/<task>/<config>_cpu.json")
    p.add_argument("--steps", type=int, default=300, help="agent steps (default 300: 3 door episodes)")
    p.add_argument("--seed-steps", type=int, default=100)
    p.add_argument("--bc-steps", type=int, default=50)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--vip-path", default="random18@64", help="VIP weights (default: a random-init ResNet-18 at 64 px, "
                   "the same in both checkouts; a trained one: e.g. the sweep root's vip/door)")
    p.add_argument("--rtol", type=float, default=0.0, help="relative tolerance per value (default 0: bit for bit)")
    p.add_argument("--ours-flag", action="append", default=[], help="extra train flag for this checkout only")
    p.add_argument("--peer-flag", action="append", default=[], help="extra train flag for the peer only")
    args = p.parse_args(argv)
    peer = args.peer.expanduser().resolve()
    if not (peer / "lerobot_gcvrl" / "scripts" / "train.py").is_file():
        raise SystemExit(f"--peer {peer} is not a checkout of this project (no lerobot_gcvrl/scripts/train.py).")
    with tempfile.TemporaryDirectory(prefix="same_learning_") as tmp:
        ours = run_checkout(HERE, Path(tmp) / "ours", args, args.ours_flag)
        theirs = run_checkout(peer, Path(tmp) / "peer", args, args.peer_flag)
    lines, same = compare(ours, theirs, args.rtol)
    head = (f"{args.task} {args.config}_cpu, seed {args.seed}, {args.steps} agent steps (BC {args.bc_steps}, seeding "
            f"{args.seed_steps}), fp32; ours {HERE} {' '.join(args.ours_flag)} vs peer {peer} {' '.join(args.peer_flag)}")
    print(head, *lines, "", "every row agrees" if same else "the runs differ (first NO row)", sep="\n")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
