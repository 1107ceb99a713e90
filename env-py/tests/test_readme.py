"""The README's Python examples run as written (the gRPC one against a real local server)."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SERVER = ROOT / "target" / "release" / "quadmanip-server"


def test_python_examples_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 3, "README should have the Python and the gRPC quick starts and the plain client"
    for code in blocks:
        if "127.0.0.1:50051" not in code:
            exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
            continue
        proc = subprocess.Popen(
            [str(SERVER), "--addr", "127.0.0.1:0"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        try:
            address = proc.stdout.readline().split()[-1]
            code = code.replace("127.0.0.1:50051", address)
            if "grpc_tools" in code:
                # The plain-grpcio client: in a process of its own, whose stubs share no
                # descriptor pool with the package's, from the repository root as it says.
                r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
                assert r.returncode == 0, r.stderr
            else:
                exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
        finally:
            proc.terminate()
            assert proc.wait(30) == 0
