"""CERES monthly NetCDF products as albedo maps: albedo = upward TOA shortwave / incoming solar.

Read with netCDF4 or h5py when installed (NetCDF-4 files, as NASA distributes EBAF-TOA and
SYN1deg), else with scipy (NetCDF-3 classic files). Variable names tried, in order (first found):

- all-sky upward SW: ``toa_sw_all_mon`` (EBAF-TOA, SSF1deg, SYN1deg)
- clear-sky upward SW: ``toa_sw_clr_c_mon`` (EBAF-TOA, cloud-free areas), ``toa_sw_clr_t_mon``,
  ``toa_sw_clr_mon`` (SSF1deg / SYN1deg)
- incoming solar: ``solar_mon`` (EBAF-TOA), ``toa_solar_all_mon`` (SSF1deg / SYN1deg)

Coordinates ``lat``, ``lon`` (0..360 or -180..180, either order) and ``time`` with CF units
``days since ...`` or ``months since ...``. The monthly albedo of a cell is NaN where the solar
flux is not positive (polar night) or either flux is missing; the map is the mean of the monthly
albedos of the selected months, cells with no data left out of each mean (as the paper averages).
"""

import datetime as dt
import re

import numpy as np

SW_NAMES = {"all": ("toa_sw_all_mon",),
            "clear": ("toa_sw_clr_c_mon", "toa_sw_clr_t_mon", "toa_sw_clr_mon")}
SOLAR_NAMES = ("solar_mon", "toa_solar_all_mon")


def _error(msg):
    from .maps import AlbedoMapError
    return AlbedoMapError(msg)


def _open(path):
    """{name: (array, attrs)} reader for the variables of a NetCDF file."""
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic[:3] == b"CDF":
        from scipy.io import netcdf_file

        def read(name):
            with netcdf_file(path, "r", mmap=False) as nc:
                if name not in nc.variables:
                    return None
                var = nc.variables[name]
                data = np.array(var.data, dtype=float)
                attrs = {k: (v.decode() if isinstance(v, bytes) else v)
                         for k, v in var._attributes.items()}
                return data, attrs
        return read
    if magic == b"\x89HDF":
        try:
            import netCDF4

            def read(name):
                with netCDF4.Dataset(path) as nc:
                    if name not in nc.variables:
                        return None
                    var = nc.variables[name]
                    var.set_auto_mask(False)
                    return (np.array(var[:], dtype=float),
                            {k: var.getncattr(k) for k in var.ncattrs()})
            return read
        except ImportError:
            pass
        try:
            import h5py
        except ImportError:
            raise _error(f"{path} is a NetCDF-4 file: install netCDF4 or h5py to read it "
                         "(pip install h5py)") from None

        def read(name):
            with h5py.File(path, "r") as h5:
                if name not in h5:
                    return None
                var = h5[name]
                attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in var.attrs.items()}
                return np.array(var[()], dtype=float), attrs
        return read
    raise _error(f"{path}: not a NetCDF file (unknown signature {magic!r})")


def _masked(data, attrs):
    a = np.array(data, dtype=float)
    for key in ("_FillValue", "missing_value"):
        if key in attrs:
            fill = np.atleast_1d(np.array(attrs[key], dtype=float))
            for value in fill:
                a[a == value] = np.nan
    scale, offset = attrs.get("scale_factor"), attrs.get("add_offset")
    if scale is not None:
        a = a * float(np.atleast_1d(scale)[0])
    if offset is not None:
        a = a + float(np.atleast_1d(offset)[0])
    a[np.abs(a) > 1e20] = np.nan
    return a


def _months(time, attrs, path):
    """(year, month) of each time value from CF units."""
    units = str(attrs.get("units", ""))
    m = re.match(r"\s*(days|hours|months)\s+since\s+(\d{4})-(\d{1,2})-(\d{1,2})", units)
    if m is None:
        raise _error(f"{path}: time units {units!r} are not 'days/hours/months since YYYY-MM-DD'")
    kind, y, mo, d = m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(4))
    origin = dt.datetime(y, mo, d)
    out = []
    for value in np.atleast_1d(time):
        if kind == "months":
            total = (y * 12 + mo - 1) + int(round(value))
            out.append((total // 12, total % 12 + 1))
        else:
            days = value / 24.0 if kind == "hours" else value
            when = origin + dt.timedelta(days=float(days))
            out.append((when.year, when.month))
    return out


def read_ceres_monthly(path, sky="all", months=None, years=None, sw_variable=None,
                       solar_variable=None):
    """(albedo (n_lat, n_lon) south->north, west->east; lat edges [deg]; lon0 [deg]; label).

    ``sky``: "all" or "clear"; ``months``: None (all), a month 1..12, a season name "DJF",
    "MAM", "JJA", "SON", or a sequence of months; ``years``: None, a year or (first, last).
    """
    if sky not in SW_NAMES:
        raise _error(f"sky={sky!r}: choose 'all' or 'clear'")
    read = _open(path)
    wanted_months, (first, last) = _wanted_months(months), _wanted_years(years)

    def variable(candidates, what):
        for name in candidates:
            found = read(name)
            if found is not None:
                return name, _masked(*found)
        raise _error(f"{path}: no {what} variable; tried {list(candidates)} (pass "
                     f"{'sw_variable' if 'shortwave' in what else 'solar_variable'}=...)")

    sw_name, sw = variable((sw_variable,) if sw_variable else SW_NAMES[sky],
                           f"{sky}-sky upward TOA shortwave")
    solar_name, solar = variable((solar_variable,) if solar_variable else SOLAR_NAMES,
                                 "incoming solar")
    lat, lon, time = read("lat"), read("lon"), read("time")
    if lat is None or lon is None:
        raise _error(f"{path}: needs 'lat' and 'lon' coordinate variables")
    lat, lon = lat[0].ravel(), lon[0].ravel()
    if sw.ndim == 2:
        sw, solar = sw[None], solar[None]
        stamps = [(0, 0)]
        selected = np.array([True])
    else:
        if time is None:
            raise _error(f"{path}: {sw_name} has a time axis but there is no 'time' variable")
        stamps = _months(time[0], time[1], path)
        selected = np.array([(mo in wanted_months) and first <= y <= last for y, mo in stamps])
    if sw.shape != solar.shape or sw.shape[1:] != (lat.size, lon.size):
        raise _error(f"{path}: {sw_name} {sw.shape} and {solar_name} {solar.shape} do not match "
                     f"(time, lat {lat.size}, lon {lon.size})")
    if not selected.any():
        raise _error(f"{path}: no month matches months={months!r}, years={years!r} "
                     f"(the file covers {stamps[0]} to {stamps[-1]})")
    albedo = _mean_albedo(sw[selected], solar[selected])
    albedo, edges, lon0 = _oriented(albedo, lat, lon, path)
    n = int(selected.sum())
    label = f"{path.name if hasattr(path, 'name') else path}: {sky} sky, {n} month(s)"
    return albedo, edges, lon0, label


def _wanted_months(months):
    """The set of months 1..12 that ``months`` names (see read_ceres_monthly)."""
    from . import lookup

    season_names = {"DJF": 1, "MAM": 2, "JJA": 3, "SON": 4}
    if months is None:
        wanted = set(range(1, 13))
    elif isinstance(months, str):
        if months.upper() not in season_names:
            raise _error(f"months={months!r}: a season is one of {sorted(season_names)}")
        wanted = set(lookup.SEASONS[season_names[months.upper()]])
    elif isinstance(months, int):
        wanted = {months}
    else:
        wanted = set(months)
    if not wanted <= set(range(1, 13)):
        raise _error(f"months={months!r}: months are 1..12")
    return wanted


def _wanted_years(years):
    """(first, last) year of ``years``: None (all), a year or a pair."""
    if years is None:
        return -10**9, 10**9
    if isinstance(years, int):
        return years, years
    first, last = years
    return first, last


def _mean_albedo(sw, solar):
    """Per cell, the mean over the months of upward shortwave over incoming solar (months with no
    sun or no data left out; NaN where none is left)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        monthly = np.where(solar > 0.0, sw / solar, np.nan)
    monthly[monthly < 0.0] = np.nan
    counts = np.sum(np.isfinite(monthly), axis=0)
    with np.errstate(invalid="ignore"):
        return np.where(counts > 0, np.nansum(monthly, axis=0) / np.maximum(counts, 1), np.nan)


def _oriented(albedo, lat, lon, path):
    """(albedo, latitude edges, first longitude edge): latitudes south->north, longitudes
    west->east from -180 deg; the grid must be regular."""
    if lat[0] > lat[-1]:
        albedo, lat = albedo[::-1], lat[::-1]
    order = np.argsort((lon + 180.0) % 360.0 - 180.0, kind="stable")
    lon_sorted = ((lon + 180.0) % 360.0 - 180.0)[order]
    albedo = albedo[:, order]
    step_lat = np.diff(lat)
    if not np.allclose(step_lat, step_lat[0]) or not np.allclose(np.diff(lon_sorted), 360.0 / lon.size):
        raise _error(f"{path}: the grid is not regular in latitude and longitude")
    edges = np.concatenate([[lat[0] - step_lat[0] / 2], lat + step_lat[0] / 2])
    edges = np.clip(edges, -90.0, 90.0)
    return albedo, edges, float(lon_sorted[0] - 180.0 / lon.size)
