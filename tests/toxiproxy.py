"""A real fault proxy for the tests: Toxiproxy (v2.11.0, built by ``make test`` with ``go install``), its
API and its proxies on loopback. ``toxiproxy(name, upstream_port)`` runs one server with one proxy."""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx

from tests.conftest import REPO, free_port
from tests.polling import poll_until

TOXIPROXY = REPO / ".tools" / "go" / "bin" / "server"  # github.com/Shopify/toxiproxy/v2/cmd/server


@dataclass
class Proxy:
    api: str
    name: str
    listen: int
    """The loopback port that leads to the upstream, through the proxy's faults."""

    def toxic(self, name: str, kind: str, stream: str, **attributes: Any) -> None:
        r = httpx.post(
            f"{self.api}/proxies/{self.name}/toxics",
            json={"name": name, "type": kind, "stream": stream, "toxicity": 1.0, "attributes": attributes},
        )
        assert r.status_code == 200, r.text

    def remove(self, name: str) -> None:
        assert httpx.delete(f"{self.api}/proxies/{self.name}/toxics/{name}").status_code == 204

    def enabled(self, on: bool) -> None:
        """Cut (False) or restore (True) the proxy: closed connections and a refused listen port."""
        r = httpx.post(f"{self.api}/proxies/{self.name}", json={"enabled": on})
        assert r.status_code == 200, r.text


@contextlib.contextmanager
def toxiproxy(name: str, upstream_port: int) -> Iterator[Proxy]:
    assert TOXIPROXY.exists(), f"{TOXIPROXY} is missing: `make test` builds it (go install)"
    port, listen = free_port(), free_port()
    proc = subprocess.Popen(
        [str(TOXIPROXY), "-host", "127.0.0.1", "-port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    api = f"http://127.0.0.1:{port}"
    try:
        poll_until(lambda: _answers(api), 20, "toxiproxy's API")
        r = httpx.post(
            f"{api}/proxies",
            json={"name": name, "listen": f"127.0.0.1:{listen}", "upstream": f"127.0.0.1:{upstream_port}"},
        )
        assert r.status_code == 201, r.text
        yield Proxy(api, name, listen)
    finally:
        proc.terminate()
        proc.wait(10)


def _answers(api: str) -> bool:
    try:
        return httpx.get(f"{api}/version", timeout=1).status_code == 200
    except httpx.TransportError:
        return False
