"""Run the push CLI with huggingface_hub's one hard-coded https://huggingface.co call sent to HF_ENDPOINT instead.

huggingface_hub (1.33) validates dataset cards at https://huggingface.co/api/validate-yaml whatever HF_ENDPOINT
says; everything else follows HF_ENDPOINT. Tests redirect that one host to the loopback fake hub so the rest of
the real client path runs unchanged. Usage: python hub_shim.py <push_dataset args>
"""

import os
import sys

import httpx
from huggingface_hub import set_client_factory
from huggingface_hub.utils._http import default_client_factory

ENDPOINT = httpx.URL(os.environ["HF_ENDPOINT"])


def _redirect(request: httpx.Request) -> None:
    if request.url.host == "huggingface.co":
        request.url = request.url.copy_with(scheme=ENDPOINT.scheme, host=ENDPOINT.host, port=ENDPOINT.port)
        request.headers["Host"] = f"{ENDPOINT.host}:{ENDPOINT.port}"


def _factory() -> httpx.Client:
    client = default_client_factory()
    client.event_hooks["request"].append(_redirect)
    return client


set_client_factory(_factory)

from lerobot_gcvrl.scripts.push_dataset import main  # noqa: E402

sys.exit(main(sys.argv[1:]))
