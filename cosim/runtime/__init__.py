"""The co-simulation runtime: FMUs built and cached (build, fmucache), instantiated through FMPy
(fmi), wired from a scenario file (scenario) and stepped by the master (master), every signal
logged to MCAP (mcaplog) and read back (mcapread); scenarios exported to SSP (ssp)."""
