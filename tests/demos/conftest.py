"""Shared fixtures: a tiny synthetic demo dataset (no simulator) and a loopback fake of the HF hub API."""

from __future__ import annotations

import base64
import json
import os
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


def synthetic_episode(n: int = 6, size: int = 32, seed: int = 0):
    from lerobot_gcvrl.envs.rollout import Episode

    rng = np.random.default_rng(seed)
    success = np.arange(n) >= n // 2
    return Episode(
        frames=rng.integers(0, 255, (n, size, size, 3), dtype=np.uint8),
        goal=rng.integers(0, 255, (size, size, 3), dtype=np.uint8),
        states=rng.normal(size=(n, 4)).astype(np.float32),
        actions=rng.uniform(-1, 1, (n, 2)).astype(np.float32),
        sparse_rewards=success.astype(np.float32) - 1.0,
        successes=success,
        sim_states=rng.normal(size=(n, 5)),
        info={"seed": seed, "source": "synthetic"},
    )


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    from lerobot_gcvrl.demos.episodes import write_dataset

    root = tmp_path_factory.mktemp("tiny") / "gcvrl_tiny"
    meta = {"task": "door", "fps": 50, "image_size": 32, "camera": "view_1", "success_threshold": "modem",
            "episode_length": 6, "sim_state_layout": [["physics", 5]], "task_description": "synthetic",
            "source": "synthetic"}
    write_dataset([synthetic_episode(seed=0), synthetic_episode(seed=1)], root, "tester/gcvrl_tiny", "synthetic", meta)
    return root


class FakeHub:
    """A loopback (127.0.0.1) HTTP server answering the few hub endpoints push_to_hub uses; records every request."""

    def __init__(self, authorized: bool = True):
        self.requests: list[dict] = []
        self.authorized = authorized
        hub = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):
                pass

            def _reply(self, status: int, body: dict | list):
                data = json.dumps(body).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                if status == 401:
                    self.send_header("X-Error-Message", "Invalid credentials in Authorization header")
                self.end_headers()
                self.wfile.write(data)

            def _handle(self):
                length = int(self.headers.get("Content-Length") or 0)
                body = self.rfile.read(length) if length else b""
                if self.headers.get("Transfer-Encoding") == "chunked":
                    body = self._read_chunked()
                hub.requests.append({"method": self.command, "path": self.path, "body": body,
                                     "auth": self.headers.get("Authorization")})
                path = self.path.split("?")[0]
                if not hub.authorized:
                    return self._reply(401, {"error": "Invalid credentials in Authorization header"})
                if path.endswith("/whoami-v2"):
                    return self._reply(200, {"name": "tester", "type": "user", "orgs": [],
                                             "auth": {"accessToken": {"role": "write"}}})
                if path == "/api/repos/create":
                    return self._reply(200, {"url": f"http://127.0.0.1/datasets/tester/x", "name": "x"})
                if "/preupload/" in path:
                    files = json.loads(body)["files"]
                    return self._reply(200, {"files": [{"path": f["path"], "uploadMode": "regular",
                                                        "shouldIgnore": False} for f in files]})
                if "/commit/" in path:
                    return self._reply(200, {"commitUrl": "http://127.0.0.1/datasets/tester/x/commit/" + "a" * 40,
                                             "commitOid": "a" * 40, "success": True})
                return self._reply(200, {})

            def _read_chunked(self) -> bytes:
                out = b""
                while True:
                    size = int(self.rfile.readline().strip(), 16)
                    if size == 0:
                        self.rfile.readline()
                        return out
                    out += self.rfile.read(size)
                    self.rfile.readline()

            do_GET = do_POST = do_PUT = do_DELETE = do_HEAD = _handle

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def committed_files(self) -> list[str]:
        """Paths of all files added by commits (ndjson commit payloads)."""
        paths = []
        for r in self.requests:
            if "/commit/" in r["path"] and r["method"] == "POST":
                for line in r["body"].decode().splitlines():
                    item = json.loads(line)
                    if item.get("key") == "file":
                        paths.append(item["value"]["path"])
        return paths

    def file_content(self, path: str) -> bytes:
        for r in reversed(self.requests):
            if "/commit/" in r["path"] and r["method"] == "POST":
                for line in r["body"].decode().splitlines():
                    item = json.loads(line)
                    if item.get("key") == "file" and item["value"]["path"] == path:
                        return base64.b64decode(item["value"]["content"])
        raise KeyError(path)

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def fake_hub():
    hub = FakeHub()
    yield hub
    hub.close()


@pytest.fixture
def rejecting_hub():
    hub = FakeHub(authorized=False)
    yield hub
    hub.close()
