"""`bench/bench_scaling.py` (the README's Performance block) runs end to end in its quick form
and writes a block that a second run replaces, leaving the rest of the file alone. Timing is
not asserted: benchmarks never are on these shared machines."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_scaling  # noqa: E402


def test_quick_run_writes_every_rate(tmp_path: Path) -> None:
    out = tmp_path / "scaling.json"
    subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_scaling.py"), "--quick", "--json", str(out)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    r = json.loads(out.read_text())
    assert r["physics"]["quadmanip"] > 0 and r["physics"]["mujoco"] > 0
    assert r["physics_batch"]["quadmanip"] > 0 and r["physics_batch"]["mujoco"] > 0
    assert set(r["env"]) == {"motor", "dob", "setpoint"}
    for mode in r["env"].values():
        for t in ("1", "2"):
            assert all(mode[t][str(n)] > 0 for n in r["sizes"])
    assert all(r["mujoco_env"][t][str(n)] > 0 for t in ("1", "2") for n in r["sizes"])
    block = bench_scaling.markdown(r)
    assert "| physics steps/s" in block and "trajectories at once" in block and f"N = {r['sizes'][-1]}" in block
    # Beside an earlier run (here one without the batch row): its ratios in a column, a dash
    # where it has none.
    old = json.loads(json.dumps(r))
    del old["physics_batch"]
    old["commit"] = "abc1234"
    beside = bench_scaling.markdown(r, old).splitlines()
    assert any(line.endswith(" ratio at abc1234 (" + r["date"] + ") |") for line in beside)
    physics = next(line for line in beside if line.startswith("| physics steps/s, RK4, 1 thread (`"))
    assert physics.endswith(f" {r['physics']['quadmanip'] / r['physics']['mujoco']:.1f}× |")
    assert next(line for line in beside if "trajectories at once" in line).endswith(" — |")


def test_the_readme_block_is_replaced_in_place(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n<!-- performance:begin -->\nold\n<!-- performance:end -->\n\ntail\n")
    bench_scaling.write_readme("new | table", readme)
    bench_scaling.write_readme("newer", readme)
    assert readme.read_text() == "# x\n\n<!-- performance:begin -->\nnewer\n<!-- performance:end -->\n\ntail\n"
    (tmp_path / "bare.md").write_text("no markers\n")
    with pytest.raises(SystemExit, match="performance:begin"):
        bench_scaling.write_readme("x", tmp_path / "bare.md")


def test_runs_combine_by_median_per_figure() -> None:
    runs = [{"sizes": 3, "physics": {"quadmanip": v, "mujoco": 10.0 * v}} for v in (5.0, 1.0, 3.0)]
    assert bench_scaling.median_of(runs) == {"sizes": 3, "physics": {"quadmanip": 3.0, "mujoco": 30.0}}
