"""Hermetic FMUs: an FMU runs only the code in its own resources, whatever the host imported.

Each check runs in its own process: a host that has already imported a different package called
``fmus`` gives the same outputs as a clean host, and its ``sys.modules`` shows that the FMU's code
came from the FMU; two builds of one FMU from different sources each run their own code in one
process."""

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HOST = textwrap.dedent("""
    import json, os, sys
    foreign = sys.argv[2]
    if foreign:
        sys.path.insert(0, foreign)
        import fmus                                  # a different package of that name
        assert fmus.FOREIGN is True
    from cosim.runtime.fmi import FmuInstance
    inputs = {"r_BN_N[1]": 7.1e6, "r_BN_N[2]": 1.0e5, "r_SN_N[1]": 1.496e11, "shadow": 1.0,
              "sigma_BN[1]": 0.2, "seed": 3}
    with FmuInstance(sys.argv[1], "css") as fmu:
        fmu.set(inputs)
        fmu.initialize(0.0, 3.0)
        for k in range(3):
            fmu.step(float(k), 1.0)
        out = fmu.get(["I[1]", "I[7]", "y_css_B[1]", "I_albedo[13]"])
        modules = {name: getattr(m, "__file__", None) for name, m in sys.modules.items()
                   if name.split(".")[0] == "fmus" or name.startswith("albedo_cosim_fmus_")}
    print(json.dumps({"out": out, "modules": modules}))
""")


def _host(fmu, foreign=""):
    done = subprocess.run([sys.executable, "-c", HOST, str(fmu), str(foreign)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_an_fmu_ignores_a_foreign_fmus_package_in_the_host(fmu_dir, tmp_path):
    foreign = tmp_path / "foreign"
    (foreign / "fmus" / "common").mkdir(parents=True)
    (foreign / "fmus" / "__init__.py").write_text("FOREIGN = True\n__version__ = '0.0'\n")
    (foreign / "fmus" / "common" / "__init__.py").write_text("raise ImportError('foreign')\n")
    clean = _host(fmu_dir / "CssAlbedo.fmu")
    shadowed = _host(fmu_dir / "CssAlbedo.fmu", foreign)
    assert shadowed["out"] == clean["out"], (shadowed["out"], clean["out"])
    own = {n: f for n, f in shadowed["modules"].items() if n.startswith("albedo_cosim_fmus_")}
    assert own and all(f and "resources" in Path(f).parts and str(ROOT) not in f
                       for f in own.values()), own
    assert {n: f for n, f in shadowed["modules"].items() if n.split(".")[0] == "fmus"} == \
        {"fmus": str(foreign / "fmus" / "__init__.py")}, shadowed["modules"]


TWO_BUILDS = textwrap.dedent("""
    import os, sys
    from cosim.runtime.fmi import FmuInstance
    blobs = []
    instances = [FmuInstance(path, f"css{i}") for i, path in enumerate(sys.argv[1:3])]
    for fmu in instances:
        fmu.initialize(0.0, 1.0)
        blobs.append(bytes(fmu.serialize_state(fmu.get_state())))
    print("first", b"9.9.9-test" in blobs[0], "second", b"9.9.9-test" in blobs[1])
    for fmu in instances:
        fmu.close()
""")


def test_two_builds_of_one_fmu_each_run_their_own_code_in_one_process(fmu_dir, tmp_path):
    """The second build comes from a copy of the sources whose version is 9.9.9-test; its state
    blob (written by its own code) carries that version, the first build's does not."""
    copy = tmp_path / "src" / "fmus"
    shutil.copytree(ROOT / "fmus", copy, ignore=shutil.ignore_patterns("__pycache__"))
    init = copy / "__init__.py"
    text = init.read_text()
    assert "__version__" in text
    init.write_text("\n".join(line if not line.startswith("__version__") else
                              '__version__ = "9.9.9-test"' for line in text.splitlines()) + "\n")
    build = textwrap.dedent(f"""
        import cosim.runtime.build as b
        from pathlib import Path
        b.FMUS_DIR = Path({str(copy)!r})
        print(b.build_fmu("CssAlbedo", {str(tmp_path / "other")!r}))
    """)
    done = subprocess.run([sys.executable, "-c", build], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    other = Path(done.stdout.strip().splitlines()[-1])
    run = subprocess.run([sys.executable, "-c", TWO_BUILDS, str(fmu_dir / "CssAlbedo.fmu"),
                          str(other)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "first False second True" in run.stdout, run.stdout


BOTH = textwrap.dedent("""
    import json, os, sys
    from cosim.runtime.fmi import open_instance
    inputs = {"r_BN_N[1]": 7.1e6, "r_BN_N[2]": 1.0e5, "r_SN_N[1]": 1.496e11, "shadow": 1.0,
              "sigma_BN[1]": 0.2, "seed": 3}
    out = {}
    fmus = [open_instance(path, f"css{i}") for i, path in enumerate(sys.argv[1:3])]
    for fmu in fmus:
        fmu.set(inputs)
        fmu.initialize(0.0, 3.0)
    for k in range(3):
        for fmu in fmus:
            fmu.step(float(k), 1.0)
    out = [fmu.get(["I[1]", "I[7]", "y_css_B[1]", "I_albedo[13]"]) for fmu in fmus]
    versions = [fmu.model_description.fmiVersion for fmu in fmus]
    for fmu in fmus:
        fmu.close()
    packages = sorted({name.split(".")[0] for name in sys.modules
                       if name.startswith("albedo_cosim_fmus")})
    print(json.dumps({"out": out, "versions": versions, "packages": packages}))
""")


def test_an_fmi2_and_an_fmi3_fmu_of_one_model_run_side_by_side_in_one_host(fmu_dir, fmu3_dir):
    """One process hosts CssAlbedo as FMI 2.0 and as FMI 3.0, stepped in turn: each runs its own
    private copy of the code (two packages in sys.modules) and they give the same numbers."""
    done = subprocess.run([sys.executable, "-c", BOTH, str(fmu_dir / "CssAlbedo.fmu"),
                           str(fmu3_dir / "CssAlbedo.fmu")], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["versions"] == ["2.0", "3.0"]
    assert result["out"][0] == result["out"][1], result["out"]
    assert len(result["packages"]) == 2 and any(p.startswith("albedo_cosim_fmus3_")
                                                for p in result["packages"]), result["packages"]
