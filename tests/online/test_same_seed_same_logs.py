"""Same seed -> same logs: a tiny real run (BC, seeding, TD-MPC, evals, checkpoints, then a resume from the
checkpoint) must write the train/eval logs and online_state.json of the reference in data/same_seed_reference.json,
which the loop wrote before it was split into named phases (issue 13). Timings are left out; everything else (returns,
successes, demo shares, update counts, every loss, eval results, the loop state and the mixer's RNG) must match.

Regenerate (only after a deliberate change of behaviour): GCVRL_WRITE_REFERENCE=1 pytest this file.

Floats match to 1e-5 on the kind of CPU the reference was written on (its torch CPU capability is stored with it).
Elsewhere the kernels round differently (an AVX2-only AMD EPYC: VIP returns 0.2 % and losses 0.01-3 % apart, the small pi loss 7 %, every
step, return, success, update count and RNG state still identical), so floats get 10 % (abs 5e-3) there and the
rest stays exact.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest

from lerobot_gcvrl.machine import has_amx
from tests.online.conftest import EPISODE_LENGTH
from tests.online.test_train_loop import cli_args, run_cli

REFERENCE = Path(__file__).parent / "data" / "same_seed_reference.json"
TIMING = {"wall_s"}
STATE_KEYS = {"step", "episodes", "bc_done", "seeded", "updates", "wall_s", "next_eval", "next_save", "mixer_rng",
              "bc_success"}


def _rows(path: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING and not k.startswith("s_")}
            for r in csv.DictReader(open(path))]


def _state(out: Path) -> dict:
    state = json.loads((out / "checkpoints" / "last" / "training_state" / "online_state.json").read_text())
    assert set(state) == STATE_KEYS  # the checkpoint format older runs resume from
    return {k: v for k, v in state.items() if k not in TIMING}


def _machine() -> dict:
    import torch

    return {"cpu_capability": torch.backends.cpu.get_cpu_capability(), "amx": has_amx()}


def _assert_same(got, want, where: str, rel: float = 1e-5, abs_: float = 1e-6) -> None:
    if isinstance(want, dict):
        assert set(got) == set(want), where
        for k in want:
            _assert_same(got[k], want[k], f"{where}.{k}", rel, abs_)
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _assert_same(g, w, f"{where}[{i}]", rel, abs_)
    elif isinstance(want, (int, bool)) or (isinstance(want, str) and want.lstrip("-").isdigit()):
        assert got == want, where  # steps, counts, returns of whole episodes, RNG words: exact everywhere
    elif isinstance(want, str) and want not in ("", "True", "False"):
        try:
            w = float(want)
        except ValueError:
            assert got == want, where
            return
        assert float(got) == pytest.approx(w, rel=rel, abs=abs_), where
    else:
        assert got == want, where


@pytest.mark.slow  # a long CLI run: `make test-all`
def test_same_seed_gives_the_reference_logs(tiny_door_dataset, tiny_vip, tmp_path):
    out = tmp_path / "run"
    first = 3 * EPISODE_LENGTH
    res = run_cli(cli_args(tiny_door_dataset, out, tiny_vip, agent_steps=first, seed_steps=EPISODE_LENGTH,
                           bc_steps=3, eval_freq=2 * EPISODE_LENGTH, save_freq=2 * EPISODE_LENGTH,
                           demo_share_steps=20))
    assert res.returncode == 0, res.stderr[-4000:]
    got = {"first": {"train": _rows(out / "train_log.csv"), "eval": _rows(out / "eval_log.csv"),
                     "state": _state(out)}}
    # Resume from the last checkpoint (step 18) for two more episodes.
    last = out / "checkpoints" / "last"
    res = run_cli([f"--config_path={last}/pretrained_model/train_config.json", "--resume=true",
                   f"--online.agent_steps={first + 2 * EPISODE_LENGTH}"])
    assert res.returncode == 0, res.stderr[-4000:]
    got["resumed"] = {"train": _rows(out / "train_log.csv"), "eval": _rows(out / "eval_log.csv"),
                      "state": _state(out)}
    if os.environ.get("GCVRL_WRITE_REFERENCE") == "1":
        REFERENCE.write_text(json.dumps({**got, "machine": _machine()}, indent=1))
        pytest.skip(f"wrote {REFERENCE}")
    want = json.loads(REFERENCE.read_text())
    same_kind = want.pop("machine") == _machine()
    _assert_same(got, want, "logs", *((1e-5, 1e-6) if same_kind else (0.1, 5e-3)))
    # The run did what the reference says it did (so the reference itself is not an empty run).
    assert [r["phase"] for r in got["first"]["train"]] == ["seed", "tdmpc", "tdmpc"]
    assert int(got["resumed"]["state"]["step"]) == first + 2 * EPISODE_LENGTH
