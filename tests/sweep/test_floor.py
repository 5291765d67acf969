"""The zero-action floor: measured on the real simulator with the runs' own eval settings, then drawn and tabled by
gather, and used by the "sparse TD-MPC fails" verdict."""

import json

import pytest

from lerobot_gcvrl.sweep.floor import (eval_settings, floor_on_eval_seeds, floor_overall, load_floor, measure_floor,
                                       write_floor)
from lerobot_gcvrl.sweep.gather import findings, load_results, plot_fig3, write_table


def test_the_zero_action_solves_pen_eval_seed_7_and_no_door_seed(tmp_path):
    """Pen's target orientation is drawn at reset: on eval seed 100007 it lies within MoDem's success cone of the
    resting pen, so a pen eval of the runs' 10 seeds reads 10 % for a policy that does nothing (measured
    2026-12-20: 9 % over 100 seeds). The door stays shut."""
    env_cfg, seed, episodes = eval_settings("pen")
    assert (env_cfg.task, seed, episodes) == ("pen", 100_000, 10)  # what configs/pen/*_cpu.json evaluate on
    floors = measure_floor(["pen"], episodes=8)
    assert floors["pen"]["successes"] == [0] * 7 + [1]
    assert floors["pen"]["eval_episodes"] == 10 and floor_on_eval_seeds(floors["pen"]) == pytest.approx(12.5)
    assert measure_floor(["door"], episodes=1)["door"]["successes"] == [0]
    # A grid that evaluates 20 episodes (the door-50K grid's override) tables the floor of its first 20 seeds.
    door = measure_floor(["door"], episodes=1, eval_episodes=20)["door"]
    assert door["eval_episodes"] == 20 and door["successes"] == [0]
    with pytest.raises(ValueError, match="eval_episodes must be >= 1"):
        measure_floor(["door"], episodes=1, eval_episodes=0)


def test_floor_file_merges_tasks_and_a_broken_one_says_how_to_fix_it(tmp_path):
    write_floor(tmp_path, {"pen": {"seed": 100_000, "eval_episodes": 2, "successes": [0, 1, 1, 0]}})
    write_floor(tmp_path, {"door": {"seed": 100_000, "eval_episodes": 2, "successes": [0, 0]}})
    floors = load_floor(tmp_path)
    assert set(floors) == {"pen", "door"}
    assert floor_on_eval_seeds(floors["pen"]) == 50 and floor_overall(floors["pen"]) == 50
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temp file, none left behind
    (tmp_path / "floor.json").write_text("{not json")
    with pytest.raises(ValueError, match="rerun `lerobot-gcvrl-sweep floor`"):
        load_floor(tmp_path)
    assert load_floor(tmp_path / "nowhere") == {}


def _cell(root, task, config, successes, seed=1):
    d = root / task / config
    d.mkdir(parents=True, exist_ok=True)
    rows = "".join(f"{1000 * (i + 1)},{s / 100}\n" for i, s in enumerate(successes))
    (d / f"seed_{seed}.csv").write_text("step,success_rate\n" + rows)
    (d / f"seed_{seed}.json").write_text(json.dumps({"status": "done"}))


def test_gather_tables_and_draws_the_floor_and_sparse_fails_is_judged_against_it(tmp_path, monkeypatch):
    # Pen (a) ends at 10 %: what the zero action scores on the same seeds, so it has learnt nothing measurable.
    for seed in (1, 2):
        _cell(tmp_path, "pen", "a_sparse", [0, 10, 10, 10], seed)
        _cell(tmp_path, "pen", "b_bc", [20, 40, 50, 40], seed)
    results = load_results(tmp_path)
    budgets = {"pen": 4000}
    no_floor = write_table(results, budgets, tmp_path / "README.md").read_text()
    assert "| sparse TD-MPC (a) fails | not reproduced |" in no_floor  # 10 % read as learning without the floor
    assert "floor:" not in no_floor
    floors = {"pen": {"seed": 100_000, "eval_episodes": 10, "successes": [0] * 7 + [1, 0, 0] + [0] * 89 + [1]}}
    table = write_table(results, budgets, tmp_path / "README.md", floors=floors).read_text()
    assert "| pen | floor: the zero action, nothing learnt | – | 10 | 10 | 10 | 10 | – |" in table
    assert "| sparse TD-MPC (a) fails | reproduced | " in table
    assert "pen a 10 ± 0 % (n=2) (zero-action floor 10 %)" in table
    assert "eval seeds (over 100 seeds from 100000: pen 2 %; floor.json)" in table
    assert "nothing learnt is measurable yet: pen (a)." in table  # (b) ends 30 points above it
    verdicts = dict((f, v) for f, v, _, _ in findings({}, {"pen": 10.0}))
    assert verdicts["sparse TD-MPC (a) fails"] == "not yet measurable"

    import lerobot_gcvrl.sweep.gather as gather_mod

    figs = []
    monkeypatch.setattr(gather_mod, "save_figure", lambda fig, out_png: figs.append(fig) or out_png)
    plot_fig3(results, tmp_path / "fig3.png", budgets=budgets, floors=floors)
    fig = figs[0]
    pen_ax = next(ax for ax in fig.axes if ax.get_title() == "pen")
    floor_line = next(ln for ln in pen_ax.get_lines() if ln.get_label().startswith("zero action"))
    assert list(floor_line.get_ydata()) == [10, 10]
