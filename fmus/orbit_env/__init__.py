"""Orbit and environment (SGP4, sun, shadow, IGRF) and the truth attitude with its sensors."""

from .orbit import Orbit, tle_from_elements, validate_tle, TleError
from .sun import sun_position_N
from .shadow import shadow_fraction
from .igrf import Igrf, IgrfRangeError
from .rigid_body import RigidBody
from .environment import OrbitEnvironmentCore
from .truth import AttitudeTruthCore

__all__ = ["Orbit", "tle_from_elements", "validate_tle", "TleError", "sun_position_N",
           "shadow_fraction", "Igrf", "IgrfRangeError", "RigidBody", "OrbitEnvironmentCore",
           "AttitudeTruthCore"]
