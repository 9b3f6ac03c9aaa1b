"""2000 mutated scenario files (seeded): every one is refused in one line naming it, or runs for
5 s to a correct log; never a traceback, never a hang, never a file lost (tests/fuzz_scenarios.py
says exactly what is checked). The driver runs in a process of its own, so that a hang ends it."""

import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import ALBEDO_DATA

HERE = Path(__file__).resolve().parent


def test_2000_mutated_scenarios_are_refused_in_one_line_or_run_correctly(tmp_path,
                                                                          tmp_path_factory):
    env = dict(os.environ, ALBEDO_COSIM_FMU_CACHE=str(tmp_path_factory.getbasetemp() / "fmu_cache"),
               XDG_DATA_HOME=str(tmp_path / "xdg"))
    if ALBEDO_DATA.is_dir():
        env["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    done = subprocess.run([sys.executable, str(HERE / "fuzz_scenarios.py"), "--seed", "21",
                           "--count", "2000", "--out", str(tmp_path)], capture_output=True,
                          text=True, env=env, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    print(result["counts"], result["seconds"], "s")
    assert result["cases"] == 2000
    assert not result["failures"], json.dumps(result["failures"][:10], indent=1)
    counts = result["counts"]
    assert counts["refused"] + counts["valid"] == 2000, counts
    assert counts.get("exit 0", 0) >= 100 and counts["refused"] >= 1000, counts
