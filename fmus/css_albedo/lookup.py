"""The paper's zonal-seasonal albedo lookup (Cilden-Guler et al., Table 1 clear sky, Table 2 all sky).

11-year (2008-2018) CERES averages over five latitude zones and four seasons. Model 3 of the paper
uses the clear-sky table with the season of the reference month.
"""

#: zone name -> (southern edge, northern edge) [deg]
ZONES = {
    "polar_north": (60.0, 90.0),
    "midlatitude_north": (30.0, 60.0),
    "tropics": (-30.0, 30.0),
    "midlatitude_south": (-60.0, -30.0),
    "polar_south": (-90.0, -60.0),
}

#: season number -> months; Season 1 is December-January-February
SEASONS = {1: (12, 1, 2), 2: (3, 4, 5), 3: (6, 7, 8), 4: (9, 10, 11)}

#: Table 1 (clear sky) and Table 2 (all sky): zone -> albedo in seasons 1..4; "global" as printed
TABLES = {
    "clear": {
        "global": (0.3017, 0.2999, 0.2704, 0.2852),
        "polar_north": (0.5310, 0.5068, 0.3093, 0.4224),
        "midlatitude_north": (0.2602, 0.1798, 0.1370, 0.1792),
        "tropics": (0.1210, 0.1178, 0.1195, 0.1177),
        "midlatitude_south": (0.1017, 0.1476, 0.1779, 0.1165),
        "polar_south": (0.4947, 0.5475, 0.6082, 0.5905),
    },
    "all": {
        "global": (0.4346, 0.4270, 0.4110, 0.4252),
        "polar_north": (0.5910, 0.5692, 0.4636, 0.5461),
        "midlatitude_north": (0.4309, 0.3465, 0.3016, 0.3536),
        "tropics": (0.2350, 0.2242, 0.2361, 0.2315),
        "midlatitude_south": (0.3205, 0.3687, 0.3986, 0.3414),
        "polar_south": (0.5955, 0.6261, 0.6550, 0.6535),
    },
}


def season_of_month(month):
    """Season number 1..4 of a calendar month 1..12 (Table 1's seasons)."""
    for season, months in SEASONS.items():
        if month in months:
            return season
    raise ValueError(f"month={month} must be 1..12")


def zone_albedo(lat_deg, sky="clear", season=1):
    """Albedo of the zone holding latitude ``lat_deg`` [deg]; a boundary belongs to the zone nearer
    the equator."""
    table = TABLES[sky]
    for zone in ("tropics", "midlatitude_north", "midlatitude_south", "polar_north", "polar_south"):
        south, north = ZONES[zone]
        if south <= lat_deg <= north:
            return table[zone][season - 1]
    raise ValueError(f"latitude {lat_deg} deg is outside [-90, 90]")
