"""Hub push through LeRobot's push_to_hub against a loopback fake hub; offline and unauthenticated errors."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

CLI = [sys.executable, str(Path(__file__).with_name("hub_shim.py"))]


def _tree_hash(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _run(args, endpoint: str, tmp_path: Path, **env):
    full_env = {**os.environ, "HF_ENDPOINT": endpoint, "HF_HOME": str(tmp_path / "hf_home"),
                "HF_TOKEN": "hf_fake_token_for_tests", "HF_HUB_DISABLE_TELEMETRY": "1", "NO_PROXY": "127.0.0.1",
                "no_proxy": "127.0.0.1", "HF_HUB_DISABLE_XET": "1", **env}
    full_env.pop("HF_HUB_OFFLINE", None) if "HF_HUB_OFFLINE" not in env else None
    return subprocess.run(CLI + args, env=full_env, capture_output=True, text=True, timeout=120)


def test_push_uses_lerobot_client_path(tiny_dataset, fake_hub, tmp_path):
    before = _tree_hash(tiny_dataset)
    r = _run([str(tiny_dataset), "--repo-id", "tester/gcvrl_tiny", "--private", "--branch", "dev"], fake_hub.url,
             tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    calls = [(q["method"], q["path"].split("?")[0]) for q in fake_hub.requests]
    assert ("POST", "/api/repos/create") in calls
    create = next(q for q in fake_hub.requests if q["path"].startswith("/api/repos/create"))
    assert b'"visibility":"private"' in create["body"]
    assert any(m == "POST" and p.startswith("/api/datasets/tester/gcvrl_tiny/branch/dev") for m, p in calls)
    files = fake_hub.committed_files()
    assert "meta/info.json" in files and "README.md" in files
    assert any(f.startswith("data/") and f.endswith(".parquet") for f in files)
    assert any(f.startswith("videos/observation.images.image/") for f in files)
    assert not any(f.startswith("images/") for f in files)
    card = fake_hub.file_content("README.md").decode()
    assert "LeRobot" in card and "sim_state" in card
    assert any(m == "POST" and p.startswith("/api/datasets/tester/gcvrl_tiny/tag/") for m, p in calls)
    tag = next(q for q in fake_hub.requests if "/tag/" in q["path"] and q["method"] == "POST")
    assert b"v3.0" in tag["body"]
    writes = [q for q in fake_hub.requests if q["method"] == "POST" and ("/commit/" in q["path"] or "/tag/" in q["path"]
                                                                      or q["path"] == "/api/repos/create")]
    assert writes and all(q["auth"] == "Bearer hf_fake_token_for_tests" for q in writes)
    assert _tree_hash(tiny_dataset) == before


def _push_in_process(monkeypatch, endpoint: str, offline: bool, *args) -> int:
    """The CLI in this process (no slow interpreter start); the hub client reads its endpoint from constants."""
    from huggingface_hub import constants

    from lerobot_gcvrl.scripts.push_dataset import main

    monkeypatch.setattr(constants, "ENDPOINT", endpoint)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", offline)
    monkeypatch.setenv("HF_TOKEN", "hf_fake_token_for_tests")
    return main([str(a) for a in args])


def test_push_unauthenticated_is_one_clear_error(tiny_dataset, rejecting_hub, monkeypatch, capsys):
    before = _tree_hash(tiny_dataset)
    assert _push_in_process(monkeypatch, rejecting_hub.url, False, tiny_dataset, "--repo-id", "tester/gcvrl_tiny") == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "Cannot push tester/gcvrl_tiny" in err and "HF_TOKEN" in err, err
    assert "HTTP 401" in err
    assert not any("/commit/" in q["path"] for q in rejecting_hub.requests)
    assert _tree_hash(tiny_dataset) == before


def test_push_offline_is_one_clear_error(tiny_dataset, monkeypatch, capsys):
    before = _tree_hash(tiny_dataset)
    args = (tiny_dataset, "--repo-id", "tester/gcvrl_tiny")
    assert _push_in_process(monkeypatch, "http://127.0.0.1:9", True, *args) == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "HF_HUB_OFFLINE" in err, err
    # No network: the hub cannot be reached (port 9 on loopback refuses connections).
    assert _push_in_process(monkeypatch, "http://127.0.0.1:9", False, *args) == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "cannot be reached" in err, err
    assert _tree_hash(tiny_dataset) == before


def test_push_rejects_bad_input(tmp_path, monkeypatch, capsys):
    assert _push_in_process(monkeypatch, "http://127.0.0.1:9", False, tmp_path, "--repo-id", "tester/x") == 1
    assert "not a LeRobotDataset" in capsys.readouterr().err
