"""Regenerates quadmanip/_proto/*_pb2*.py from proto/quadmanip/v1/env.proto (grpcio-tools).

Run from anywhere: ``python env-py/gen_proto.py [--check]``; ``--check`` fails if the
committed files differ from what the current proto generates.
"""

import filecmp
import sys
import tempfile
from pathlib import Path

from grpc_tools import protoc

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "env-py" / "python" / "quadmanip" / "_proto"


def generate(out: Path) -> None:
    args = [
        "protoc",
        f"-I{ROOT / 'proto'}",
        f"--python_out={out}",
        f"--grpc_python_out={out}",
        str(ROOT / "proto" / "quadmanip" / "v1" / "env.proto"),
    ]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed")
    # Make the generated module import its sibling relatively (it lives in a package).
    grpc_file = out / "quadmanip" / "v1" / "env_pb2_grpc.py"
    text = grpc_file.read_text().replace("from quadmanip.v1 import env_pb2", "from . import env_pb2")
    grpc_file.write_text(text)
    for d in (out / "quadmanip", out / "quadmanip" / "v1"):
        (d / "__init__.py").touch()


def main() -> None:
    if "--check" in sys.argv:
        with tempfile.TemporaryDirectory() as tmp:
            generate(Path(tmp))
            for name in ("env_pb2.py", "env_pb2_grpc.py"):
                a = Path(tmp) / "quadmanip" / "v1" / name
                b = OUT / "quadmanip" / "v1" / name
                if not b.exists() or not filecmp.cmp(a, b, shallow=False):
                    raise SystemExit(f"{b} is stale: run python env-py/gen_proto.py")
        return
    generate(OUT)


if __name__ == "__main__":
    main()
