import json
import time

import numpy as np
import pytest
import torch
import yaml

from lerobot_gcvrl.errors import VIPWeightsUnavailableError
from lerobot_gcvrl.rewards import vip_model
from lerobot_gcvrl.rewards.vip_model import (
    VIPEncoder,
    VIPEncoderConfig,
    load_vip_encoder,
    save_official_format,
    save_vip_encoder,
)

class NotWeights:  # an arbitrary pickled object: weights_only loading must refuse it
    pass


UNRESOLVABLE = "https://vip-weights.invalid/models/rl/vip/model.pt"


@pytest.fixture(scope="module")
def official50(tmp_path_factory):
    """Random ResNet-50 VIP weights written in the released format (model.pt {'vip': DataParallel dict} + config.yaml)."""
    torch.manual_seed(0)
    enc = VIPEncoder().eval()
    folder = tmp_path_factory.mktemp("vip_official")
    save_official_format(enc, folder)
    return enc, folder


@pytest.fixture(scope="module")
def official18(tmp_path_factory):
    torch.manual_seed(1)
    enc = VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=64)).eval()
    folder = tmp_path_factory.mktemp("vip_official18")
    save_official_format(enc, folder)
    return enc, folder


@pytest.fixture
def isolated_caches(tmp_path, monkeypatch):
    """Empty torch.hub, ~/.vip and HF caches so no test sees real weights or writes outside tmp."""
    import huggingface_hub.constants

    monkeypatch.setattr(torch.hub, "_hub_dir", str(tmp_path / "torch_hub"))
    monkeypatch.setattr(vip_model, "VIP_HOME_CACHE", tmp_path / "home_vip")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path / "hf_cache"))
    return tmp_path


def _same(a: VIPEncoder, b: VIPEncoder, size=64):
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    frames = np.random.default_rng(0).integers(0, 256, (2, size, size, 3)).astype(np.uint8)
    torch.testing.assert_close(a.embed(frames), b.embed(frames))


def test_official_format_layout(official50):
    enc, folder = official50
    payload = torch.load(folder / "model.pt", weights_only=True)
    assert list(payload) == ["vip"]
    assert all(k.startswith("module.convnet.") for k in payload["vip"])
    assert payload["vip"]["module.convnet.fc.weight"].shape == (1024, 2048)
    assert yaml.safe_load((folder / "config.yaml").read_text())["agent"]["size"] == 50
    assert enc.embed(np.zeros((1, 224, 224, 3), np.uint8)).shape == (1, 1024)


def test_load_official_from_file_and_folder(official50):
    enc, folder = official50
    _same(enc, load_vip_encoder(folder / "model.pt"))
    _same(enc, load_vip_encoder(str(folder)))


def test_load_official_via_torch_hub_cache_and_vip_home(official18, isolated_caches, monkeypatch):
    enc, folder = official18
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")  # a cached file must load with no network at all
    cache = vip_model._hub_cache_dir()
    cache.mkdir(parents=True)
    for name in ("model.pt", "config.yaml"):
        (cache / name).write_bytes((folder / name).read_bytes())
    loaded = load_vip_encoder("official", url=UNRESOLVABLE)
    assert loaded.config.size == 18 and loaded.config.hidden_dim == 64
    _same(enc, loaded)
    for name in ("model.pt", "config.yaml"):
        (cache / name).unlink()
    vip_model.VIP_HOME_CACHE.mkdir(parents=True)
    for name in ("model.pt", "config.yaml"):
        (vip_model.VIP_HOME_CACHE / name).write_bytes((folder / name).read_bytes())
    _same(enc, load_vip_encoder("resnet50", url=UNRESOLVABLE))


def _fake_hf_cache(cache_root, repo_id, files: dict):
    commit = "0" * 40
    repo_dir = cache_root / f"models--{repo_id.replace('/', '--')}"
    (repo_dir / "refs").mkdir(parents=True)
    (repo_dir / "refs" / "main").write_text(commit)
    snap = repo_dir / "snapshots" / commit
    snap.mkdir(parents=True)
    for name, data in files.items():
        (snap / name).write_bytes(data)


def test_load_from_hub_repo_id_cache_offline(official18, isolated_caches, monkeypatch, tmp_path):
    enc, folder = official18
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    _fake_hf_cache(tmp_path / "hf_cache", "someone/vip-resnet", {n: (folder / n).read_bytes() for n in ("model.pt", "config.yaml")})
    _same(enc, load_vip_encoder("someone/vip-resnet"))
    # The in-domain format from the hub too.
    indomain = tmp_path / "indomain"
    save_vip_encoder(enc, indomain)
    _fake_hf_cache(tmp_path / "hf_cache", "someone/vip-door", {n: (indomain / n).read_bytes() for n in ("model.safetensors", "config.json")})
    _same(enc, load_vip_encoder("someone/vip-door"))


def test_safetensors_round_trip(tmp_path):
    torch.manual_seed(2)
    enc = VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=32, input_size=48, resize_ratio=1.0, extra={"note": "x"}))
    save_vip_encoder(enc, tmp_path / "ckpt")
    loaded = load_vip_encoder(tmp_path / "ckpt")
    assert loaded.config.input_size == 48 and loaded.config.resize_ratio == 1.0 and loaded.config.extra == {"note": "x"}
    _same(enc, loaded, size=48)
    _same(enc, load_vip_encoder(tmp_path / "ckpt" / "model.safetensors"), size=48)


def test_small_conv_backbone_round_trips_and_stays_out_of_the_release_format(tmp_path):
    torch.manual_seed(3)
    enc = VIPEncoder(VIPEncoderConfig(backbone="conv", hidden_dim=16, input_size=64, resize_ratio=1.0))
    assert enc.name == "conv" and sum(p.numel() for p in enc.parameters()) < 0.2 * sum(
        p.numel() for p in VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=16)).parameters())
    save_vip_encoder(enc, tmp_path / "conv")
    loaded = load_vip_encoder(tmp_path / "conv")
    assert loaded.config.backbone == "conv"
    _same(enc, loaded)
    with pytest.raises(ValueError, match="release format holds ResNets"):
        save_official_format(enc, tmp_path / "official")
    with pytest.raises(ValueError, match="backbone must be one of"):
        VIPEncoderConfig(backbone="vit")
    # an in-domain ResNet checkpoint written before the backbone field existed still loads as a ResNet
    old = VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=16, input_size=64, resize_ratio=1.0))
    save_vip_encoder(old, tmp_path / "old")
    cfg = json.loads((tmp_path / "old" / "config.json").read_text())
    del cfg["backbone"]
    (tmp_path / "old" / "config.json").write_text(json.dumps(cfg))
    assert load_vip_encoder(tmp_path / "old").config.backbone == "resnet"


def test_offline_mode_gives_one_clear_error(isolated_caches, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(VIPWeightsUnavailableError, match="pass the local path") as info:
        load_vip_encoder("official")
    assert "load_vip_encoder('/path/to/vip/model.pt')" in str(info.value)
    with pytest.raises(VIPWeightsUnavailableError, match="pass the local path"):
        load_vip_encoder("someone/not-cached")


def test_unreachable_url_fails_fast_with_the_local_path_option(isolated_caches, monkeypatch):
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("LEROBOT_GCVRL_OFFLINE", raising=False)
    t0 = time.perf_counter()
    with pytest.raises(VIPWeightsUnavailableError, match="local path"):
        load_vip_encoder("official", url=UNRESOLVABLE, timeout_s=2.0)
    assert time.perf_counter() - t0 < 20


def test_bad_checkpoints_are_clear_errors(tmp_path):
    torch.save({"state_dict": {}}, tmp_path / "wrong.pt")
    with pytest.raises(ValueError, match="key 'vip'"):
        load_vip_encoder(tmp_path / "wrong.pt")
    torch.save({"vip": {"module.convnet.fc.weight": torch.zeros(3, 3)}}, tmp_path / "partial.pt")
    with pytest.raises(ValueError, match="missing"):
        load_vip_encoder(tmp_path / "partial.pt")

    torch.save({"vip": NotWeights()}, tmp_path / "pickle.pt")
    with pytest.raises(ValueError, match="weights_only"):
        load_vip_encoder(tmp_path / "pickle.pt")
    with pytest.raises(FileNotFoundError):
        load_vip_encoder(tmp_path / "nothing_here.pt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="neither"):
        load_vip_encoder(tmp_path / "empty")
    with pytest.raises(ValueError, match="backbone size"):
        VIPEncoderConfig(size=101)


def test_embed_batches_under_inference_mode():
    torch.manual_seed(0)
    enc = VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=16, input_size=32))
    calls = []
    enc.convnet.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    frames = np.random.default_rng(0).integers(0, 256, (10, 32, 32, 3)).astype(np.uint8)
    emb = enc.embed(frames, batch_size=4)
    assert calls == [4, 4, 2]
    assert emb.shape == (10, 16) and emb.is_inference()
    torch.testing.assert_close(emb[:4], enc.embed(frames[:4]))


def test_random_init_sources():
    r50 = load_vip_encoder("random50")
    assert r50.config.size == 50 and r50.config.input_size == 224 and not r50.training
    small = load_vip_encoder("random18@64")
    assert small.config.size == 18 and small.config.input_size == 64 and small.config.resize_ratio == 1.0
    assert small.embed(np.zeros((2, 224, 224, 3), np.uint8)).shape == (2, 1024)


def test_ensemble_pools_member_distances_and_round_trips(tmp_path):
    from lerobot_gcvrl.rewards.vip_model import VIPEnsemble, save_vip_ensemble
    from lerobot_gcvrl.rewards.vip_reward import VIPReward

    torch.manual_seed(3)
    members = [VIPEncoder(VIPEncoderConfig(size=18, hidden_dim=16, input_size=32, resize_ratio=1.0)) for _ in range(3)]
    for i, m in enumerate(members):
        save_vip_encoder(m, tmp_path / "ens" / f"seed_{i}")
    save_vip_ensemble(tmp_path / "ens", [tmp_path / "ens" / f"seed_{i}" for i in range(3)])
    spec = (tmp_path / "ens" / "ensemble.json").read_text()
    assert "seed_0" in spec and str(tmp_path) not in spec  # members inside the folder are stored relative
    loaded = load_vip_encoder(tmp_path / "ens")
    assert isinstance(loaded, VIPEnsemble) and len(loaded.members) == 3
    frames = np.random.default_rng(0).integers(0, 256, (6, 40, 40, 3), dtype=np.uint8)
    goal = frames[-1]
    # V of the ensemble = -sqrt(mean over members of each member's squared distance to the goal)
    d2 = np.stack([VIPReward(m).values(frames, goal) ** 2 for m in members])
    np.testing.assert_allclose(VIPReward(loaded).values(frames, goal), -np.sqrt(d2.mean(0)), rtol=1e-4, atol=1e-5)
    # moving the folder keeps it loadable (relative member paths)
    (tmp_path / "ens").rename(tmp_path / "moved")
    assert len(load_vip_encoder(tmp_path / "moved").members) == 3
    import shutil

    shutil.rmtree(tmp_path / "moved" / "seed_1")
    with pytest.raises(FileNotFoundError, match="seed_1"):
        load_vip_encoder(tmp_path / "moved")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        save_vip_ensemble(tmp_path / "x", [tmp_path / "nope"])
    with pytest.raises(ValueError, match="at least one"):
        VIPEnsemble([])
