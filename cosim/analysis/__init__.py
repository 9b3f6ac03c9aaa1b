"""The paper's tools on top of the runtime: errors from the logs (evaluate), the paper's tables
through the co-simulation (tables), the Scenario 1 sweeps (sweeps), Monte Carlo campaigns on
Dask (montecarlo), the one-command reproduction (reproduce); the paper's own numbers in one
place (reference)."""
