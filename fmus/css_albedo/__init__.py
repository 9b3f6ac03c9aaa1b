"""Albedo maps, the albedo integral (paper Eq. 1-4, 6) and the CSS constellation (Eq. 5-7, 25; the currents, not the voltage form of Eq. 8)."""

from .maps import AlbedoMap, AlbedoMapError
from .integral import AlbedoIntegrator, GeometryError, albedo_ratio

__all__ = ["AlbedoMap", "AlbedoMapError", "AlbedoIntegrator", "GeometryError", "albedo_ratio"]
