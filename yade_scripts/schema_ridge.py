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
    },
    "bonds": {  # bonds.py; a strength of 0 is the Hertz-Mindlin soil
        "bond_strength_Pa": ("float", 0.0, 1e9),
        "numerical_damping": ("float", 0.0, 0.9),
    },
}


def check(doc):
    g = doc["geometry"]
    if g["top_width_m"] >= g["bottom_width_m"]:
        return "geometry: the ridge top must be narrower than its bottom"
    return None
