"""Shared by all FMUs: constants, UTC time, Earth rotation, attitude math, configuration errors."""
