"""The FMUs in hosts without Python, and processes that exit cleanly after hosting them.

- The FMI Compliance Checker (a C program, FMI Library linked statically, no Python in its process;
  ``../shared/tools/fmi-compliance-checker``) runs each of the five FMUs to the stop time, started
  in an empty environment (``env -i PATH=/usr/bin:/bin``): the loader in the FMU starts the Python
  the FMU was built with.
- A C host of our own (``tests/hosts/c_host.c``, compiled here) gives FMPy's numbers, for FMI 2.0
  and FMI 3.0.
- A plain FMPy script that simulated two FMUs exits 0 every time (it used to abort at exit in
  pythonfmu's unload hook, PythonFMU issues #228 and #229).
"""

import csv
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from conftest import SHARED

CHECKER = SHARED / "tools" / "fmi-compliance-checker" / "fmuCheck.linux64"
HOST_SOURCE = Path(__file__).parent / "hosts" / "c_host.c"
EMPTY_ENV = {"PATH": "/usr/bin:/bin"}
MODELS = ["OrbitEnvironment", "AttitudeTruth", "CssAlbedo", "ArAlbedoEstimator", "AttitudeFilter"]


def check(fmu, tmp, stop=300, env=None):
    """Run the Compliance Checker's co-simulation check on ``fmu``: (exit status, log, rows)."""
    log, out = tmp / f"{fmu.stem}.log", tmp / f"{fmu.stem}.csv"
    done = subprocess.run([str(CHECKER), "-k", "cs", "-s", str(stop), "-h", "1", "-n", "0",
                           "-l", "3", "-t", str(tmp), "-o", str(out), "-e", str(log), str(fmu)],
                          env=EMPTY_ENV if env is None else env, capture_output=True, text=True,
                          timeout=300, cwd=tmp)
    rows = list(csv.reader(out.open())) if out.exists() else []
    return done.returncode, log.read_text() if log.exists() else done.stderr, rows


#: what an FMU may say as a warning in a clean run: CssAlbedo without a map file tells that it uses
#: the embedded Table 1 map
EXPECTED_WARNINGS = ("albedo map: no map file given; using the embedded Table 1 lookup",)


def passed(log):
    """The checker's own summary of a clean run: no warning or error of the checker, and no
    message of the FMU but the expected warnings."""
    fmu_lines = [line for line in log.splitlines() if "[FMU status:" in line]
    unexpected = [line for line in fmu_lines
                  if "[FMU status:Warning]" not in line
                  or not any(text in line for text in EXPECTED_WARNINGS)]
    return "Checker reported:\n\t0 Warning(s)\n\t0 Error(s)" in log and not unexpected


@pytest.mark.parametrize("model", MODELS)
def test_the_compliance_checker_runs_each_fmu_in_an_empty_environment(fmu_dir, tmp_path, model):
    status, log, rows = check(fmu_dir / f"{model}.fmu", tmp_path)
    assert status == 0 and passed(log), f"{model}: exit {status}\n{log[-3000:]}"
    header, values = rows[0], rows[1:]
    assert len(values) == 301, f"{model}: {len(values)} output rows, expected t = 0 .. 300 s"
    assert float(values[-1][0]) == 300.0
    bad = [(row[0], name) for row in values for name, v in zip(header, row)
           if not math.isfinite(float(v))]
    assert not bad, f"{model}: non-finite outputs {bad[:5]}"


def test_a_missing_python_is_reported_with_what_to_do(fmu_dir, tmp_path):
    """An FMU whose recorded Python is gone fails at instantiation, with the reason in the
    host's log, and ALBEDO_COSIM_PYTHON names another one."""
    fmu = tmp_path / "OrbitEnvironment.fmu"
    with zipfile.ZipFile(fmu_dir / "OrbitEnvironment.fmu") as z, \
            zipfile.ZipFile(fmu, "w") as out:
        for item in z.infolist():
            data = z.read(item)
            if item.filename == "resources/albedo_cosim_python.txt":
                data = b"\n".join(b"library=/no/such/libpython3.so" if line.startswith(b"library=")
                                  else line for line in data.splitlines())
            out.writestr(item, data)
    status, log, _ = check(fmu, tmp_path, stop=5)
    assert status != 0
    assert "libpython /no/such/libpython3.so" in log and "is not there" in log \
        and "ALBEDO_COSIM_PYTHON" in log, log[-2000:]

    status, log, rows = check(fmu, tmp_path, stop=5, env={**EMPTY_ENV,
                                                          "ALBEDO_COSIM_PYTHON": sys.executable})
    assert status == 0 and passed(log) and len(rows) == 7, log[-2000:]

    status, log, _ = check(fmu, tmp_path, stop=5, env={**EMPTY_ENV,
                                                       "ALBEDO_COSIM_PYTHON": "/no/such/python"})
    assert status != 0 and "ALBEDO_COSIM_PYTHON=/no/such/python: cannot run it" in log, log[-2000:]


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.fail("gcc is needed to compile the test's C host (and to install the package)")
    exe = tmp_path_factory.mktemp("host") / "c_host"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-O1", "-o", str(exe),
                    str(HOST_SOURCE), "-ldl"], check=True)
    return exe


def _outputs(root, fmi_version):
    """[(name, value reference, number of values)] of the Real/Float64 outputs."""
    if fmi_version == 2:
        return [(v.get("name"), int(v.get("valueReference")), 1)
                for v in root.find("ModelVariables") if v.get("causality") == "output"
                and v.find("Real") is not None]
    out = []
    for v in root.find("ModelVariables").findall("Float64"):
        if v.get("causality") == "output":
            dims = v.findall("Dimension")
            out.append((v.get("name"), int(v.get("valueReference")),
                        int(dims[0].get("start")) if dims else 1))
    return out


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_a_c_host_without_python_gives_fmpys_numbers(fmu_dir, fmu3_dir, c_host, tmp_path,
                                                     fmi_version):
    from fmpy import simulate_fmu

    fmu = (fmu_dir if fmi_version == 2 else fmu3_dir) / "OrbitEnvironment.fmu"
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    root = ET.parse(folder / "modelDescription.xml").getroot()
    token = root.get("guid" if fmi_version == 2 else "instantiationToken")
    outputs = _outputs(root, fmi_version)
    refs = [f"{vr}:{n}" if fmi_version == 3 else str(vr) for _, vr, n in outputs]
    done = subprocess.run([str(c_host), str(fmi_version), str(folder), "OrbitEnvironment", token,
                           "100", "1", *refs], env=EMPTY_ENV, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    from_c = [float(line) for line in done.stdout.split()]

    result = simulate_fmu(str(fmu), stop_time=100.0, step_size=1.0, output_interval=1.0,
                          output=[name for name, _, _ in outputs])
    last = result[-1]
    from_fmpy = []
    for name, _, n in outputs:
        value = last[name]
        from_fmpy.extend([float(value)] if n == 1 else [float(x) for x in value])
    assert len(from_c) == len(from_fmpy) == sum(n for _, _, n in outputs)
    differences = [(name, a, b) for name, a, b in zip(
        [f"{name}[{i}]" for name, _, n in outputs for i in range(n)], from_c, from_fmpy)
        if abs(a - b) > 1e-9]
    assert not differences, differences


PLAIN_SCRIPT = """
import sys
from fmpy import simulate_fmu
folder = sys.argv[1]
orbit = simulate_fmu(folder + "/OrbitEnvironment.fmu", stop_time=20, step_size=1, output_interval=1)
css = simulate_fmu(folder + "/CssAlbedo.fmu", stop_time=20, step_size=1, output_interval=1)
print(len(orbit), len(css))
"""


def test_a_plain_fmpy_script_exits_zero_every_time(fmu_dir, tmp_path):
    """No exit-time abort: the same script, run again and again (it aborted 6 of 30 times with
    the FMUs pythonfmu builds alone; ``examples/exit_status.py`` repeats it 50 times)."""
    script = tmp_path / "plain.py"
    script.write_text(PLAIN_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    statuses = []
    for _ in range(12):
        done = subprocess.run([sys.executable, str(script), str(fmu_dir)], capture_output=True,
                              text=True, timeout=120, env=env, cwd=tmp_path)
        statuses.append(done.returncode)
        assert done.stdout.split() == ["21", "21"], done.stderr[-2000:]
    assert statuses == [0] * len(statuses), statuses
