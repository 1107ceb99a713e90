"""A real quadmanip-server on a loopback port, as a child process: what the end-to-end tests
start (through the fixtures of conftest.py or directly)."""

import os
import signal
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SERVER = Path(os.environ.get("QUADMANIP_SERVER_BIN", ROOT / "target" / "release" / "quadmanip-server"))


class Server:
    def __init__(self, *args: str, addr: str = "127.0.0.1:0", env: dict | None = None) -> None:
        if not SERVER.exists():
            pytest.fail(f"{SERVER} not built (make python builds it)")
        self.proc = subprocess.Popen(
            [str(SERVER), "--addr", addr, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, **(env or {})},
        )
        line = self.proc.stdout.readline()
        if not line.startswith("listening on "):
            self.proc.kill()
            raise RuntimeError(f"server did not start: {line!r} {self.proc.stderr.read()}")
        self.address = line.split()[-1]

    def rss_kib(self) -> int:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        return 0

    def terminate(self, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return -9
