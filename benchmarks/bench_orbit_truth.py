"""Per-step cost of the OrbitEnvironment and AttitudeTruth cores and of their FMUs through FMPy.

    python benchmarks/bench_orbit_truth.py [--steps N]

Prints microseconds per step (median of 5 repeats) beside the budget of issue 2 (50 us per core
step). The machine is shared: compare the numbers of one run with each other.
"""

import argparse
import tempfile

from fmus.orbit_env.environment import OrbitEnvironmentCore
from fmus.orbit_env.igrf import Igrf
from fmus.orbit_env.orbit import Orbit, tle_from_elements
from fmus.orbit_env.shadow import shadow_fraction
from fmus.orbit_env.sun import sun_position_N
from fmus.orbit_env.truth import AttitudeTruthCore
from fmus.common.utc import UtcEpoch
from timing import per_step

BUDGET_US = 50.0




def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    n = args.steps
    epoch = UtcEpoch.parse("2018-06-01T00:00:00Z")
    rows = []

    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    orbit = Orbit(*tle_from_elements("2018-06-01T00:00:00Z"), epoch)
    igrf = Igrf()
    r = orbit.rv_N(0.0)[0]
    r_sun = sun_position_N(epoch.centuries_j2000())
    rows.append(("SGP4 (sgp4 package, via Orbit.rv_N)", per_step(lambda k: orbit.rv_N(float(k)), n), None))
    rows.append(("sun, Vallado", per_step(lambda k: sun_position_N(epoch.centuries_j2000(float(k))), n), None))
    rows.append(("shadow, conical", per_step(lambda k: shadow_fraction(r, r_sun), n), None))
    rows.append(("IGRF-14 field", per_step(lambda k: igrf.field_E_tuple(r, epoch.jd, epoch.fr + k / 86400), n), None))
    try:
        import datetime
        import ppigrf
        when = datetime.datetime(2018, 6, 1)
        rows.append(("IGRF-14 field, ppigrf.igrf_gc (for comparison)",
                     per_step(lambda k: ppigrf.igrf_gc(7100.0, 30.0, 40.0, when), 20, 3), None))
    except ImportError:
        pass
    rows.append(("OrbitEnvironment core step", per_step(lambda k: env.evaluate(float(k)), n), BUDGET_US))

    truth = AttitudeTruthCore(seed=1)
    b_N = (2e-5, -1e-5, 3e-5)
    truth.sample(b_N)
    rows.append(("AttitudeTruth core step (1 s, 2 RK4 sub-steps)",
                 per_step(lambda k: truth.step(1.0, b_N), n), BUDGET_US))

    # the same through FMI: build, instantiate with FMPy, set inputs, doStep, get all outputs
    from cosim.runtime.build import build_fmu
    from cosim.runtime.fmi import FmuInstance

    out = tempfile.mkdtemp(prefix="bench_fmus_")
    for model, inputs in (("OrbitEnvironment", []), ("AttitudeTruth", ["B_N[1]", "B_N[2]", "B_N[3]"])):
        path = build_fmu(model, out)
        with FmuInstance(path, model.lower()) as fmu:
            outputs = [v.valueReference for v in fmu.model_description.modelVariables
                       if v.causality == "output"]
            in_refs = fmu.refs(inputs)
            fmu.set({name: 1e-5 for name in inputs})
            fmu.initialize(0.0)
            state = {"k": 0}

            def one(_):
                k = state["k"]
                if in_refs:
                    fmu.set_real(in_refs, [2e-5, -1e-5, 3e-5])
                fmu.step(k * 1.0, 1.0)
                fmu.get_real(outputs)
                state["k"] = k + 1
            rows.append((f"{model} FMU via FMPy (set inputs + doStep + get {len(outputs)} outputs)",
                         per_step(one, n), None))

    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  us/step  budget")
    for name, us, budget in rows:
        verdict = "" if budget is None else f"{budget:5.0f}  {'ok' if us <= budget else 'OVER'}"
        print(f"{name:<{width}}  {us:7.1f}  {verdict}")


if __name__ == "__main__":
    main()
