"""Albedo maps: the CSV and TOMS layouts (orientation checked on the data), NetCDF, lookups, errors,
the binary copy a text map is read from after its first parse."""

import math

import numpy as np
import pytest

from conftest import ALBEDO_DATA
from fmus.css_albedo import AlbedoMap, AlbedoMapError
from fmus.css_albedo import data as catalog
from fmus.css_albedo import maps
from fmus.css_albedo.lookup import TABLES, season_of_month

needs_data = pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")


@pytest.fixture(autouse=True)
def data_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))


def _box_mean(amap, lat0, lat1, lon0, lon1):
    lat, lon = amap.lat_deg, amap.lon_deg
    rows = (lat >= lat0) & (lat <= lat1)
    cols = (lon >= lon0) & (lon <= lon1)
    return float(np.nanmean(amap.albedo[np.ix_(rows, cols)]))


@needs_data
def test_ceres_csv_orientation_puts_the_continents_where_they_belong():
    clear = AlbedoMap.from_file("Earth_ALB_2018_CERES_Clear_1x1.csv")
    assert clear.shape == (180, 360)
    sahara = _box_mean(clear, 18, 28, 0, 20)
    atlantic = _box_mean(clear, 18, 28, -45, -30)
    antarctica = _box_mean(clear, -89, -75, -180, 180)
    arctic_ocean_summerish = _box_mean(clear, 75, 89, -180, 180)
    assert sahara > 2 * atlantic, (sahara, atlantic)
    assert antarctica > 0.6 and antarctica > arctic_ocean_summerish
    # Greenland (clear sky) is much brighter than the sea at its latitude east of Iceland
    assert _box_mean(clear, 70, 78, -45, -30) > _box_mean(clear, 68, 72, -5, 10) + 0.1


@needs_data
def test_file_statistics_match_the_data_readme():
    clear = AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_1x1.csv")
    every = AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_All_1x1.csv")
    assert abs(np.nanmin(clear.albedo) - 0.083) < 0.001 and abs(np.nanmax(clear.albedo) - 0.690) < 0.001
    assert abs(np.nanmean(clear.albedo) - 0.259) < 0.001
    assert abs(np.nanmean(every.albedo) - 0.391) < 0.001
    coarse = AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_10x10.csv")
    assert coarse.shape == (18, 36) and abs(coarse.mean() - clear.mean()) < 0.01


@needs_data
def test_toms_orientation_is_the_one_that_matches_ceres_best():
    toms = AlbedoMap.from_file("earthReflectivityMean_1p25x1.dat")
    assert toms.shape == (180, 288)
    assert 0.05 < np.nanmin(toms.albedo) and np.nanmax(toms.albedo) < 0.94
    ceres = AlbedoMap.from_file("Earth_ALB_2018_CERES_Clear_1x1.csv")
    # CERES resampled onto the TOMS cell centres
    reference = np.array([[ceres.value_at(la, lo) for lo in toms.lon_deg] for la in toms.lat_deg])
    raw = np.loadtxt(ALBEDO_DATA / "earthReflectivityMean_1p25x1.dat").T / 100.0

    def score(grid):
        a = grid - grid.mean(axis=1, keepdims=True)
        b = reference - reference.mean(axis=1, keepdims=True)
        return np.corrcoef(a.ravel(), b.ravel())[0, 1]
    chosen = score(toms.albedo)
    others = [score(raw), score(raw[::-1][:, ::-1]), score(np.roll(raw[::-1], 144, axis=1)),
              score(raw[:, ::-1])]
    assert chosen > max(others) + 0.05, (chosen, others)
    assert _box_mean(toms, -89, -75, -180, 180) > 0.8          # Antarctica in UV


def test_constant_and_lookup_maps():
    c = AlbedoMap.constant(0.29)
    assert c.shape == (180, 360) and np.all(c.albedo == 0.29)
    t = AlbedoMap.lookup_table("clear", 3)
    assert t.value_at(75, 10) == TABLES["clear"]["polar_north"][2]
    assert t.value_at(-45, 10) == TABLES["clear"]["midlatitude_south"][2]
    assert t.value_at(0.5, 100) == 0.1195
    assert AlbedoMap.lookup_table("all", 1).value_at(-80, 0) == 0.5955
    assert [season_of_month(m) for m in (12, 1, 3, 6, 9)] == [1, 1, 2, 3, 4]
    with pytest.raises(AlbedoMapError, match="albedo_constant=1.5"):
        AlbedoMap.constant(1.5)
    with pytest.raises(AlbedoMapError, match="season"):
        AlbedoMap.lookup_table("clear", 5)


def test_cells_without_data_are_ignored(tmp_path):
    grid = np.full((18, 36), 0.3)
    grid[0, :5] = np.nan
    grid[1, :5] = -1.0
    grid[2, :5] = -999.0
    path = tmp_path / "holes.csv"
    path.write_text("\n".join(",".join("" if np.isnan(v) else f"{v}" for v in row) for row in grid))
    amap = AlbedoMap.from_file(path)
    assert np.isnan(amap.albedo[:3, :5]).all() and np.isfinite(amap.albedo[3:]).all()
    assert amap.mean() == pytest.approx(0.3)


@pytest.mark.parametrize("content, words", [
    ("0.1,0.2\n0.3\n", "different numbers of values"),
    ("0.1,0.2,0.3\n0.1,0.2,0.3\n", "not a global grid"),
    ("0.1,abc\n", "not a numeric CSV grid"),
    ("", "empty"),
    ("nan,nan\n", "every cell is empty"),
    ("25.0,31.0\n", "looks like percent"),
])
def test_bad_csv_maps(tmp_path, content, words):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(AlbedoMapError, match=words) as info:
        AlbedoMap.from_file(path)
    assert "bad.csv" in str(info.value)


def test_unreadable_and_unknown_files(tmp_path):
    with pytest.raises(catalog.DataError, match="does not exist"):
        AlbedoMap.from_file(tmp_path / "missing.csv")
    binary = tmp_path / "map.csv"
    binary.write_bytes(b"\xff\xfe\x00\x01garbage")
    with pytest.raises(AlbedoMapError, match="cannot read|not a numeric"):
        AlbedoMap.from_file(binary)
    other = tmp_path / "map.png"
    other.write_bytes(b"x")
    with pytest.raises(AlbedoMapError, match="unknown albedo map format"):
        AlbedoMap.from_file(other)
    toms = tmp_path / "short.dat"
    toms.write_text("1 2 3\n")
    with pytest.raises(AlbedoMapError, match="288 lines of 180 values"):
        AlbedoMap.from_file(toms)


def _write_ceres_netcdf(path, descending_lat=False, lon_0_360=True):
    """A small CERES EBAF-like NetCDF-3 file: 2 years x 12 months on a 10-degree grid."""
    from scipy.io import netcdf_file

    lat = np.arange(-85.0, 90.0, 10.0)
    lon = np.arange(5.0, 360.0, 10.0) if lon_0_360 else np.arange(-175.0, 180.0, 10.0)
    if descending_lat:
        lat = lat[::-1]
    times = []
    sw_all = np.zeros((24, lat.size, lon.size), dtype=np.float32)
    sw_clr = np.zeros_like(sw_all)
    solar = np.zeros_like(sw_all)
    for k in range(24):
        year, month = 2017 + k // 12, k % 12 + 1
        times.append(float((np.datetime64(f"{year}-{month:02d}-15") - np.datetime64("2000-03-01"))
                           / np.timedelta64(1, "D")))
        solar[k] = 400.0
        sw_all[k] = 400.0 * (0.30 + 0.01 * month)              # all-sky albedo 0.31 .. 0.42
        sw_clr[k] = 400.0 * (0.10 + 0.01 * month + 0.05 * (year - 2017))
    solar[0, 0, :] = 0.0                                       # polar night: no albedo defined
    sw_all[1, 1, 1] = -999.0                                   # a fill value
    with netcdf_file(path, "w") as nc:
        nc.createDimension("time", 24)
        nc.createDimension("lat", lat.size)
        nc.createDimension("lon", lon.size)
        for name, values, dims in (("lat", lat, ("lat",)), ("lon", lon, ("lon",))):
            v = nc.createVariable(name, "f4", dims)
            v[:] = values
        t = nc.createVariable("time", "f8", ("time",))
        t[:] = times
        t.units = b"days since 2000-03-01 00:00:00"
        for name, values in (("toa_sw_all_mon", sw_all), ("toa_sw_clr_c_mon", sw_clr),
                             ("solar_mon", solar)):
            v = nc.createVariable(name, "f4", ("time", "lat", "lon"))
            v[:] = values
            v._FillValue = np.float32(-999.0)
            v.units = b"W m-2"


@pytest.mark.parametrize("descending_lat, lon_0_360", [(False, True), (True, False)])
def test_ceres_netcdf_month_season_years_and_sky(tmp_path, descending_lat, lon_0_360):
    path = tmp_path / "CERES_EBAF-TOA_Ed4.2_Subset_201701-201812.nc"
    _write_ceres_netcdf(path, descending_lat, lon_0_360)
    july = AlbedoMap.from_file(path, sky="all", months=7)
    assert july.shape == (18, 36)
    assert np.nanmax(np.abs(july.albedo - 0.37)) < 1e-6
    assert july.lat_deg[0] < 0 and july.lon_deg[0] == pytest.approx(-175.0)
    djf = AlbedoMap.from_netcdf(path, sky="all", months="DJF")
    assert djf.value_at(5, 5) == pytest.approx(np.mean([0.42, 0.31, 0.32]), abs=1e-6)
    # the file's first latitude row had no sun in January 2017: that month is left out of its mean
    night = 85.0 if descending_lat else -85.0
    night_row = 17 if descending_lat else 0
    assert djf.value_at(night, 5) == pytest.approx(np.mean([0.32, 0.42, 0.31, 0.32, 0.42]), abs=1e-6)
    clear_2018 = AlbedoMap.from_netcdf(path, sky="clear", months=3, years=2018)
    assert np.nanmax(np.abs(clear_2018.albedo - 0.18)) < 1e-6
    # January 2017 had no sun in the first latitude row; the 2018 January still counts
    jan = AlbedoMap.from_netcdf(path, sky="all", months=1)
    assert np.all(np.isfinite(jan.albedo[night_row])) and jan.value_at(night, 5) == pytest.approx(0.31)
    only_jan_2017 = AlbedoMap.from_netcdf(path, sky="all", months=1, years=2017)
    assert np.isnan(only_jan_2017.albedo[night_row]).all()
    assert np.isfinite(np.delete(only_jan_2017.albedo, night_row, axis=0)).all()
    average = AlbedoMap.from_netcdf(path, sky="all")
    assert np.isfinite(average.albedo).all()
    with pytest.raises(AlbedoMapError, match="no month matches"):
        AlbedoMap.from_netcdf(path, months=7, years=(2030, 2031))
    with pytest.raises(AlbedoMapError, match="no incoming solar variable"):
        AlbedoMap.from_netcdf(path, solar_variable="nothing_here")


def test_netcdf4_needs_a_reader(tmp_path):
    path = tmp_path / "v4.nc"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    import importlib.util
    if importlib.util.find_spec("h5py") or importlib.util.find_spec("netCDF4"):
        pytest.skip("a NetCDF-4 reader is installed")
    with pytest.raises(AlbedoMapError, match="install netCDF4 or h5py"):
        AlbedoMap.from_file(path)


@needs_data
def test_catalogue_names_resolve_from_the_data_folder_and_are_checked(tmp_path, monkeypatch):
    path = catalog.locate("Earth_ALB_2018_CERES_All_10x10.csv")
    assert path.parent == ALBEDO_DATA
    rows = catalog.listing()
    assert len(rows) == len(catalog.CATALOG) and all("not fetched" != r[2] for r in rows)
    # a corrupted copy in the data folder is refused with both checksums in the message
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    (bad_dir / "Earth_ALB_2018_CERES_All_10x10.csv").write_text("0.1,0.2\n")
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(bad_dir))
    with pytest.raises(catalog.DataError, match="does not match the pinned 0f81c7e3"):
        AlbedoMap.from_file("Earth_ALB_2018_CERES_All_10x10.csv")


@needs_data
def test_fetch_verifies_the_checksum_and_keeps_nothing_bad(tmp_path, monkeypatch):
    monkeypatch.delenv("ALBEDO_COSIM_DATA")
    mirror = tmp_path / "mirror"
    mirror.mkdir()
    name = "Earth_ALB_2018_CERES_Clear_10x10.csv"
    (mirror / name).write_bytes((ALBEDO_DATA / name).read_bytes() + b"\n")   # one byte more
    with pytest.raises(catalog.DataError, match="nothing was saved"):
        catalog.fetch(name, base_url=mirror.as_uri())
    assert not (catalog.cache_dir() / name).exists()
    assert list(catalog.cache_dir().iterdir()) == []
    (mirror / name).write_bytes((ALBEDO_DATA / name).read_bytes())
    path = catalog.fetch(name, base_url=mirror.as_uri())
    assert path == catalog.cache_dir() / name and catalog.sha256(path) == catalog.CATALOG[name][0]
    with pytest.raises(catalog.DataError, match="unknown albedo map"):
        catalog.fetch("Earth_ALB_1990.csv")
    with pytest.raises(catalog.DataError, match="failed"):
        catalog.fetch("Mars_ALB_TES_1x1.csv", base_url=(tmp_path / "nowhere").as_uri())


def test_missing_named_map_says_how_to_get_it(monkeypatch, tmp_path):
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(tmp_path))
    with pytest.raises(catalog.DataError, match="albedo-cosim data fetch Mars_ALB_TES_1x1.csv"):
        AlbedoMap.from_file("Mars_ALB_TES_1x1.csv")


def test_default_map_says_it_is_the_embedded_table():
    said = []
    from fmus.css_albedo.maps import default_map

    amap = default_map(6, say=said.append)
    assert "embedded Table 1 lookup, clear sky, season 3" in said[0]
    assert amap.value_at(0, 0) == 0.1195
    assert math.isclose(amap.mean(), np.average(
        [amap.value_at(la, 0) for la in amap.lat_deg], weights=np.cos(np.radians(amap.lat_deg))),
        rel_tol=1e-4)


def _no_parse(path):
    raise AssertionError(f"{path} was parsed again")


@needs_data
def test_a_map_is_parsed_once_then_read_from_its_binary_copy(tmp_path, monkeypatch):
    name = "Earth_ALB_2018_CERES_Clear_1x1.csv"
    first = AlbedoMap.from_file(name)
    cached = catalog.cache_dir() / "parsed" / f"{catalog.CATALOG[name][0]}.npz"
    assert cached.is_file()
    monkeypatch.setattr(maps, "_parse_csv", _no_parse)
    second = AlbedoMap.from_file(name)
    assert np.array_equal(first.albedo, second.albedo, equal_nan=True)
    assert (second.name, second.source) == (first.name, first.source)
    # the same content elsewhere shares the copy; other content is parsed
    copy = tmp_path / "copy.csv"
    copy.write_bytes((ALBEDO_DATA / name).read_bytes())
    assert np.array_equal(AlbedoMap.from_file(copy).albedo, first.albedo, equal_nan=True)
    copy.write_bytes((ALBEDO_DATA / name).read_bytes().replace(b"0.", b"0.0", 1))
    with pytest.raises(AssertionError, match="parsed again"):
        AlbedoMap.from_file(copy)


@needs_data
def test_a_broken_or_unwritable_binary_copy_only_means_parsing_again(tmp_path, monkeypatch):
    name = "earthReflectivityMean_1p25x1.dat"
    first = AlbedoMap.from_file(name)
    cached = catalog.cache_dir() / "parsed" / f"{catalog.CATALOG[name][0]}.npz"
    cached.write_bytes(b"\x93NUMPY broken")
    again = AlbedoMap.from_file(name)
    assert np.array_equal(again.albedo, first.albedo, equal_nan=True)
    assert np.load(cached)["grid"].shape == (288, 180)             # written anew
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_DATA_HOME", str(blocker / "xdg"))      # no folder can be made there
    assert np.array_equal(AlbedoMap.from_file(name).albedo, first.albedo, equal_nan=True)


def test_a_malformed_map_is_not_cached(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("0.1,abc\n")
    with pytest.raises(AlbedoMapError, match="not a numeric CSV grid"):
        AlbedoMap.from_file(path)
    assert not (catalog.cache_dir() / "parsed").exists() or \
        not any((catalog.cache_dir() / "parsed").iterdir())
