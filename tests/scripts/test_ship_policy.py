"""lerobot-gcvrl-ship-policy: ship a tiny real lerobot-gcvrl-train checkpoint, load the shipped folder in both eval
CLIs, check the card against the eval, push through LeRobot's policy push to a loopback fake hub, fail offline."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.demos.conftest import FakeHub
from tests.demos.test_push import _run as run_through_hub_shim
from tests.demos.test_push import _tree_hash
from tests.online.conftest import EPISODE_LENGTH, IMAGE_SIZE
from tests.online.test_train_loop import cli_args, run_cli

BIN = Path(sys.executable).parent
EPISODES, SEED = 3, 200_000
SHIP = [sys.executable, "-m", "lerobot_gcvrl.scripts.ship_policy"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
TRAIN_CMD = "lerobot-gcvrl-train --config_path=configs/door/d_balanced_cpu.json --seed=1 --output_dir={out}"
# One xdist worker takes this module (make test's --dist loadgroup), so its module fixtures (a tiny training run and
# the folder shipped from it) are built once, not once per worker.
pytestmark = pytest.mark.xdist_group("ship_policy")


@pytest.fixture(scope="module")
def tiny_checkpoint(tiny_door_dataset, tiny_vip, tmp_path_factory):
    """A real (tiny) lerobot-gcvrl-train run in a sweep's layout, with the sweep's job log beside it."""
    sweep = tmp_path_factory.mktemp("sweep")
    out = sweep / "runs" / "door" / "d_balanced" / "seed_1"
    out.parent.mkdir(parents=True)
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=EPISODE_LENGTH, seed_steps=0,
                           use_vip_reward=False, bc_pretrain=False, demo_schedule="none"))
    assert res.returncode == 0, res.stderr[-4000:]
    (sweep / "logs").mkdir()
    python_cmd = TRAIN_CMD.format(out=out).replace("lerobot-gcvrl-train",
                                                   f"{sys.executable} -m lerobot_gcvrl.scripts.train")
    (sweep / "logs" / "door_d_balanced_seed_1.log").write_text(
        f"\n$ nice -n 10 {python_cmd}\nFileExistsError: ...\n\n$ nice -n 10 {python_cmd}\n"
        f"\n$ nice -n 10 {python_cmd} --resume=true\n")
    return out / "checkpoints" / "last" / "pretrained_model"


def _ship(src, policies, name="door_tiny", *extra, eval_dir=None):
    eval_dir = eval_dir or policies.parent / f"eval_{name}"
    return subprocess.run(SHIP + [str(src), "--name", name, "--policies-dir", str(policies), "--eval-episodes",
                                  str(EPISODES), "--eval-batch", "2", "--eval-dir", str(eval_dir), *extra],
                          capture_output=True, text=True, timeout=600, env=ENV)


@pytest.fixture(scope="module")
def shipped(tiny_checkpoint, tmp_path_factory):
    root = tmp_path_factory.mktemp("ship")
    before = _tree_hash(tiny_checkpoint)
    r = _ship(tiny_checkpoint, root / "policies")
    assert r.returncode == 0, r.stderr[-4000:]
    assert _tree_hash(tiny_checkpoint) == before  # the checkpoint is only read
    assert "Shipped" in r.stdout and "Wilson 95 % CI" in r.stdout
    return root / "policies" / "door_tiny"


def _video_shape(path: Path) -> tuple[int, int]:
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return stream.height, stream.width


def test_wilson_interval_matches_the_readme():
    from lerobot_gcvrl.stats import wilson_interval

    assert wilson_interval(8, 20) == pytest.approx((0.2188, 0.6134), abs=1e-4)
    assert wilson_interval(14, 110) == pytest.approx((0.077, 0.202), abs=1e-3)  # README: 7.7-20.2 %
    lo, hi = wilson_interval(0, 20)
    assert lo == 0 and hi == pytest.approx(0.1611, abs=1e-4)
    assert wilson_interval(20, 20)[1] == 1.0


def test_shipped_folder_card_and_numbers(shipped):
    names = {p.name for p in shipped.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
            "policy_postprocessor.json", "README.md", "eval_info.json", "ship_info.json"} <= names
    assert any(n.startswith("policy_preprocessor_step_") and n.endswith(".safetensors") for n in names)
    assert any(n.startswith("policy_postprocessor_step_") and n.endswith(".safetensors") for n in names)
    assert not list(shipped.parent.glob(".tmp_*")) and not list(shipped.parent.glob(".old_*"))
    assert not any(n.endswith((".npz", "optimizer_state.safetensors")) for n in names)  # no training state

    info = json.loads((shipped / "ship_info.json").read_text())
    ev = json.loads((shipped / "eval_info.json").read_text())
    assert info["env"]["task"] == "door" and info["env"]["image_size"] == IMAGE_SIZE
    assert info["env_flags"] == ["--env.task=door", f"--env.image_size={IMAGE_SIZE}",
                                 f"--env.episode_length={EPISODE_LENGTH}"]
    assert info["agent_steps"] == EPISODE_LENGTH and info["seed"] == 1
    assert info["config"].startswith("(a)")  # the tiny run: no BC, no VIP, no demos, sparse reward
    # The command comes from the sweep's job log: the first start, the failed restart dropped, one resume noted.
    assert info["train_command"].startswith("lerobot-gcvrl-train --config_path=configs/door/d_balanced_cpu.json")
    assert "resumed 1x with --resume=true" in info["train_command"]
    e = info["eval"]
    assert e["episodes"] == ev["n_episodes"] == len(ev["episodes"]) == EPISODES
    assert [r["seed"] for r in ev["episodes"]] == [SEED + i for i in range(EPISODES)]
    assert e["successes"] == sum(r["success"] for r in ev["episodes"])
    assert e["success_rate"] == pytest.approx(ev["success_rate"])
    from lerobot_gcvrl.stats import wilson_interval

    assert e["wilson_ci95"] == pytest.approx(list(wilson_interval(e["successes"], EPISODES)))

    card = (shipped / "README.md").read_text()
    assert card.startswith("---\n") and "library_name: lerobot" in card and "pipeline_tag: robotics" in card
    pct = f"{100 * e['success_rate']:.1f}".rstrip("0").rstrip(".")
    lo, hi = (f"{100 * x:.1f}".rstrip("0").rstrip(".") for x in e["wilson_ci95"])
    assert f"**Success: {pct} % ({e['successes']}/{EPISODES} held-out episodes, Wilson 95 % CI {lo}-{hi} %)**" in card
    for text in ("| task | door", f"| agent steps | {EPISODE_LENGTH} |", "| training seed | 1 |",
                 f"seeds {SEED}-{SEED + EPISODES - 1}", info["eval_date"], info["eval_machine"],
                 "lerobot-gcvrl-train --config_path=configs/door/d_balanced_cpu.json",
                 "lerobot-gcvrl-eval --policy.path=policies/door_tiny", "lerobot-eval --policy.path=policies/door_tiny"):
        assert text in card, text
    assert all(f"\n| {SEED + i} | " in card for i in range(EPISODES))  # one row per episode

    # Eval videos (--videos defaults to all episodes) at >= 224 px, outside the shipped folder.
    videos = sorted(Path(e["videos_dir"]).glob("eval_episode_*_*.mp4"))
    assert len(videos) == EPISODES
    assert _video_shape(videos[0]) == (224, 448)  # policy view | goal image, rendered at 224 from the 32 px run


def test_shipped_folder_runs_in_gcvrl_eval(shipped, tmp_path):
    info = json.loads((shipped / "ship_info.json").read_text())
    out = tmp_path / "eval"
    r = subprocess.run([str(BIN / "lerobot-gcvrl-eval"), f"--policy.path={shipped}", *info["env_flags"],
                        "--env.render_size=224", f"--episodes={EPISODES}", f"--seed={SEED}", "--videos=1",
                        f"--output_dir={out}"], capture_output=True, text=True, timeout=600, env=ENV)
    assert r.returncode == 0, r.stderr[-4000:]
    ev = json.loads((out / "eval_info.json").read_text())
    assert [e["seed"] for e in ev["episodes"]] == [SEED + i for i in range(EPISODES)]
    assert ev["success_rate"] == pytest.approx(info["eval"]["success_rate"])  # the card's rate (0/3 at this size)
    assert _video_shape(next((out / "videos").glob("eval_episode_0_*.mp4"))) == (224, 448)


def test_shipped_folder_runs_in_lerobot_eval(shipped, tmp_path):
    info = json.loads((shipped / "ship_info.json").read_text())
    out = tmp_path / "lerobot_eval"
    r = subprocess.run([str(BIN / "lerobot-eval"), f"--policy.path={shipped}", "--env.type=gcvrl_adroit",
                        *info["env_flags"], "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={out}"],
                       capture_output=True, text=True, timeout=600, env=ENV)
    assert r.returncode == 0, r.stderr[-4000:]
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    # one full episode of our env through LeRobot's rollout: the tiny (a) policy never opens the door (0/3 in the
    # card too), so each step's sparse reward is -1
    assert overall["n_episodes"] == 1 and overall["pc_success"] == 0.0
    assert overall["avg_sum_reward"] == pytest.approx(-EPISODE_LENGTH)


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_reship_with_force_gives_the_same_numbers(shipped, tiny_checkpoint):
    """Same seeds, torch seeded: shipping again reproduces the card's per-episode numbers; --force replaces."""
    first = json.loads((shipped / "eval_info.json").read_text())["episodes"]
    assert _ship(tiny_checkpoint, shipped.parent).returncode == 1  # exists, no --force
    r = _ship(tiny_checkpoint, shipped.parent, "door_tiny", "--force", "--videos", "0")
    assert r.returncode == 0, r.stderr[-4000:]
    again = json.loads((shipped / "eval_info.json").read_text())["episodes"]
    keys = ("seed", "success", "return", "first_success_step", "dense_return", "final_door_hinge")
    assert [{k: e[k] for k in keys} for e in again] == [{k: e[k] for k in keys} for e in first]
    assert not list(shipped.parent.glob(".tmp_*")) and not list(shipped.parent.glob(".old_*"))


class ModelHub(FakeHub):
    """The dataset tests' loopback hub, answering create_repo with the requested model repo's URL (huggingface_hub
    takes the repo id LeRobot uploads to from that answer)."""

    def __init__(self):
        super().__init__()
        hub, base = self, self.server.RequestHandlerClass

        class Handler(base):
            def _reply(self, status, body):
                if status == 200 and self.path.split("?")[0] == "/api/repos/create":
                    req = json.loads(next(q["body"] for q in reversed(hub.requests)
                                          if q["path"].startswith("/api/repos/create")))
                    repo = "/".join(x for x in (req.get("organization"), req["name"]) if x)
                    body = {"url": f"{hub.url}/{repo}", "name": req["name"]}
                return super()._reply(status, body)

        self.server.RequestHandlerClass = Handler


def test_push_uses_lerobot_policy_push(shipped, tmp_path):
    hub = ModelHub()
    try:
        before = _tree_hash(shipped)
        r = run_through_hub_shim(["--cli", "lerobot_gcvrl.scripts.ship_policy", str(shipped), "--push-to-hub",
                                  "--repo-id", "tester/door_tiny", "--private"], hub.url, tmp_path)
        assert r.returncode == 0, r.stderr[-4000:]
        assert "Pushed" in r.stdout and "tester/door_tiny" in r.stdout
        create = next(q for q in hub.requests if q["path"].startswith("/api/repos/create"))
        assert b'"visibility":"private"' in create["body"]
        commits = [q["path"] for q in hub.requests if q["method"] == "POST" and "/commit/" in q["path"]]
        assert commits and all(p.startswith("/api/models/tester/door_tiny/commit/") for p in commits)
        files = set(hub.committed_files())
        assert {"config.json", "model.safetensors", "train_config.json", "README.md", "policy_preprocessor.json",
                "policy_postprocessor.json"} <= files
        assert any(f.startswith("policy_preprocessor_step_") and f.endswith(".safetensors") for f in files)
        card = hub.file_content("README.md").decode()
        assert "library_name: lerobot" in card and "**Success:" in card and "Per-episode results" in card
        assert json.loads(hub.file_content("config.json"))["type"] == "gcvrl_tdmpc"
        from safetensors.torch import load, load_file

        pushed, local = load(hub.file_content("model.safetensors")), load_file(shipped / "model.safetensors")
        assert pushed.keys() == local.keys() and all((pushed[k] == local[k]).all() for k in local)
        writes = [q for q in hub.requests if q["method"] == "POST" and "/commit/" in q["path"]]
        assert all(q["auth"] == "Bearer hf_fake_token_for_tests" for q in writes)
        assert _tree_hash(shipped) == before
    finally:
        hub.close()


def _main_in_process(monkeypatch, offline: bool, *args) -> int:
    from huggingface_hub import constants

    from lerobot_gcvrl.scripts.ship_policy import main

    monkeypatch.setattr(constants, "ENDPOINT", "http://127.0.0.1:9")
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", offline)
    monkeypatch.setenv("HF_TOKEN", "hf_fake_token_for_tests")
    return main([str(a) for a in args])


def test_push_offline_is_one_error_and_writes_nothing(shipped, tiny_checkpoint, tmp_path, monkeypatch, capsys):
    before = _tree_hash(shipped)
    assert _main_in_process(monkeypatch, True, shipped, "--push-to-hub", "--repo-id", "tester/door_tiny") == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "HF_HUB_OFFLINE" in err, err
    assert _tree_hash(shipped) == before
    # Ship + push offline: refused before anything is copied or evaluated.
    policies = tmp_path / "policies"
    assert _main_in_process(monkeypatch, True, tiny_checkpoint, "--name", "door_x", "--policies-dir", policies,
                            "--push-to-hub", "--repo-id", "tester/door_x") == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "HF_HUB_OFFLINE" in err and "Nothing was shipped" in err, err
    assert not policies.exists()
    # Online flag but no hub at that address: one error too.
    assert _main_in_process(monkeypatch, False, shipped, "--push-to-hub", "--repo-id", "tester/door_tiny") == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "cannot be reached" in err, err


def test_bad_inputs_are_one_error(tiny_checkpoint, tmp_path, monkeypatch, capsys):
    policies = tmp_path / "policies"
    cases = [
        ((tmp_path, "--name", "x", "--policies-dir", policies), "not a lerobot-gcvrl-train pretrained_model"),
        ((tiny_checkpoint, "--name", "../x", "--policies-dir", policies), "--name must be"),
        ((tiny_checkpoint, "--policies-dir", policies), "Give --name"),
        ((tiny_checkpoint, "--name", "x", "--push-to-hub"), "--repo-id"),
    ]
    for args, expect in cases:
        assert _main_in_process(monkeypatch, False, *args) == 1
        err = capsys.readouterr().err
        assert err.count("error:") == 1 and expect in err, (args, err)
    assert not policies.exists()


def test_failure_mid_ship_leaves_no_folder_and_keeps_the_old_one(tiny_checkpoint, tmp_path, monkeypatch):
    from lerobot_gcvrl.shipping import folder, ship

    def broken_eval(*a, **k):
        raise RuntimeError("simulated crash during the eval")

    monkeypatch.setattr(folder, "evaluate_folder", broken_eval)
    policies = tmp_path / "policies"
    with pytest.raises(RuntimeError, match="simulated"):
        ship(tiny_checkpoint, "door_x", policies, 2, SEED, tmp_path / "ev", 0, 224, 2, force=False)
    assert list(policies.iterdir()) == []
    old = policies / "door_x"
    old.mkdir()
    (old / "README.md").write_text("previous card")
    with pytest.raises(RuntimeError, match="simulated"):
        ship(tiny_checkpoint, "door_x", policies, 2, SEED, tmp_path / "ev", 0, 224, 2, force=True)
    assert [p.name for p in policies.iterdir()] == ["door_x"] and (old / "README.md").read_text() == "previous card"


def test_also_fp32_evaluates_the_same_seeds_again_where_bf16_is_native(tiny_checkpoint, tmp_path):
    """--also-fp32 on a bf16-autocast policy: where this CPU runs bf16 natively the card tables a second, fp32 eval
    of the same seeds (what CPUs without bf16 compute); elsewhere the eval already was fp32 and it says so."""
    import shutil

    from lerobot_gcvrl.policies.gcvrl_tdmpc.precision import bf16_runs_natively

    src = tmp_path / "bf16_checkpoint"
    shutil.copytree(tiny_checkpoint, src)
    cfg = json.loads((src / "config.json").read_text())
    (src / "config.json").write_text(json.dumps({**cfg, "bf16_autocast": True}))
    r = _ship(src, tmp_path / "policies", "door_bf16", "--also-fp32", "--videos", "0")
    assert r.returncode == 0, r.stderr[-4000:]
    shipped = tmp_path / "policies" / "door_bf16"
    info = json.loads((shipped / "ship_info.json").read_text())
    card = (shipped / "README.md").read_text()
    if bf16_runs_natively("cpu"):
        assert info["eval"]["precision"] == "bf16" and "| precision | bf16 autocast, native" in card
        (other,) = info["other_evals"]
        assert other["precision"] == "fp32" and other["episodes"] == EPISODES
        assert sorted(other["successes_per_seed"]) == [str(SEED + i) for i in range(EPISODES)]
        assert "## The same seeds in another precision" in card and "--also-fp32" in card
        assert f"| fp32 | {info['eval_machine']} | {other['successes']}/{EPISODES} (" in card
    else:
        assert info["eval"]["precision"] == "fp32" and info["other_evals"] == []
        assert "already ran fp32 on this machine" in r.stdout and "another precision" not in card


def test_a_second_eval_counts_the_episodes_only_one_of_the_two_solved():
    from lerobot_gcvrl.shipping.card import other_eval, other_evals_section

    def result(successes, precision):
        return {"precision": precision, "avg_return": 0.0,
                "episodes": [{"seed": SEED + i, "success": s} for i, s in enumerate(successes)]}

    main = result([1, 1, 0, 0], "bf16")
    o = other_eval(result([1, 0, 1, 1], "fp32"), main, "a 2-core EPYC")
    assert (o["successes"], o["episodes"], o["success_rate"]) == (3, 4, 0.75)
    assert o["only_here"] == [SEED + 2, SEED + 3] and o["only_main"] == [SEED + 1]
    info = {"eval": {"precision": "bf16", "successes": 2, "episodes": 4, "wilson_ci95": [0.15, 0.85]},
            "eval_machine": "a 2-core EPYC", "other_evals": [o]}
    section = other_evals_section(info)
    assert "| bf16 (above) | a 2-core EPYC | 2/4 (15-85 %) | – | – |" in section
    assert "| fp32 | a 2-core EPYC | 3/4 (" in section and section.rstrip().endswith("| 2 | 1 |")
    assert other_evals_section({**info, "other_evals": []}) == ""


def test_success_strip_from_a_video(tmp_path):
    import numpy as np
    from PIL import Image

    from lerobot_gcvrl.shipping.strip import success_strip
    from lerobot_gcvrl.video import write_mp4

    frames = [np.full((224, 448, 3), 10 * i, np.uint8) for i in range(20)]
    strip = success_strip(write_mp4(tmp_path / "ep_success.mp4", frames, fps=25), tmp_path / "strip.jpg")
    with Image.open(strip) as img:
        assert img.size == (7 * 160, 160)  # 6 frames of the policy view + the goal image, 160 px high


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_make_demo_report(shipped, tmp_path):
    """`make demo`'s first step on a shipped folder, and its one line when there is none."""
    report = [sys.executable, "-m", "lerobot_gcvrl.scripts.demo_report"]
    out = tmp_path / "demo_shipped"
    r = subprocess.run(report + ["shipped", "--policy", str(shipped), "--out", str(out), "--episodes", "1"],
                       capture_output=True, text=True, timeout=600, env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]
    assert "success 0 % (0/1) on held-out seeds" in r.stdout
    assert _video_shape(next((out / "videos").glob("eval_episode_0_*.mp4"))) == (224, 448)
    r = subprocess.run(report + ["shipped", "--policy", str(tmp_path / "door_d_balanced"), "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert r.returncode == 0 and r.stdout.count("\n") == 1 and "no shipped policy" in r.stdout
    r = subprocess.run(report + ["summary", "--shipped-out", str(out), "--train-out", str(tmp_path / "none")],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert r.returncode == 0 and "shipped policy: success 0 % (0/1)" in r.stdout


SHIPPED = sorted(p.parent for p in (Path(__file__).resolve().parents[2] / "policies").glob("*/model.safetensors"))


@pytest.mark.slow  # a long CLI run: `make test-all`
@pytest.mark.skipif(not SHIPPED, reason="no policy shipped yet")
@pytest.mark.parametrize("policy_dir", SHIPPED, ids=[p.name for p in SHIPPED])
def test_each_shipped_policy_runs_in_both_eval_clis(tmp_path, policy_dir):
    """policies/<name> (real training runs, e.g. door_d_balanced): its card agrees with its eval, and it loads and
    acts in lerobot-gcvrl-eval (on one seed where its own eval succeeded, at the card's settings) and in lerobot-eval."""
    info = json.loads((policy_dir / "ship_info.json").read_text())
    ev = json.loads((policy_dir / "eval_info.json").read_text())
    wins = [e["seed"] for e in ev["episodes"] if e["success"]]
    assert info["eval"]["success_rate"] == pytest.approx(len(wins) / len(ev["episodes"])) and wins
    assert f"{round(100 * len(wins) / len(ev['episodes']))} % ({len(wins)}/{len(ev['episodes'])}" in \
        (policy_dir / "README.md").read_text()
    out = tmp_path / "eval"
    r = subprocess.run([str(BIN / "lerobot-gcvrl-eval"), f"--policy.path={policy_dir}", *info["env_flags"],
                        "--episodes=1", f"--seed={wins[0]}", "--videos=0", f"--output_dir={out}"],
                       capture_output=True, text=True, timeout=600, env=ENV)
    assert r.returncode == 0, r.stderr[-4000:]
    one = json.loads((out / "eval_info.json").read_text())["episodes"][0]
    # one episode alone plans with other random draws than inside the card's batched eval, so its outcome is not
    # the card's; it must run the full episode on the requested seed
    assert one["seed"] == wins[0] and one["length"] == info["env"]["episode_length"]
    out = tmp_path / "lerobot_eval"
    r = subprocess.run([str(BIN / "lerobot-eval"), f"--policy.path={policy_dir}", "--env.type=gcvrl_adroit",
                        *info["env_flags"], "--env.episode_length=10", "--eval.n_episodes=1", "--eval.batch_size=1",
                        f"--output_dir={out}"], capture_output=True, text=True, timeout=600, env=ENV)
    assert r.returncode == 0, r.stderr[-4000:]
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1
