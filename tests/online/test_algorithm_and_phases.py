"""TDMPCAlgorithm.update on a real tiny policy and buffer, and the loop's seeding update counts and LoopState."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

import lerobot_gcvrl  # noqa: F401  (registers gcvrl_tdmpc)
from lerobot_gcvrl.errors import NonFiniteLossError
from lerobot_gcvrl.online.algorithm import TDMPCAlgorithm, TDMPCAlgorithmConfig
from lerobot_gcvrl.online.buffer import SequenceBuffer
from lerobot_gcvrl.online.configuration import OnlineConfig
from lerobot_gcvrl.online.loop import updates_due
from lerobot_gcvrl.online.loop_state import LoopState
from lerobot_gcvrl.online.mixer import BalancedMixer, DemoShareSchedule
from lerobot_gcvrl.policies.gcvrl_tdmpc.windows import WindowSpec

IMG, STATE_DIM, ACTION_DIM = 16, 30, 28
IMAGE_KEY, GOAL_KEY = "observation.images.image", "observation.images.goal"


def _policy(**overrides):
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_gcvrl.policies.gcvrl_tdmpc.configuration_gcvrl_tdmpc import GCVRLTDMPCConfig
    from lerobot_gcvrl.policies.gcvrl_tdmpc.modeling_gcvrl_tdmpc import GCVRLTDMPCPolicy

    cfg = GCVRLTDMPCConfig(
        device="cpu", push_to_hub=False, latent_dim=8, mlp_dim=32, enc_dim=16, num_channels=4, horizon=2,
        num_samples=8, num_elites=2, num_pi_trajs=2, iterations=1,
        input_features={IMAGE_KEY: PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
                        GOAL_KEY: PolicyFeature(FeatureType.VISUAL, (3, IMG, IMG)),
                        "observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}, **overrides)
    torch.manual_seed(0)
    return GCVRLTDMPCPolicy(cfg)


def _mixer(policy) -> BalancedMixer:
    rng = np.random.default_rng(0)
    buf = SequenceBuffer(40, [IMAGE_KEY], (3, IMG, IMG), STATE_DIM, ACTION_DIM)
    for _ in range(2):
        buf.add_episode({IMAGE_KEY: rng.integers(0, 255, (10, 3, IMG, IMG), dtype=np.uint8)},
                        rng.normal(size=(10, STATE_DIM)).astype(np.float32),
                        rng.uniform(-1, 1, (10, ACTION_DIM)).astype(np.float32), -np.ones(10, np.float32),
                        goal=rng.integers(0, 255, (3, IMG, IMG), dtype=np.uint8))
    return BalancedMixer(buf, None, DemoShareSchedule("none"), WindowSpec.from_policy_config(policy.config), seed=0)


def _flat(module) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_update_takes_one_clipped_gradient_step_and_moves_the_target():
    policy = _policy(update_freq=1, tau=0.5)
    mixer = _mixer(policy)
    clip, lr = 1e-3, 1.0
    algo = TDMPCAlgorithm(policy, torch.optim.SGD(policy.get_optim_params(), lr=lr),
                          TDMPCAlgorithmConfig(grad_clip_norm=clip))
    before, target_before = _flat(policy.model), _flat(policy.model_target)
    stats = algo.update(iter([mixer.sample(4)]))  # the batch carries is_demo, which the policy never sees
    after = _flat(policy.model)
    assert set(stats.losses) >= {"total", "consistency", "reward", "value", "pi"}
    assert all(np.isfinite(v) for v in stats.losses.values())
    assert stats.grad_norms["model"] > clip  # the pre-clip norm is reported ...
    step = torch.linalg.vector_norm(after - before)
    assert 0 < step <= lr * clip * (1 + 1e-4)  # ... and SGD moved the weights by exactly the clipped gradient
    assert algo.optimization_step == 1 and int(policy.num_updates) == 1
    # EMA with tau 0.5 every update: the target moved half way to the new online encoder and Q
    target_after = _flat(policy.model_target)
    online_part = torch.cat([p.detach().flatten() for m in (policy.model.encoder, policy.model.q)
                             for p in m.parameters()])
    torch.testing.assert_close(target_after, 0.5 * target_before + 0.5 * online_part)


def test_update_stops_before_the_step_on_a_non_finite_loss():
    policy = _policy()
    mixer = _mixer(policy)
    algo = TDMPCAlgorithm(policy, torch.optim.SGD(policy.get_optim_params(), lr=1.0),
                          TDMPCAlgorithmConfig.from_policy_config(policy.config))
    batch = mixer.sample(4)
    batch["next.reward"] = torch.full_like(batch["next.reward"], float("nan"))
    before = _flat(policy.model)
    with pytest.raises(NonFiniteLossError, match="non-finite loss"):
        algo.update(iter([batch]))
    assert torch.equal(_flat(policy.model), before) and algo.optimization_step == 0


def _updates_per_episode(n_episodes: int, episode_len: int, state: LoopState | None = None, **online) -> list[int]:
    run = SimpleNamespace(state=state or LoopState(), oc=OnlineConfig(**online))
    counts = []
    for _ in range(n_episodes):
        run.state.step += episode_len  # what collect_episode does
        counts.append(updates_due(run, episode_len))
    return counts


@pytest.mark.parametrize("online,expected", [
    (dict(seed_steps=12, utd=1.0), [0, 12, 6, 6]),  # nothing while seeding, seed_steps at once, then T x utd
    (dict(seed_steps=10, utd=1.0), [0, 10, 6, 6]),  # seeding ends inside episode 2: still seed_steps at once
    (dict(seed_steps=0, utd=1.0), [6, 6, 6, 6]),  # no seeding: the first episode gets its updates too
    (dict(seed_steps=6, utd=0.5), [6, 3, 3, 3]),
    (dict(seed_steps=0, utd=2.0), [12, 12, 12, 12]),
])
def test_seeding_update_counts(online, expected):
    assert _updates_per_episode(4, 6, **online) == expected


def test_a_resumed_run_does_not_repeat_the_seeding_updates():
    state = LoopState(step=12, episodes=2, seeded=True)
    assert _updates_per_episode(2, 6, state, seed_steps=12) == [6, 6]


def test_loop_state_reads_and_writes_online_state_json_unchanged():
    d = {"step": 18, "episodes": 3, "bc_done": True, "seeded": True, "updates": 18, "wall_s": 12.5,
         "next_eval": 24, "next_save": 24, "mixer_rng": {"bit_generator": "PCG64", "state": {"state": 1, "inc": 3}},
         "bc_success": 0.2}
    state = LoopState.from_dict(d)
    assert state.step == 18 and state.mixer_rng == d["mixer_rng"] and state.bc_success == 0.2
    assert list(state.to_dict().items()) == list(d.items())  # same keys, same order, same values
    fresh = LoopState.start(OnlineConfig(eval_freq=7, save_freq=11)).to_dict()
    assert fresh == {"step": 0, "episodes": 0, "bc_done": False, "seeded": False, "updates": 0, "wall_s": 0.0,
                     "next_eval": 7, "next_save": 11, "mixer_rng": None, "bc_success": None}


def test_help_explains_every_online_flag():
    """`lerobot-gcvrl-train --help` gives each --online.* flag a description (from the OnlineConfig field comments)."""
    import re
    import subprocess
    import sys
    from dataclasses import fields

    res = subprocess.run([sys.executable, "-m", "lerobot_gcvrl.scripts.train", "--help"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    section = res.stdout[res.stdout.index("OnlineConfig ['online']:"):]
    chunks = dict(re.findall(r"\n  --online\.(\w+) \S+(.*?)(?=\n  --|\n\n|\Z)", section, flags=re.S))
    names = [f.name for f in fields(OnlineConfig)]
    assert set(chunks) == set(names)
    for name in names:
        text = re.sub(r"\(default: [^)]*\)", "", chunks[name]).strip()
        assert len(text) > 15 and "---" not in text, (name, chunks[name])
