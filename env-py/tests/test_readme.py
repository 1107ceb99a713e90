"""The README's Python examples run as written (the gRPC one against a real local server)."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SERVER = ROOT / "target" / "release" / "quadmanip-server"


def test_python_examples_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 2, "README should have the Python and the gRPC quick starts"
    for code in blocks:
        if "127.0.0.1:50051" not in code:
            exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
            continue
        proc = subprocess.Popen(
            [str(SERVER), "--addr", "127.0.0.1:0"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        try:
            address = proc.stdout.readline().split()[-1]
            exec(compile(code.replace("127.0.0.1:50051", address), "README.md", "exec"), {"__name__": "readme"})
        finally:
            proc.terminate()
            assert proc.wait(30) == 0
