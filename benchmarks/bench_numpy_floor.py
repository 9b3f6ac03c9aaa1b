"""What bounds the AR step per photodiode in numpy: the cost of the cheapest numpy call on rows of
24 photodiodes here, times the calls the step makes, beside the step itself in the same run.

    python benchmarks/bench_numpy_floor.py

The step (``PhotodiodeAlbedoCore.step`` on bench_estimators.py's input: sunlit, an uncertain
attitude one step old) makes CALLS numpy calls (ufuncs, reductions, products, list conversions;
counted in the code, docs/photodiodes.md "The AR step (issue 22)") besides its slice copies and its
24 Python ``erfc`` calls. Each line: best and median of 11 repeats of 2000 steps [us].
"""

import numpy as np

from timing import per_step_spread

CALLS = 72                        # numpy calls in one AR step per photodiode (see the docstring)
STEPS, REPEATS = 2000, 11


def floor_step(a, b, out, calls):
    """``calls`` products of two contiguous (24,) rows into a third: the cheapest numpy call."""
    multiply = np.multiply
    for _ in range(calls):
        multiply(a, b, out=out)


def main():
    from fmus.common.attitude import mrp_rotate
    from fmus.css_albedo.constellation import Constellation
    from fmus.estimators import ar, css_model

    c = Constellation.default()
    s_N = (np.array([0.6, 0.7, 0.38]) / np.linalg.norm([0.6, 0.7, 0.38])).tolist()
    sigma, omega = [0.1, 0.2, 0.3], [0.05, -0.03, 0.02]
    r = [7.1e6 * v for v in s_N]
    currents = [v + 0.01 for v in css_model.direct_currents(c, mrp_rotate(sigma, s_N), 1.0)]
    pd = ar.PhotodiodeAlbedoCore(c, attitude_lag=1.0)
    a, b, out = np.random.default_rng(1).random((3, len(c)))
    wide, col = np.ones((2, 3, len(c))), np.ones((2, 1, len(c)))
    rows = [
        ("one product of two (24,) rows, out=", lambda k: np.multiply(a, b, out=out), 1),
        ("one product with a Python float, out=", lambda k: np.multiply(a, 0.5, out=out), 1),
        ("one broadcast product (2,3,24)*(2,1,24)", lambda k: np.multiply(wide, col, out=wide), 1),
        (f"{CALLS} products of two (24,) rows", lambda k: floor_step(a, b, out, CALLS), CALLS),
        ("the AR step per photodiode", lambda k: pd.step(currents, sigma, s_N, 1.0, 1.496e11, r,
                                                          omega, (1e-6, 1e-6, 1e-6)), None),
    ]
    width = max(len(name) for name, _, _ in rows)
    print(f"{'what':<{width}}  best us  median")
    for name, func, _ in rows:
        best, median = per_step_spread(func, STEPS, REPEATS)
        print(f"{name:<{width}}  {best:7.2f}  {median:6.2f}")


if __name__ == "__main__":
    main()
