"""Public albedo maps by name: where they come from, their SHA-256, and where they are kept.

A name (``Earth_ALB_2018_CERES_Clear_1x1.csv``) is looked for, in order, in

1. the folder named by the environment variable ``ALBEDO_COSIM_DATA`` (the tests point it at the
   project's copy of the maps),
2. the user's cache (``$XDG_DATA_HOME/albedo-cosim/albedo``, by default
   ``~/.local/share/albedo-cosim/albedo``), filled by ``albedo-cosim data fetch NAME``.

Every file found or fetched is checked against its pinned SHA-256 before use. The files are the
ones Basilisk distributes (``supportData/AlbedoData``, ISC licence; the data are NASA's CERES, TOMS
and TES products); ``ALBEDO_COSIM_DATA_URL`` replaces the download base address (a mirror, or a
``file://`` folder).
"""

import hashlib
import os
import shutil
import tempfile
import urllib.request
from pathlib import Path

from ..common.errors import ConfigError

ENV_FOLDER = "ALBEDO_COSIM_DATA"
ENV_URL = "ALBEDO_COSIM_DATA_URL"
DEFAULT_URL = "https://raw.githubusercontent.com/AVSLab/basilisk/develop/supportData/AlbedoData/"

#: name -> (SHA-256, what it is)
CATALOG = {
    "Earth_ALB_2018_CERES_All_10x10.csv": (
        "0f81c7e3f4a0c4be0c9107f2c108e6e6307b83afffba530e38fa1a5c900a3235",
        "CERES 2018 yearly TOA albedo, all sky, 10x10 deg"),
    "Earth_ALB_2018_CERES_All_1x1.csv": (
        "999309638563ded39a22a0d00587c86271cf1b03c57937442a84090c559c3480",
        "CERES 2018 yearly TOA albedo, all sky, 1x1 deg"),
    "Earth_ALB_2018_CERES_All_5x5.csv": (
        "b36a8350ec9a92ef61f2fadcb3043d261d9bd4e702ecb122d37faad3f8654b59",
        "CERES 2018 yearly TOA albedo, all sky, 5x5 deg"),
    "Earth_ALB_2018_CERES_Clear_10x10.csv": (
        "20f223c433ad527afb7f7921e1df7008e6b988329eb1ed9b82940a442c7ce8a6",
        "CERES 2018 yearly TOA albedo, clear sky, 10x10 deg"),
    "Earth_ALB_2018_CERES_Clear_1x1.csv": (
        "ab52f69560faede2fc7e4957705e0cdff2bdb091fe4990b48cc7972fa683298a",
        "CERES 2018 yearly TOA albedo, clear sky, 1x1 deg"),
    "Earth_ALB_2018_CERES_Clear_5x5.csv": (
        "e689e6478879a5a5feccdc1a0eee814232f4a0360e17f9ce106c3a085e01fe46",
        "CERES 2018 yearly TOA albedo, clear sky, 5x5 deg"),
    "Mars_ALB_TES_1x1.csv": (
        "f51ca1f9ff5c08e716930dab10852f5596ef2dfbcf393bb181e70512965b191f",
        "Mars Global Surveyor TES albedo, 1x1 deg"),
    "earthReflectivityMean_1p25x1.dat": (
        "a2178d1aa67a251b7b7d2a5d7aa515ceb621799764bb2f0f0017aa8807dcfd3a",
        "TOMS (Earth Probe) mean reflectivity, 1.25x1 deg, percent"),
    "earthReflectivityStd_1p25x1.dat": (
        "418e268e558cc073cd0d91a0a1d6f95e546fb2c496379c0a0ce9249634180fb1",
        "TOMS (Earth Probe) reflectivity standard deviation, 1.25x1 deg, percent"),
}


class DataError(ConfigError):
    """A named map is unknown, missing, or fails its checksum."""


class MissingMapError(DataError):
    """A known map is in neither the data folder nor the cache (nothing there is wrong)."""


def cache_dir():
    """The user's cache folder for albedo maps (not created here)."""
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local",
                                                           "share")
    return Path(base) / "albedo-cosim" / "albedo"


def sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check(path, name):
    expected = CATALOG[name][0]
    got = sha256(path)
    if got != expected:
        error = DataError(f"{path}: SHA-256 {got} does not match the pinned {expected} for "
                          f"{name}; the file is corrupt or another version: delete it and run "
                          f"'albedo-cosim data fetch {name}'")
        error.path = path
        raise error
    return path


def locate(name):
    """Path of the named map in the data folder or the cache, checked; ``None`` if in neither."""
    if name not in CATALOG:
        raise DataError(f"unknown albedo map {name!r}; known: {', '.join(sorted(CATALOG))}")
    folder = os.environ.get(ENV_FOLDER)
    if folder and not Path(folder).is_dir():
        raise DataError(f"${ENV_FOLDER} = {folder} is not a folder: point it at the folder "
                        f"holding the maps, or unset it")
    for base in ([Path(folder)] if folder else []) + [cache_dir()]:
        candidate = base / name
        if candidate.is_file():
            return _check(candidate, name)
    return None


def resolve(path_or_name):
    """A map file path: an existing path as given, or a catalogue name found by :func:`locate`."""
    path = Path(path_or_name)
    if path.is_file():
        return path
    if path.name == str(path_or_name) and path.name in CATALOG:
        found = locate(path.name)
        if found is None:
            raise MissingMapError(f"albedo map {path.name} is neither in ${ENV_FOLDER} "
                            f"({os.environ.get(ENV_FOLDER) or 'not set'}) nor in the cache "
                            f"{cache_dir()}: run 'albedo-cosim data fetch {path.name}' or set "
                            f"{ENV_FOLDER} to a folder holding it")
        return found
    raise DataError(f"albedo map file {path_or_name} does not exist (and is not a name known to "
                    "'albedo-cosim data list')")


def fetch(name, base_url=None, timeout=60.0):
    """Download the named map into the cache, verify its SHA-256, and return its path.

    Nothing is left in the cache unless the checksum matches.
    """
    if name not in CATALOG:
        raise DataError(f"unknown albedo map {name!r}; known: {', '.join(sorted(CATALOG))}")
    found = None
    try:
        found = locate(name)
    except DataError as exc:
        # a corrupt copy in the cache is fetched again; one in the data folder, or a data folder
        # that does not exist, is the user's to mend
        if getattr(exc, "path", None) is None or Path(exc.path).parent != cache_dir():
            raise
    if found is not None:
        return found
    url = (base_url or os.environ.get(ENV_URL) or DEFAULT_URL).rstrip("/") + "/" + name
    target = cache_dir()
    target.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target, prefix=f".{name}.")
    os.close(fd)
    try:
        try:
            with urllib.request.urlopen(url, timeout=timeout) as response, open(tmp, "wb") as out:
                shutil.copyfileobj(response, out)
        except OSError as exc:
            raise DataError(f"downloading {name} from {url} failed: {exc}") from None
        got, expected = sha256(tmp), CATALOG[name][0]
        if got != expected:
            raise DataError(f"downloaded {name} from {url} has SHA-256 {got}, not the pinned "
                            f"{expected}; nothing was saved")
        os.replace(tmp, target / name)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target / name


def listing():
    """Rows (name, description, where) for ``albedo-cosim data list``."""
    rows = []
    for name, (_, what) in sorted(CATALOG.items()):
        try:
            where = locate(name)
            where = str(where) if where else "not fetched"
        except DataError as exc:
            where = f"BAD: {exc}"
        rows.append((name, what, where))
    return rows
