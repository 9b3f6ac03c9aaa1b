"""The paper's Scenario 1 (Sec. V.A): a fixed spacecraft on the Sun-Earth line, +x to the sun.

The spacecraft sits above the sub-solar point (lat, lon) at altitude h; its body axes are
x = up (to the sun), y = east, z = north, so face 4 (-x) looks straight down and sees only albedo.
``altitude_sweep`` gives Fig. 14 (the face-4 photodiodes from 500 to 20,000 km) and
``longitude_sweep`` Fig. 15 (face-4 CSS-1 at 800 km along five latitudes); both write CSV and PNG.
"""

import csv
import math
import sys
from pathlib import Path

import numpy as np

from fmus.common.constants import AU
from fmus.css_albedo import AlbedoMap, albedo_ratio
from fmus.css_albedo.constellation import Constellation
from fmus.css_albedo.data import MissingMapError

from ..runtime.outputs import replacing

from .reference import PAPER_STD

#: the paper's longitude standard deviations [A] for latitudes 60N, 30N, 0, 30S, 60S (Sec. V.A)
LATITUDES = (60.0, 30.0, 0.0, -30.0, -60.0)
MAPS = {"clear": "Earth_ALB_2018_CERES_Clear_1x1.csv", "all": "Earth_ALB_2018_CERES_All_1x1.csv"}


def load_maps(clear=None, all_sky=None, say=None):
    """{'clear': AlbedoMap, 'all': AlbedoMap}: the CERES 2018 1x1 maps, or the paper's Table 1 and
    Table 2 lookups (season 2) when the files are not at hand, which ``say`` is told."""
    say = say or (lambda line: print(line, file=sys.stderr))
    out = {}
    for sky, given in (("clear", clear), ("all", all_sky)):
        try:
            out[sky] = AlbedoMap.from_file(given or MAPS[sky])
        except MissingMapError as exc:
            if given:
                raise
            out[sky] = AlbedoMap.lookup_table(sky, 2)
            say(f"{MAPS[sky]} is not at hand ({exc}); using the embedded {out[sky].name}")
    return out


def body_axes_E(lat_deg, lon_deg):
    """(3, 3) columns x_B = up, y_B = east, z_B = north in the Earth-fixed frame at (lat, lon)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    up = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    north = np.cross(up, east)
    return np.column_stack([up, east, north])


def face4(constellation):
    """Indices of the photodiodes on face 4 (normal within 60 deg of -x)."""
    return [i for i, n in enumerate(constellation.normals_B) if n[0] < -0.5]


def albedo_currents(amap, constellation, indices, lat_deg, lon_deg, alt):
    """[A] albedo currents of the photodiodes ``indices`` with the spacecraft at ``alt`` [m] above
    (lat, lon) on the Sun-Earth line."""
    axes = body_axes_E(lat_deg, lon_deg)
    up = axes[:, 0]
    radius = 6371008.8
    normals = constellation.normals_B[indices] @ axes.T
    ratio = albedo_ratio(amap, (radius + alt) * up, AU * up, normals,
                         constellation.fov[indices], radius=radius)
    return constellation.i_max[indices] * ratio


def _plot(path, x, series, xlabel, ylabel, title, panels=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if panels is None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for label, y, style in series:
            ax.plot(x, y, style, label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    else:
        fig, axes = plt.subplots(len(panels), 2, figsize=(10, 2.0 * len(panels)), sharex=True)
        for row, (name, left, right) in enumerate(panels):
            for col, (y, sky) in enumerate(((left, "clear sky"), (right, "all sky"))):
                ax = axes[row, col]
                ax.plot(x, y, "-")
                ax.set_title(f"{name}, {sky}", fontsize=9)
                ax.grid(True, alpha=0.3)
                if col == 0:
                    ax.set_ylabel(ylabel, fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel(xlabel)
        fig.suptitle(title)
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def altitude_sweep(out_dir, maps=None, lat_deg=0.0, lon_deg=0.0, constellation=None,
                   altitudes_km=None):
    """Fig. 14: face-4 albedo currents vs altitude. Writes fig14_altitude.csv/.png; returns rows."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    maps = maps or load_maps()
    c = constellation or Constellation.default()
    idx = face4(c)
    alts = np.asarray(altitudes_km if altitudes_km is not None else
                      np.concatenate([np.arange(500, 2000, 100), np.arange(2000, 20001, 500)]),
                      dtype=float)
    rows = []
    for h in alts:
        row = [h]
        for sky in ("clear", "all"):
            row += albedo_currents(maps[sky], c, idx, lat_deg, lon_deg, h * 1e3).tolist()
        rows.append(row)
    rows = np.array(rows)
    names = [c.names[i] for i in idx]
    header = ["alt_km"] + [f"{n}_clear_A" for n in names] + [f"{n}_all_A" for n in names]
    _write_csv(out_dir / "fig14_altitude.csv", header, rows)
    series = [(f"{n} (clear)", rows[:, 1 + j], "-") for j, n in enumerate(names)]
    series += [(f"{n} (all)", rows[:, 1 + len(idx) + j], "--") for j, n in enumerate(names)]
    _plot(out_dir / "fig14_altitude.png", alts, series, "altitude [km]", "albedo current [A]",
          f"Fig. 14: face 4 albedo currents over ({lat_deg:g}, {lon_deg:g}) deg, sun overhead")
    return header, rows


def longitude_sweep(out_dir, maps=None, alt_km=800.0, constellation=None, step_deg=1.0):
    """Fig. 15: face-4 CSS-1 albedo current vs longitude on five latitudes, clear and all sky.

    Writes fig15_longitude.csv/.png; returns (header, rows, std) with std[sky] per latitude [A].
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    maps = maps or load_maps()
    c = constellation or Constellation.default()
    css1 = face4(c)[:1]
    lons = np.arange(-180.0, 180.0 + 1e-9, step_deg)
    columns = {}
    for sky in ("clear", "all"):
        for lat in LATITUDES:
            columns[(sky, lat)] = np.array(
                [albedo_currents(maps[sky], c, css1, lat, lon, alt_km * 1e3)[0] for lon in lons])
    header = ["lon_deg"] + [f"lat{lat:+g}_{sky}_A" for sky in ("clear", "all") for lat in LATITUDES]
    rows = np.column_stack([lons] + [columns[(sky, lat)] for sky in ("clear", "all")
                                     for lat in LATITUDES])
    _write_csv(out_dir / "fig15_longitude.csv", header, rows)
    std = {sky: [float(np.std(columns[(sky, lat)])) for lat in LATITUDES] for sky in ("clear", "all")}
    panels = [(f"lat {lat:+g} deg", columns[("clear", lat)], columns[("all", lat)]) for lat in LATITUDES]
    _plot(out_dir / "fig15_longitude.png", lons, None, "longitude [deg]", "current [A]",
          f"Fig. 15: face 4 {c.names[css1[0]]} at {alt_km:g} km, sun overhead", panels=panels)
    return header, rows, std


def _write_csv(path, header, rows):
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for row in rows:
            writer.writerow([f"{v:.9g}" for v in row])


def std_table(std):
    """Text table of our per-latitude standard deviations beside the paper's."""
    lines = ["latitude   clear: ours  paper    all: ours  paper"]
    for j, lat in enumerate(LATITUDES):
        lines.append(f"{lat:+6.0f}     {std['clear'][j]:10.4f} {PAPER_STD['clear'][j]:6.3f}"
                     f"     {std['all'][j]:9.4f} {PAPER_STD['all'][j]:6.3f}")
    return "\n".join(lines)
