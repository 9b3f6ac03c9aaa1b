"""albedo-cosim models: each FMU is a pure-numpy core plus a thin pythonfmu slave module.

Sub-packages (who may import whom, see docs/design.md):

- ``fmus.common``: time, frames, attitude math, constants; imports nothing of the project.
- ``fmus.orbit_env``: SGP4 orbit, sun, eclipse, IGRF field, rigid-body truth attitude and sensors.
- ``fmus.css_albedo``: albedo maps, the albedo integral and the CSS constellation.
- ``fmus.estimators``: the AR albedo estimator and the attitude filters.

``fmus.slavekit`` is the FMI plumbing shared by the slave modules; it is the only module under
``fmus`` that imports pythonfmu besides the slave modules themselves.
"""

__version__ = "0.1.0"
