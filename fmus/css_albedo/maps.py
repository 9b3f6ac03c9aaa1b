"""Albedo maps on regular latitude-longitude grids of a spherical planet.

An :class:`AlbedoMap` holds albedo fractions (0..1) on cells bounded by latitude edges and by
equally spaced longitudes, east-positive, in the planet-fixed frame. Cells without data hold NaN
and are ignored by the albedo integral, as in the paper (Sec. V.A).

Readers (:meth:`AlbedoMap.from_file` picks one by the file's ending or content):

- CERES / TES CSV (the layout of ``shared/data/albedo``): no header, row i is the latitude band
  centred at -89.5 + i deg (row 0 is the SOUTH pole band), column j the longitude band centred at
  -179.5 + j deg; any grid n_lat x n_lon with 180/n_lat = 360/n_lon degrees per cell is accepted.
- TOMS ``.dat`` reflectivity in percent: 288 lines of 180 values. Its orientation, found from the
  data (see ``tests/test_albedo_maps.py``): each line is one longitude band, line 0 centred at
  -179.375 deg, going east in 1.25 deg steps; within a line, value 0 is the band at 89.5 N, going
  south. Values are divided by 100.
- CERES monthly NetCDF (EBAF-TOA or SYN1deg, as downloaded from NASA): albedo = upward TOA
  shortwave / incoming solar, per month and cell, then averaged over the months selected (a month,
  a season, a range of years, or all); all-sky or clear-sky.
"""

from pathlib import Path

import numpy as np

from ..common.errors import ConfigError
from . import lookup

#: values at or beyond these are fill values of the usual products (CERES uses -999 and 3.4e38)
_FILL_ABS = 1e20


class AlbedoMapError(ConfigError):
    """An albedo map file is unreadable, malformed, empty or in the wrong units."""


def _clean(values, name, percent=False):
    """Float array with no-data cells (NaN, negative, fill values) set to NaN; checked for range."""
    a = np.array(values, dtype=float)
    a[~np.isfinite(a) | (a < 0.0) | (np.abs(a) >= _FILL_ABS) | (a <= -900.0)] = np.nan
    if percent:
        a = a / 100.0
    if np.all(np.isnan(a)):
        raise AlbedoMapError(f"{name}: every cell is empty (NaN, negative or a fill value); "
                             "the map holds no albedo data")
    top = np.nanmax(a)
    if top > 1.0:
        hint = (" It looks like percent: TOMS reflectivity files end in .dat and are read as "
                "percent; convert a CSV to fractions (divide by 100).") if top <= 100.0 else ""
        raise AlbedoMapError(f"{name}: values up to {top:g} but an albedo is a fraction in "
                             f"[0, 1].{hint}")
    return a


def _parse_csv(path):
    """(rows, columns) floats of a CSV grid; empty fields are NaN."""
    try:
        rows = [line.split(",") for line in path.read_text().splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise AlbedoMapError(f"{path}: cannot read the albedo map ({exc})") from None
    if not rows:
        raise AlbedoMapError(f"{path}: the file is empty")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise AlbedoMapError(f"{path}: rows have different numbers of values {sorted(widths)}; "
                             "a map is a rectangular grid")
    try:
        return np.array([[float(v) if v.strip() else np.nan for v in r] for r in rows])
    except ValueError as exc:
        raise AlbedoMapError(f"{path}: not a numeric CSV grid ({exc})") from None


def _parse_toms(path):
    """(lines, values) floats of a TOMS ``.dat`` file."""
    try:
        return np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as exc:
        raise AlbedoMapError(f"{path}: cannot read the TOMS file ({exc})") from None


class AlbedoMap:
    """Albedo on a regular lat/lon grid. Build with ``from_file``, ``from_csv``, ``from_toms``,
    ``from_netcdf``, ``constant``, ``lookup_table`` or the constructor.

    ``AlbedoMap(albedo, lat_edges_deg=None, lon0_deg=-180.0, name="")``: ``albedo`` (n_lat, n_lon)
    fractions, south to north and west to east from ``lon0_deg`` (the western edge of column 0);
    ``lat_edges_deg`` (n_lat + 1,) ascending, default equal bands from -90 to 90.
    """

    def __init__(self, albedo, lat_edges_deg=None, lon0_deg=-180.0, name="", source=""):
        a = np.asarray(albedo, dtype=float)
        if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
            raise AlbedoMapError(f"{name or 'albedo map'}: expected a 2-D grid (n_lat, n_lon), "
                                 f"got shape {a.shape}")
        n_lat, n_lon = a.shape
        if lat_edges_deg is None:
            lat_edges_deg = np.linspace(-90.0, 90.0, n_lat + 1)
        edges = np.asarray(lat_edges_deg, dtype=float)
        if edges.shape != (n_lat + 1,) or np.any(np.diff(edges) <= 0) or edges[0] < -90 or edges[-1] > 90:
            raise AlbedoMapError(f"{name or 'albedo map'}: lat_edges_deg must be {n_lat + 1} "
                                 "ascending values within [-90, 90]")
        self.albedo = _clean(a, name or "albedo map")
        self.lat_edges_deg = edges
        self.lon0_deg = float(lon0_deg)
        self.name = name
        self.source = source
        self._integrators = {}

    # --- shape ------------------------------------------------------------------------------------
    @property
    def shape(self):
        return self.albedo.shape

    @property
    def lat_deg(self):
        """[deg] (n_lat,) latitude of each row's centre."""
        return 0.5 * (self.lat_edges_deg[1:] + self.lat_edges_deg[:-1])

    @property
    def lon_deg(self):
        """[deg] (n_lon,) longitude of each column's centre, in [-180, 180)."""
        n_lon = self.shape[1]
        lon = self.lon0_deg + (np.arange(n_lon) + 0.5) * 360.0 / n_lon
        return (lon + 180.0) % 360.0 - 180.0

    def mean(self):
        """Area-weighted mean albedo over the cells with data."""
        weights = np.diff(np.sin(np.radians(self.lat_edges_deg)))[:, None] * np.ones(self.shape[1])
        ok = np.isfinite(self.albedo)
        return float(np.sum(self.albedo[ok] * weights[ok]) / np.sum(weights[ok]))

    def value_at(self, lat_deg, lon_deg):
        """Albedo of the cell holding (lat_deg, lon_deg) [deg] (NaN where no data)."""
        i = int(np.clip(np.searchsorted(self.lat_edges_deg, lat_deg, side="right") - 1,
                        0, self.shape[0] - 1))
        j = int(((lon_deg - self.lon0_deg) % 360.0) // (360.0 / self.shape[1])) % self.shape[1]
        return float(self.albedo[i, j])

    def __repr__(self):
        return (f"AlbedoMap({self.name!r}, {self.shape[0]}x{self.shape[1]}, "
                f"mean {self.mean():.3f})")

    # --- constructors -----------------------------------------------------------------------------
    @classmethod
    def constant(cls, albedo, n_lat=180, n_lon=360):
        """A uniform map of ``albedo`` (fraction) on an n_lat x n_lon grid (default 1x1 deg)."""
        if not (0.0 <= float(albedo) <= 1.0):
            raise AlbedoMapError(f"albedo_constant={albedo} must be a fraction in [0, 1]")
        return cls(np.full((n_lat, n_lon), float(albedo)), name=f"constant {float(albedo):g}",
                   source="constant")

    @classmethod
    def lookup_table(cls, sky="clear", season=1, n_lat=180, n_lon=360):
        """The paper's Table 1 (``sky="clear"``) or Table 2 (``"all"``) zonal map for a season 1..4."""
        if sky not in lookup.TABLES:
            raise AlbedoMapError(f"lookup sky={sky!r}: choose 'clear' (Table 1) or 'all' (Table 2)")
        if season not in lookup.SEASONS:
            raise AlbedoMapError(f"lookup season={season!r}: choose 1 (DJF), 2 (MAM), 3 (JJA) or "
                                 "4 (SON)")
        lat = np.linspace(-90.0, 90.0, n_lat + 1)
        centres = 0.5 * (lat[1:] + lat[:-1])
        column = np.array([lookup.zone_albedo(phi, sky, season) for phi in centres])
        return cls(np.repeat(column[:, None], n_lon, axis=1), lat,
                   name=f"Table {1 if sky == 'clear' else 2} lookup, {sky} sky, season {season}",
                   source="paper Table 1/2")

    @classmethod
    def from_csv(cls, path, name=None):
        """CERES/TES CSV in the layout of ``shared/data/albedo`` (south-first rows); parsed once
        per file content (:func:`fmus.css_albedo.data.parsed_grid`)."""
        from .data import parsed_grid

        path = Path(path)
        label = name or path.name
        values = parsed_grid(path, _parse_csv)
        n_lat, n_lon = values.shape
        if n_lat * 2 != n_lon:
            raise AlbedoMapError(f"{path}: {n_lat} rows x {n_lon} columns is not a global grid "
                                 "of square cells (expected n_lon = 2 n_lat, e.g. 180 x 360)")
        return cls(_clean(values, str(path)), name=label, source=str(path))

    @classmethod
    def from_toms(cls, path, name=None):
        """TOMS reflectivity ``.dat`` (percent; 288 longitude lines x 180 latitudes, north first)."""
        from .data import parsed_grid

        path = Path(path)
        values = parsed_grid(path, _parse_toms)
        if values.shape != (288, 180):
            raise AlbedoMapError(f"{path}: a TOMS 1.25x1 deg file has 288 lines of 180 values, "
                                 f"got {values.shape[0]} x {values.shape[1]}")
        grid = values.T[::-1]               # (lat south->north, lon west->east from -180)
        return cls(_clean(grid, str(path), percent=True), name=name or path.name,
                   source=str(path))

    @classmethod
    def from_netcdf(cls, path, sky="all", months=None, years=None, sw_variable=None,
                    solar_variable=None, name=None):
        """A CERES monthly NetCDF product (see :mod:`fmus.css_albedo.netcdf`)."""
        from .netcdf import read_ceres_monthly

        grid, lat_edges, lon0, label = read_ceres_monthly(
            path, sky=sky, months=months, years=years, sw_variable=sw_variable,
            solar_variable=solar_variable)
        return cls(grid, lat_edges, lon0, name=name or label, source=str(path))

    @classmethod
    def from_file(cls, path, **kwargs):
        """Read a map file by its ending (.csv, .dat, .nc/.nc4) or, for a bare name known to
        ``albedo-cosim data list``, from the data folders (see :mod:`fmus.css_albedo.data`)."""
        from .data import resolve

        path = resolve(path)
        suffix = path.suffix.lower()
        if suffix == ".csv":
            return cls.from_csv(path, **kwargs)
        if suffix == ".dat":
            return cls.from_toms(path, **kwargs)
        if suffix in (".nc", ".nc4", ".cdf", ".h5"):
            return cls.from_netcdf(path, **kwargs)
        raise AlbedoMapError(f"{path}: unknown albedo map format {suffix!r}; use a CERES/TES "
                             ".csv, a TOMS .dat or a CERES NetCDF .nc file")

    # --- the integral ------------------------------------------------------------------------------
    def integrator(self, radius):
        """The precomputed :class:`~fmus.css_albedo.integral.AlbedoIntegrator` for ``radius`` [m]."""
        from .integral import AlbedoIntegrator

        key = float(radius)
        if key not in self._integrators:
            self._integrators[key] = AlbedoIntegrator(self, key)
        return self._integrators[key]


def default_map(date_month=6, say=print):
    """The embedded default map: the paper's Table 1 (clear sky) for the season of ``date_month``.

    ``say`` receives one line telling that the embedded map is used (the program says so)."""
    season = lookup.season_of_month(date_month)
    amap = AlbedoMap.lookup_table("clear", season)
    if say is not None:
        say(f"albedo map: no map file given; using the embedded {amap.name} "
            "(set albedo_map_file or ALBEDO_COSIM_DATA for CERES maps)")
    return amap


__all__ = ["AlbedoMap", "AlbedoMapError", "default_map"]
