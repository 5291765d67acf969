"""The two ends of `make demo`: evaluate the shipped policy first, and say at the end where everything is.

    python -m lerobot_gcvrl.scripts.demo_report shipped --policy policies/door_d_balanced --out outputs/demo/shipped
    python -m lerobot_gcvrl.scripts.demo_report summary --shipped-out outputs/demo/shipped \
        --train-out outputs/demo/door_d_balanced

`shipped` runs `lerobot-gcvrl-eval` on the shipped folder with the env flags of its ship_info.json, on the held-out
seeds of its card, with 224 px videos (policy view | goal image, named _success / _fail), and prints the success
rate beside the card's. A missing folder is one line, and the demo goes on.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path


def _rate(successes: int, n: int) -> str:
    return f"{100 * successes / n:.0f} % ({successes}/{n})"


def _eval_line(out: Path) -> tuple[str, list[Path]] | None:
    info_file = out / "eval_info.json"
    if not info_file.is_file():
        return None
    info = json.loads(info_file.read_text())
    eps = info["episodes"]
    successes = sum(bool(e["success"]) for e in eps)
    videos = sorted((out / "videos").glob("*_success.mp4"))
    return _rate(successes, len(eps)), videos


def shipped(policy: Path, out: Path, episodes: int, video_size: int) -> int:
    ship_info = policy / "ship_info.json"
    if not ship_info.is_file():
        print(f"demo: no shipped policy at {policy} (ship one with lerobot-gcvrl-ship-policy "
              f"<checkpoint>/pretrained_model --name {policy.name}); skipping its eval.", flush=True)
        return 0
    info = json.loads(ship_info.read_text())
    card = info["eval"]
    seed = card["seed"]
    print(f"demo: evaluating the shipped policy {policy} ({info['config']}, {info['agent_steps']} agent steps) on "
          f"{episodes} held-out episodes (seeds {seed}-{seed + episodes - 1}), {video_size} px videos ...", flush=True)
    cmd = [str(Path(sys.executable).with_name("lerobot-gcvrl-eval")), f"--policy.path={policy}", *info["env_flags"],
           f"--env.render_size={video_size}", f"--episodes={episodes}", f"--seed={seed}", f"--videos={episodes}",
           f"--output_dir={out}"]
    log = out.parent / f"{out.name}.log"
    shutil.rmtree(out, ignore_errors=True)  # no videos of an earlier demo
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as f:
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=os.environ).returncode
    if rc != 0:
        tail = log.read_text(errors="replace").splitlines()[-20:]
        print(f"demo: lerobot-gcvrl-eval on {policy} failed (exit {rc}); last lines of {log}:", *tail, sep="\n",
              file=sys.stderr)
        return rc
    rate, videos = _eval_line(out)
    print(f"demo: shipped {info['env']['task']} policy: success {rate} on held-out seeds (its card: "
          f"{_rate(card['successes'], card['episodes'])}); "
          f"{len(videos)} success videos in {out / 'videos'} (full log: {log})", flush=True)
    return 0


def summary(shipped_out: Path, train_out: Path) -> int:
    print("\n==== make demo: results ====")
    got = _eval_line(shipped_out)
    if got is None:
        print("shipped policy: none evaluated (no shipped folder)")
    else:
        rate, videos = got
        print(f"shipped policy: success {rate} on held-out seeds; eval_info.json in {shipped_out}")
        for v in videos[:3]:
            print(f"  success video: {v}")
        if not videos:
            print(f"  no success in these episodes; all videos: {shipped_out / 'videos'}")
    curve = train_out / "learning_curve.png"
    evals = sorted((train_out / "eval").glob("*/eval_info.json"))
    if evals:
        last = evals[-1].parent
        got = _eval_line(last)
        rate = got[0] if got else "?"
        print(f"short training run ({train_out}): success {rate} at its last eval ({last.name}); "
              f"learning curve: {curve}")
        print(f"  its eval videos: {last / 'videos'}")
    else:
        print(f"short training run: no evals found in {train_out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("shipped")
    s.add_argument("--policy", type=Path, required=True)
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--episodes", type=int, default=10)
    s.add_argument("--video-size", type=int, default=224)
    m = sub.add_parser("summary")
    m.add_argument("--shipped-out", type=Path, required=True)
    m.add_argument("--train-out", type=Path, required=True)
    a = p.parse_args(argv)
    if a.cmd == "shipped":
        return shipped(a.policy, a.out, a.episodes, a.video_size)
    return summary(a.shipped_out, a.train_out)


if __name__ == "__main__":
    sys.exit(main())
