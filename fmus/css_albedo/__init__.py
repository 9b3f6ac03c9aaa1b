"""Albedo maps, the albedo integral (paper Eq. 1-4, 6) and the CSS constellation (Eq. 5-8, 25)."""

from .maps import AlbedoMap, AlbedoMapError
from .integral import AlbedoIntegrator, GeometryError, albedo_ratio

__all__ = ["AlbedoMap", "AlbedoMapError", "AlbedoIntegrator", "GeometryError", "albedo_ratio"]
