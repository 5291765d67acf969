"""Run the push CLI with huggingface_hub's one hard-coded https://huggingface.co call sent to HF_ENDPOINT instead.

huggingface_hub (1.33) validates dataset cards at https://huggingface.co/api/validate-yaml whatever HF_ENDPOINT
says; everything else follows HF_ENDPOINT. Tests redirect that one host to the loopback fake hub so the rest of
the real client path runs unchanged. Usage: python hub_shim.py <push_dataset args>, or
python hub_shim.py --cli <module with main(argv)> <its args> for another push CLI (e.g. ship_policy).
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

if __name__ == "__main__":
    import importlib

    args = sys.argv[1:]
    module = "lerobot_gcvrl.scripts.push_dataset"
    if args[:1] == ["--cli"]:
        module, args = args[1], args[2:]
    sys.exit(importlib.import_module(module).main(args))
