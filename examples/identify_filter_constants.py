"""Identify the estimators' albedo-error constants on seeds the tables do not score.

    python examples/identify_filter_constants.py [--seeds 11,12,13] [--stop-time 1000]

Tables 4 and 5 score seeds 1-3 (and report seeds 4-6 beside them); the constants come from these
other seeds of the same scenarios, each a statistic of the logged signals (docs/models.md says how
each is used):

- paper-attitude-model4, the photodiodes the sun lights (n . s_B >= cos fov, the sun visible):
  the error of the albedo Model 4 removes, e = I_albedo(truth) - I_albedo(Model 4); its size
  relative to the removed albedo, rel = sqrt(sum e^2 / sum a^2) (``albedo_rel_std``), and its
  correlation time tau = -1 s / ln(rho), rho its step-to-step correlation on a photodiode that
  stays lit (``albedo_error_tau``);
- the same on the photodiodes the sun does not light, where Model 4 removes some albedo (the
  calibrating filter's dark readings: ``albedo_dark_rel_std``, ``albedo_dark_tau``);
- the same for the summed vector (Eq. 25): the per-component RMS of albedo_B(truth) -
  albedo_B(Model 4) (``css_model_std``) and its correlation time (``css_model_tau``);
- the reference albedo currents of every photodiode while the sunlit ground is in view: their
  step changes d, the lag-1 correlation rho_d (``trend_tau`` = -1 s / ln(rho_d)) and the RMS of
  d per second (``rate_std``), the AR estimator's prior;
- paper-attitude-ar, the lit photodiodes: the AR estimate's error against its own posterior
  variance, mean(e^2) / mean(var) (1 for an honest variance) and the error's correlation time
  (``albedo_var_tau``: the variance the AR hands the filter persists like that); with the
  paper's AR on the summed vector, its error per component (``css_model_std`` and
  ``css_model_tau`` of that scenario's filter on the vector path).

Each correlation time tau is that of the AR(1) error whose white-noise equivalent
(1 + r) / (1 - r), r = exp(-1 s / tau), equals the error's own, 1 + 2 sum_k rho_k: its
autocorrelations at lags of k steps (all samples of all seeds pooled) summed up to the first that
is not positive. (The step-to-step correlation rho_1 alone, an AR(1) assumption, leaves out the
slow part of an error such as Model 4's; it is printed beside.)
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim import run_scenario                            # noqa: E402
from cosim.analysis.reproduce import maps_or_exit                     # noqa: E402
from fmus.css_albedo.constellation import Constellation       # noqa: E402


def _lit(log):
    """(n, k) bool: the photodiodes the sun lights, with the sun visible."""
    c = Constellation.default()
    css, orbit = log.instance("css"), log.instance("orbit")
    cosine = css["sHat_B"] @ c.normals_B.T
    return (cosine >= np.maximum(c.cos_fov, 1e-12)) & (orbit["shadow"][:, None] >= 0.05)


LAGS = 600                  # [steps] the longest lag of the autocorrelations summed


class Pooled:
    """Sums over the seeds: the statistics are those of all samples together."""

    def __init__(self):
        self.sums = {}

    def add(self, name, **values):
        entry = self.sums.setdefault(name, {})
        for key, v in values.items():
            entry[key] = entry.get(key, 0.0) + float(v)

    def pairs(self, name, e, mask, lags=LAGS):
        """Add the products of the series e (n, k) with itself ``lag`` steps later, where
        ``mask`` holds at both, for lag = 1 .. lags."""
        for lag in range(1, lags + 1):
            both = mask[lag:] & mask[:-lag]
            a, b = e[lag:][both], e[:-lag][both]
            self.add(f"{name} {lag}", ab=(a * b).sum(), aa=(a * a).sum(), bb=(b * b).sum())

    def rho(self, name, lag):
        s = self.sums[f"{name} {lag}"]
        return s["ab"] / math.sqrt(s["aa"] * s["bb"]) if s["aa"] * s["bb"] > 0 else 0.0

    def tau(self, name):
        """([s] the correlation time whose AR(1) white-noise equivalent (1 + r) / (1 - r),
        r = exp(-1 s / tau), is the series' own, 1 + 2 sum_k rho_k (its autocorrelations summed
        up to the first that is not positive: the variance of a long mean of it is that many
        times the white noise's), and rho_1) of the pooled pairs."""
        total = 1.0
        for lag in range(1, LAGS + 1):
            r = self.rho(name, lag) if f"{name} {lag}" in self.sums else 0.0
            if r <= 0.0:
                break
            total += 2.0 * r
        r = (total - 1.0) / (total + 1.0)
        return (-1.0 / math.log(r) if 0.0 < r < 1.0 else 0.0), self.rho(name, 1)


def model4_statistics(log, pool):
    """The Model 4 error on the lit photodiodes and on the vector, and the reference albedo's
    step changes, into ``pool``."""
    css, model = log.instance("css"), log.instance("model4")
    lit = _lit(log)
    e = np.where(lit, css["I_albedo"] - model["I_albedo"], 0.0)
    pool.add("model4", ee=(e ** 2).sum(), aa=(model["I_albedo"][lit] ** 2).sum(), n=lit.sum())
    pool.pairs("model4 pairs", e, lit)
    # the photodiodes the sun does not light, where Model 4 removes some albedo (the day side)
    dark = ~_lit(log) & (model["I_albedo"] > 0.0)
    e = np.where(dark, css["I_albedo"] - model["I_albedo"], 0.0)
    pool.add("model4 dark", ee=(e ** 2).sum(), aa=(model["I_albedo"][dark] ** 2).sum(),
             mean=e.sum(), n=dark.sum())
    pool.pairs("model4 dark pairs", e, dark)
    sun = log.instance("orbit")["shadow"] >= 0.05
    v = css["albedo_B"][sun] - model["albedo_B"][sun]
    pool.add("vector model4", vv=(v ** 2).sum(), n=v.size)
    pool.pairs("vector model4 pairs", v, np.ones_like(v, dtype=bool))
    seen = css["I_albedo"] > 0.0
    valid = seen[1:] & seen[:-1]                    # a step change between two seen samples
    d = np.diff(css["I_albedo"], axis=0)
    pool.add("steps", dd=(d[valid] ** 2).sum(), n=valid.sum())
    pool.pairs("steps pairs", np.where(valid, d, 0.0), valid, lags=1)


def ar_statistics(log, pool):
    """The AR estimate's error on the lit photodiodes against its posterior variance."""
    css, ar = log.instance("css"), log.instance("ar")
    lit = _lit(log)
    e = np.where(lit, ar["I_albedo_est"] - css["I_albedo"], 0.0)
    pool.add("ar", ee=(e ** 2).sum(), var=ar["I_albedo_var"][lit].sum(), n=lit.sum())
    pool.pairs("ar pairs", e, lit)


def vector_ar_statistics(log, pool):
    """The residual of the paper's AR on the summed vector (what the vector path's filter sees)."""
    sun = log.instance("orbit")["shadow"] >= 0.05
    v = log.instance("ar")["albedo_est_B"][sun] - log.instance("css")["albedo_B"][sun]
    pool.add("vector ar", vv=(v ** 2).sum(), n=v.size)
    pool.pairs("vector ar pairs", v, np.ones_like(v, dtype=bool))


def report(pool):
    """(parameter, value, how) rows of the identified constants."""
    s = pool.sums
    rows = [("albedo_rel_std", math.sqrt(s["model4"]["ee"] / s["model4"]["aa"]),
             "RMS of the Model 4 error on lit photodiodes / RMS of the removed albedo")]
    tau, rho = pool.tau("model4 pairs")
    rows.append(("albedo_error_tau [s]", tau, f"rho_1 = {rho:.4f} of that error"))
    d = s["model4 dark"]
    rows.append(("albedo_dark_rel_std", math.sqrt(d["ee"] / d["aa"]),
                 f"the same on the photodiodes the sun does not light (mean error "
                 f"{1e3 * d['mean'] / d['n']:.1f} mA)"))
    tau, rho = pool.tau("model4 dark pairs")
    rows.append(("albedo_dark_tau [s]", tau, f"rho_1 = {rho:.4f} of that error"))
    rows.append(("css_model_std (model4) [A]", math.sqrt(s["vector model4"]["vv"]
                                                         / s["vector model4"]["n"]),
                 "RMS per component of the Model 4 error on the summed vector"))
    tau, rho = pool.tau("vector model4 pairs")
    rows.append(("css_model_tau (model4) [s]", tau, f"rho_1 = {rho:.5f}"))
    rows.append(("css_model_std (ar) [A]", math.sqrt(s["vector ar"]["vv"] / s["vector ar"]["n"]),
                 "RMS per component of the vector AR's error"))
    tau, rho = pool.tau("vector ar pairs")
    rows.append(("css_model_tau (ar) [s]", tau, f"rho_1 = {rho:.5f}"))
    tau, rho = pool.tau("steps pairs")
    tau = -1.0 / math.log(rho)            # the prior is an AR(1) of the step changes: rho_1
    rows.append(("trend_tau [s]", tau, f"rho_1 = {rho:.4f} of the reference's step changes"))
    rows.append(("rate_std [A/s]", math.sqrt(s["steps"]["dd"] / s["steps"]["n"]),
                 "RMS of the reference's step changes per second"))
    rows.append(("albedo_var_scale", s["ar"]["ee"] / s["ar"]["var"],
                 "the AR error^2 / its variance on the lit photodiodes (1: an honest variance)"))
    tau, rho = pool.tau("ar pairs")
    rows.append(("albedo_var_tau [s]", tau, f"rho_1 = {rho:.4f} of the AR's error"))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="11,12,13")
    parser.add_argument("--stop-time", type=float, default=1000.0)
    args = parser.parse_args()
    maps_or_exit("examples/identify_filter_constants.py")
    pool = Pooled()
    vector = ["ar.measurement=\"vector\"", "filter.css_measurement=\"vector\""]
    for seed in map(int, args.seeds.split(",")):
        model4_statistics(run_scenario("paper-attitude-model4", seed=seed,
                                       stop_time=args.stop_time), pool)
        ar_statistics(run_scenario("paper-attitude-ar", seed=seed, stop_time=args.stop_time),
                      pool)
        vector_ar_statistics(run_scenario("paper-attitude-ar", seed=seed,
                                          stop_time=args.stop_time, overrides=vector), pool)
    print(f"seeds {args.seeds}, first {args.stop_time:g} s, pooled")
    for name, value, how in report(pool):
        print(f"{name:28s} {value:10.4g}   {how}")


if __name__ == "__main__":
    main()
