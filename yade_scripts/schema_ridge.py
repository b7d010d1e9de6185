"""Parameter schema of the ridge and scraper (``ridge.py``); see ``schema_contact.py``."""

SECTIONS = {
    "geometry": {
        "top_width_m": ("float", 0.01, 20.0),
        "bottom_width_m": ("float", 0.01, 20.0),
        "height_m": ("float", 0.01, 20.0),
        "length_m": ("float", 0.01, 50.0),
        "scraper_length_m": ("float", 0.01, 20.0),
        "scraper_height_m": ("float", 0.01, 20.0),
        "scraper_radius_m": ("float", 0.01, 20.0),
        "scraper_depth_m": ("float", 0.0, 20.0),
        "scraper_inclination_deg": ("float", 0.0, 90.0),
        "speed_m_s": ("float", 1e-3, 100.0),
        "stations": ("int", 1, 100),
        "anchored_base": ("bool", None, None),  # the lowest aggregates beside the blades' paths held still
        "anchored_ends": ("bool", None, None),  # and those at the segment's two ends, between the paths
        "periodic": ("bool", None, None),  # the segment is one period (length_m) of an endless ridge
    },
    "bonds": {  # bonds.py; a strength of 0 is the Hertz-Mindlin soil
        "bond_strength_Pa": ("float", 0.0, 1e9),
        "numerical_damping": ("float", 0.0, 0.9),
    },
}


def blade_geometry(g: dict, d_max: float) -> dict:
    """The blades' reach along x: ``extent`` the whole blade's (its line and the sag of its arc),
    ``in_ridge`` the part within the ridge's foot (and one aggregate beyond), which the soil meets."""
    import math

    inc = math.radians(g["scraper_inclination_deg"])
    Rb, Hb, Lb = g["scraper_radius_m"], g["scraper_height_m"], g["scraper_length_m"]
    sag = Rb * (1 - math.cos(math.asin(min(1.0, Hb / (2 * Rb)))))
    y0 = g["bottom_width_m"] / 2 - g["scraper_depth_m"]
    s_in = Lb if math.sin(inc) < 1e-9 else min(Lb, (g["bottom_width_m"] / 2 + d_max - y0) / math.sin(inc))
    extent = Lb * math.cos(inc) + sag * math.sin(inc)
    # the arc's sag sets the surface back along its normal: by sag / sin(inc) along x at a given y
    back = sag / math.sin(inc) if math.sin(inc) > 1e-9 else extent
    return {"extent": extent, "in_ridge": min(extent, s_in * math.cos(inc) + back)}


def periodic_margin(d_max: float, period: float) -> float:
    """The stations of a periodic ridge keep this far from where the blades start."""
    return max(0.1 * period, 2 * d_max)


def check(doc):
    g = doc["geometry"]
    if g["top_width_m"] >= g["bottom_width_m"]:
        return "geometry: the ridge top must be narrower than its bottom"
    if g["periodic"]:
        if g["anchored_ends"]:
            return "geometry: a periodic ridge has no ends to anchor; set anchored_ends to false"
        d_max = doc["material"]["psd_diameters_m"][-1]
        blade = blade_geometry(g, d_max)
        need = max(blade["extent"] + d_max, blade["in_ridge"] + 2 * periodic_margin(d_max, g["length_m"]) + d_max)
        if g["length_m"] < need:
            return (f"geometry: a periodic ridge's length_m (its period) must be at least {need:.3f} m, "
                    f"so that the blades ({blade['extent']:.3f} m along the row) do not meet their own image "
                    f"and the stations lie where the blades cut the whole flank; got {g['length_m']:g}")
    return None
