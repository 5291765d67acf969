"""The VIP encoder phi (Ma et al. 2023) and one loader for every place its weights can come from.

Architecture (official): torchvision ResNet-50 whose fc is replaced by Linear(2048, 1024); phi(s) is the 1024-d
output for a normalised 224 x 224 RGB image. In-domain encoders use the same module with a smaller ResNet and
input size (see vip_training.py).

Weight formats read by `load_vip_encoder`:
- official: a torch file `model.pt` whose key 'vip' holds the state dict of `nn.DataParallel(VIP)` (keys
  'module.convnet.*'), with the Hydra `config.yaml` beside it (`agent.size`, `agent.hidden_dim`);
- in-domain: `model.safetensors` (keys 'convnet.*') + `config.json` written by `save_vip_encoder`;
- ensemble: a folder with `ensemble.json` listing member folders (relative paths), written by `save_vip_ensemble`.

Sources: a local file or folder; "official" (the official URL, through torch.hub's cache folder, also finding
VIP's own cache ~/.vip/resnet50/); or a Hugging Face Hub repo id "owner/name" holding either format.
"""

from __future__ import annotations

import json
import os
import socket
import urllib.parse
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torchvision
import yaml
from huggingface_hub import hf_hub_download
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

from lerobot_gcvrl.errors import VIPWeightsError, VIPWeightsUnavailableError
from lerobot_gcvrl.rewards.preprocessing import RESIZE_RATIO, Layout, preprocess

OFFICIAL_MODEL_URL = "https://pytorch.s3.amazonaws.com/models/rl/vip/model.pt"
OFFICIAL_CONFIG_URL = "https://pytorch.s3.amazonaws.com/models/rl/vip/config.yaml"
VIP_HOME_CACHE = Path("~/.vip/resnet50").expanduser()  # where VIP's own load_vip() keeps model.pt/config.yaml
FORMAT_NAME = "lerobot_gcvrl.vip_encoder"
FORMAT_VERSION = 1
RESNET_FEATURES = {18: 512, 34: 512, 50: 2048}
BACKBONES = ("resnet", "conv")


@dataclass
class VIPEncoderConfig:
    # ResNet depth of the backbone: 50 is the official VIP; 18 (or 34) for in-domain encoders trained on a CPU.
    size: int = 50
    # "resnet" (torchvision ResNet-<size>, the official architecture) or "conv": a 4-layer convnet of the size of
    # TD-MPC's encoder, ~15x fewer FLOPs than ResNet-18 at 64 px, so a CPU affords 10-30x more VIP steps.
    backbone: str = "resnet"
    # Embedding dimension: the Linear layer that replaces the ResNet's fc (official: 1024).
    hidden_dim: int = 1024
    # Side of the square input the encoder sees; frames of another size are resized + centre-cropped to it.
    input_size: int = 224
    # Resize-then-centre-crop ratio for frames that are not input_size x input_size: VIP's 256/224, or 1.0 for a
    # plain resize (in-domain encoders: 224 px demos and 84 px env frames then keep the same field of view).
    resize_ratio: float = RESIZE_RATIO
    # Free-form provenance (training config, data) kept with in-domain checkpoints.
    extra: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return "conv" if self.backbone == "conv" else f"ResNet-{self.size}"

    def __post_init__(self):
        if self.backbone not in BACKBONES:
            raise ValueError(f"VIP backbone must be one of {BACKBONES}, got {self.backbone!r}.")
        if self.backbone == "resnet" and self.size not in RESNET_FEATURES:
            raise ValueError(f"VIP backbone size must be one of {sorted(RESNET_FEATURES)}, got {self.size!r}.")
        if self.hidden_dim < 1 or self.input_size < 16:
            raise ValueError(f"Bad VIP encoder config: hidden_dim={self.hidden_dim}, input_size={self.input_size}.")


def small_convnet(input_size: int, hidden_dim: int, channels: int = 32) -> nn.Sequential:
    """Four 3x3 convs (strides 2, 2, 2, 1) with ReLU, then Linear to hidden_dim: the shape of TD-MPC's pixel encoder,
    with one more stride so the Linear stays small (64 px -> 8 x 8 x 32 features)."""
    layers, c_in, side = [], 3, input_size
    for stride in (2, 2, 2, 1):
        layers += [nn.Conv2d(c_in, channels, 3, stride=stride, padding=1), nn.ReLU(inplace=True)]
        c_in, side = channels, (side - 1) // stride + 1
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(channels * side * side, hidden_dim))


class VIPEncoder(nn.Module):
    """phi: uint8 frames -> embeddings. `forward` takes already preprocessed float NCHW input."""

    def __init__(self, config: VIPEncoderConfig | None = None):
        super().__init__()
        self.config = config or VIPEncoderConfig()
        if self.config.backbone == "conv":
            self.convnet = small_convnet(self.config.input_size, self.config.hidden_dim)
        else:
            resnet = getattr(torchvision.models, f"resnet{self.config.size}")
            self.convnet = resnet(weights=None)
            self.convnet.fc = nn.Linear(RESNET_FEATURES[self.config.size], self.config.hidden_dim)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def preprocess(self, frames: np.ndarray | torch.Tensor, layout: Layout = "NHWC") -> torch.Tensor:
        """uint8 frames -> this encoder's normalised float input (see preprocessing.py for the contract)."""
        return preprocess(frames, self.config.input_size, layout, self.device, self.config.resize_ratio)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.convnet(x)

    def embed(
        self, frames: np.ndarray | torch.Tensor, layout: Layout = "NHWC", batch_size: int = 64
    ) -> torch.Tensor:
        """Embeddings (N, hidden_dim) of uint8 frames, in batches of `batch_size`, under inference mode, eval mode."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}.")
        if len(frames) == 0:
            raise ValueError("No frames to embed.")
        was_training = self.training
        self.eval()
        try:
            with torch.inference_mode():
                out = [
                    self(self.preprocess(frames[i : i + batch_size], layout))
                    for i in range(0, len(frames), batch_size)
                ]
                return torch.cat(out)
        finally:
            self.train(was_training)


class VIPEnsemble(nn.Module):
    """K encoders as one: phi(s) = [phi_1(s), ..., phi_K(s)] / sqrt(K), so V(s; g) = -sqrt(mean_k d_k(s, g)^2).

    In-domain VIP trained on a few demos varies more from training seed to seed than from step to step (door rho
    0.42-0.95 with one recipe, results/vip/README.md); pooling the members' distances averages that out. It embeds
    like a VIPEncoder, so VIPReward and the online loop take it unchanged."""

    def __init__(self, members: list[VIPEncoder]):
        super().__init__()
        if not members:
            raise ValueError("A VIP ensemble needs at least one member.")
        self.members = nn.ModuleList(members)

    def embed(self, frames: np.ndarray | torch.Tensor, layout: Layout = "NHWC", batch_size: int = 64) -> torch.Tensor:
        parts = [m.embed(frames, layout, batch_size).float() for m in self.members]
        return torch.cat(parts, dim=-1) / len(parts) ** 0.5


# ----------------------------------------------------------------------------------------------- saving
def official_state_dict(encoder: VIPEncoder) -> dict[str, torch.Tensor]:
    """The encoder's weights keyed as VIP's released checkpoint is (DataParallel: 'module.convnet.*')."""
    return {f"module.{k}": v for k, v in encoder.state_dict().items()}


def save_official_format(encoder: VIPEncoder, folder: str | Path) -> Path:
    """Write `model.pt` ({'vip': DataParallel state dict}) + `config.yaml` as VIP's release does (used by tests)."""
    if encoder.config.backbone != "resnet":
        raise ValueError(f"VIP's release format holds ResNets only; save a {encoder.name} encoder with "
                         "save_vip_encoder.")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    torch.save({"vip": official_state_dict(encoder)}, folder / "model.pt")
    agent = {"_target_": "vip.VIP", "size": encoder.config.size, "hidden_dim": encoder.config.hidden_dim}
    (folder / "config.yaml").write_text(yaml.safe_dump({"agent": agent}))
    return folder / "model.pt"


def save_vip_encoder(encoder: VIPEncoder, folder: str | Path) -> Path:
    """Write an in-domain checkpoint: `model.safetensors` + `config.json` (read back by load_vip_encoder)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in encoder.state_dict().items()}
    save_file(state, folder / "model.safetensors")
    config = {"format": FORMAT_NAME, "version": FORMAT_VERSION, **asdict(encoder.config)}
    (folder / "config.json").write_text(json.dumps(config, indent=2))
    return folder


ENSEMBLE_FILE = "ensemble.json"


def save_vip_ensemble(folder: str | Path, members: list[str | Path]) -> Path:
    """Write `folder/ensemble.json` naming member checkpoints (stored relative to folder when inside it)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for m in members:
        m = Path(m)
        if not m.exists():
            raise FileNotFoundError(f"Ensemble member {m} does not exist.")
        try:
            names.append(str(m.resolve().relative_to(folder.resolve())))
        except ValueError:
            names.append(str(m.resolve()))
    tmp = folder / f".{ENSEMBLE_FILE}.tmp"
    tmp.write_text(json.dumps({"format": FORMAT_NAME + ".ensemble", "version": FORMAT_VERSION, "members": names},
                              indent=2))
    tmp.replace(folder / ENSEMBLE_FILE)
    return folder


# ----------------------------------------------------------------------------------------------- loading
def _strip_prefix(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    out = {}
    for key, value in state.items():
        if key.startswith("module."):
            key = key[len("module.") :]
        out[key] = value
    return out


def _read_official_config(path: Path | None) -> VIPEncoderConfig:
    if path is None or not path.is_file():
        return VIPEncoderConfig()  # the released model: ResNet-50, 1024-d
    cfg = yaml.safe_load(path.read_text()) or {}
    agent = cfg.get("agent", cfg) if isinstance(cfg, dict) else {}
    return VIPEncoderConfig(size=int(agent.get("size", 50)), hidden_dim=int(agent.get("hidden_dim", 1024)))


def _load_official_file(model_path: Path, config_path: Path | None, device) -> VIPEncoder:
    try:
        payload = torch.load(model_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a pickle that needs code, or not a torch file at all
        # PyTorch's own message advises weights_only=False, i.e. running the file's code: never for a file you did
        # not make. Say what it is instead.
        text = str(exc)
        needs_code = "Unsupported global" in text
        detail = text.split("WeightsUnpickler error:")[-1].strip().splitlines()[0] if text.strip() else ""
        reason = ("it is a pickle that needs to run code to load, refused: VIP weights are read with "
                  "torch.load(weights_only=True), plain tensors only, so an untrusted file cannot execute anything. "
                  "Re-save just its tensors ({'vip': state_dict}) or as model.safetensors + config.json "
                  "(lerobot-gcvrl-train-vip's format)"
                  if needs_code else f"not a torch checkpoint of plain tensors ({type(exc).__name__}: {detail})")
        raise VIPWeightsError(f"{model_path} is not a loadable VIP checkpoint: {reason}.") from None
    if not isinstance(payload, dict) or "vip" not in payload:
        keys = list(payload)[:5] if isinstance(payload, dict) else type(payload).__name__
        raise VIPWeightsError(f"{model_path}: expected VIP's format, a dict with key 'vip'; got {keys}.")
    encoder = VIPEncoder(_read_official_config(config_path))
    _load_state(encoder, _strip_prefix(payload["vip"]), model_path)
    return encoder.to(device)


def _load_safetensors_file(model_path: Path, device) -> VIPEncoder:
    config_path = model_path.with_name("config.json")
    if not config_path.is_file():
        raise FileNotFoundError(f"{model_path} needs its config.json beside it.")
    raw = json.loads(config_path.read_text())
    if raw.get("format") != FORMAT_NAME:
        raise VIPWeightsError(f"{config_path} is not a {FORMAT_NAME} config (format={raw.get('format')!r}).")
    names = {"size", "backbone", "hidden_dim", "input_size", "resize_ratio", "extra"}
    encoder = VIPEncoder(VIPEncoderConfig(**{k: v for k, v in raw.items() if k in names}))
    try:
        state = load_file(model_path)
    except (SafetensorError, OSError) as exc:
        raise VIPWeightsError(f"{model_path} is not a readable safetensors file ({exc}): damaged or not VIP weights.") \
            from exc
    _load_state(encoder, _strip_prefix(state), model_path)
    return encoder.to(device)


def _load_state(encoder: VIPEncoder, state: dict, where: Path) -> None:
    expected = encoder.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    mismatched = [k for k in expected if k in state and tuple(state[k].shape) != tuple(expected[k].shape)]
    if missing or unexpected or mismatched:
        raise VIPWeightsError(
            f"{where}: weights do not match a VIP {encoder.name} / {encoder.config.hidden_dim}-d "
            f"encoder: {len(missing)} missing (e.g. {missing[:3]}), {len(unexpected)} unexpected "
            f"(e.g. {unexpected[:3]}), {len(mismatched)} with other shapes (e.g. {mismatched[:3]})."
        )
    encoder.load_state_dict(state)


def _load_ensemble(path: Path, device) -> VIPEnsemble:
    spec = json.loads((path / ENSEMBLE_FILE).read_text())
    members = spec.get("members") or []
    if not members:
        raise VIPWeightsError(f"{path / ENSEMBLE_FILE} lists no members.")
    paths = [path / p for p in members]  # relative to the folder; an absolute member path stays as it is
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise FileNotFoundError(f"{path / ENSEMBLE_FILE}: member checkpoints not found: {missing}.")
    return VIPEnsemble([_load_local(p, device) for p in paths]).to(device)


def _load_local(path: Path, device) -> VIPEncoder | VIPEnsemble:
    if path.is_dir():
        if (path / ENSEMBLE_FILE).is_file():
            return _load_ensemble(path, device)
        if (path / "model.safetensors").is_file():
            return _load_safetensors_file(path / "model.safetensors", device)
        if (path / "model.pt").is_file():
            return _load_official_file(path / "model.pt", path / "config.yaml", device)
        raise FileNotFoundError(f"{path} holds neither model.safetensors (+config.json) nor model.pt (+config.yaml).")
    if path.suffix == ".safetensors":
        return _load_safetensors_file(path, device)
    return _load_official_file(path, path.with_name("config.yaml"), device)


def _offline() -> bool:
    return any(os.environ.get(v, "").strip().lower() in ("1", "true", "yes", "on") for v in ("HF_HUB_OFFLINE", "LEROBOT_GCVRL_OFFLINE"))


def _local_option(what: str) -> str:
    return (
        f"{what} To use VIP weights offline, download them on a machine with internet ({OFFICIAL_MODEL_URL} and "
        f"{OFFICIAL_CONFIG_URL}) and pass the local path instead: load_vip_encoder('/path/to/vip/model.pt') "
        "(a folder holding model.pt + config.yaml works too, as does ~/.vip/resnet50/), or "
        "--online.vip_path=/path/to/vip (lerobot-gcvrl-train) or --model NAME=/path/to/vip "
        "(lerobot-gcvrl-eval-vip-reward). An in-domain encoder (lerobot-gcvrl-train-vip) needs no download."
    )


def _hub_cache_dir() -> Path:
    return Path(torch.hub.get_dir()) / "checkpoints" / "vip_resnet50"


def _download(url: str, dest: Path, timeout_s: float) -> None:
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme not in ("http", "https") or not parsed.hostname:
        raise VIPWeightsUnavailableError(_local_option(f"Bad VIP weights URL {url!r}."))
    if _offline():
        raise VIPWeightsUnavailableError(_local_option(f"Offline mode is on (HF_HUB_OFFLINE); not downloading {url}."))
    port = parsed.port or (443 if parsed.scheme == "https" else 80)
    try:  # cheap reachability check with a short timeout, so an offline machine fails fast instead of hanging
        socket.create_connection((parsed.hostname, port), timeout=timeout_s).close()
    except OSError as exc:
        raise VIPWeightsUnavailableError(_local_option(f"Cannot reach {parsed.hostname} to download {url} ({exc}).")) from exc
    dest.parent.mkdir(parents=True, exist_ok=True)
    previous = socket.getdefaulttimeout()
    socket.setdefaulttimeout(max(timeout_s, 30.0))
    try:
        torch.hub.download_url_to_file(url, str(dest), progress=True)
    except Exception as exc:
        raise VIPWeightsUnavailableError(_local_option(f"Downloading {url} failed ({exc}).")) from exc
    finally:
        socket.setdefaulttimeout(previous)


def _load_official_url(url: str, config_url: str | None, device, timeout_s: float) -> VIPEncoder:
    for folder in (_hub_cache_dir(), VIP_HOME_CACHE):
        if (folder / "model.pt").is_file():
            return _load_official_file(folder / "model.pt", folder / "config.yaml", device)
    folder = _hub_cache_dir()
    _download(url, folder / "model.pt", timeout_s)
    if config_url:
        try:
            _download(config_url, folder / "config.yaml", timeout_s)
        except VIPWeightsUnavailableError:
            pass  # the released config only says ResNet-50 / 1024-d, which are the defaults
    return _load_official_file(folder / "model.pt", folder / "config.yaml", device)


def _load_hub(repo_id: str, revision: str | None, device) -> VIPEncoder:
    offline = _offline()
    errors = []
    for weights, config in (("model.safetensors", "config.json"), ("model.pt", "config.yaml")):
        try:
            path = Path(hf_hub_download(repo_id, weights, revision=revision, local_files_only=offline))
        except Exception as exc:  # not in this repo, not cached, or no network
            errors.append(f"{weights}: {type(exc).__name__}")
            continue
        try:
            hf_hub_download(repo_id, config, revision=revision, local_files_only=offline)
        except Exception:
            if weights.endswith(".safetensors"):
                raise
        return _load_local(path, device)
    raise VIPWeightsUnavailableError(
        _local_option(f"No VIP weights found for hub repo {repo_id!r} ({'offline; ' if offline else ''}{'; '.join(errors)}).")
    )


def load_vip_encoder(
    source: str | Path = "official",
    device: str | torch.device = "cpu",
    url: str = OFFICIAL_MODEL_URL,
    config_url: str | None = OFFICIAL_CONFIG_URL,
    revision: str | None = None,
    timeout_s: float = 5.0,
) -> VIPEncoder:
    """A VIP encoder in eval mode from `source`:

    - a local path: `model.pt` (official format, config.yaml beside), `model.safetensors` (in-domain, config.json
      beside), a folder holding either, or an ensemble folder (`ensemble.json`; returns a VIPEnsemble);
    - "official" / "resnet50": the released weights from `url`, found in (or downloaded to) torch.hub's cache
      (<torch hub dir>/checkpoints/vip_resnet50/) or VIP's own ~/.vip/resnet50/;
    - "owner/name": a Hugging Face Hub repo holding either format (HF_HUB_OFFLINE=1: cached files only);
    - "random50" / "random18" / "random18@64": randomly initialised encoders (baselines, tests; seeded by torch's
      RNG); "@N" sets the input size with a plain resize, as in-domain encoders use.

    Raises VIPWeightsUnavailableError, naming the local-path option, when weights would have to be downloaded and
    cannot be (offline mode, unreachable host).
    """
    text = str(source)
    if text.startswith("random"):
        depth, _, px = text[len("random") :].partition("@")
        config = VIPEncoderConfig(size=int(depth or 50))
        if px:  # "random18@64": an untrained in-domain architecture (plain resize to 64 px)
            config = VIPEncoderConfig(size=config.size, input_size=int(px), resize_ratio=1.0)
        return VIPEncoder(config).to(device).eval()
    path = Path(text).expanduser()
    if path.exists():
        encoder = _load_local(path, device)
    elif text in ("official", "resnet50"):
        encoder = _load_official_url(url, config_url, device, timeout_s)
    elif text.count("/") == 1 and not text.startswith((".", "/", "~")) and not text.endswith((".pt", ".safetensors")):
        encoder = _load_hub(text, revision, device)
    else:
        raise FileNotFoundError(f"VIP weights not found: {text!r} is not a file, folder, 'official' or hub repo id. "
                                "In-domain weights are made with `lerobot-gcvrl-train-vip --dataset <demos folder> "
                                f"--output-dir {text}`.")
    return encoder.eval()
