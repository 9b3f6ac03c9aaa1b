"""The FMI version this copy of the package declares its slaves for.

2 in the source tree (pythonfmu, FMI 2.0); a build for FMI 3.0 writes ``FMI_VERSION = 3`` into
its private copy of the package (cosim/runtime/build.py), whose slaves then derive from
pythonfmu3's ``Fmi3Slave`` and declare vectors as arrays (:mod:`fmus.slavekit3`).
"""

FMI_VERSION = 2
