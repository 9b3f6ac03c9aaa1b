"""albedo-cosim models: each FMU is a pure-numpy core plus a thin pythonfmu slave module.

Sub-packages (who may import whom, see docs/design.md):

- ``fmus.common``: time, frames, attitude math, constants; imports nothing of the project.
- ``fmus.orbit_env``: SGP4 orbit, sun, eclipse, IGRF field, rigid-body truth attitude and sensors.
- ``fmus.css_albedo``: albedo maps, the albedo integral and the CSS constellation.
- ``fmus.estimators``: the AR albedo estimator and the attitude filters.

``fmus.slavekit`` is the FMI plumbing shared by the slave modules; it is the only module under
``fmus`` that imports pythonfmu besides the slave modules themselves, and ``fmus.slavekit3`` (its
FMI 3.0 declarations, for the copy of the package inside an FMI 3.0 FMU) the only one that
imports pythonfmu3. ``fmus._fmi`` says which of the two a copy of the package is for.
"""

__version__ = "0.1.0"
