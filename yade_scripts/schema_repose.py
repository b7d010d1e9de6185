"""Parameter schema of the angle-of-repose test (``repose.py``); see ``schema_contact.py``."""

SECTIONS = {
    "geometry": {
        "funnel_top_diameter_m": ("float", 0.01, 10.0),
        "funnel_outlet_diameter_m": ("float", 0.005, 10.0),
        "funnel_height_m": ("float", 0.01, 10.0),
        "outlet_height_m": ("float", 0.0, 10.0),
        "plate_diameter_m": ("float", 0.02, 20.0),
        "n_particles": ("int", 10, 10_000_000),
    },
    "bonds": {  # bonds.py; a strength of 0 is the Hertz-Mindlin soil
        "bond_strength_Pa": ("float", 0.0, 1e9),
        "numerical_damping": ("float", 0.0, 0.9),
    },
}


def check(doc):
    g, dmax = doc["geometry"], doc["material"]["psd_diameters_m"][-1]
    if g["funnel_outlet_diameter_m"] >= g["funnel_top_diameter_m"]:
        return "geometry: the funnel outlet must be narrower than its top"
    if g["funnel_outlet_diameter_m"] < 3 * dmax:
        return (f"geometry: a funnel outlet of {g['funnel_outlet_diameter_m']} m jams with "
                f"particles up to {dmax} m: make it at least 3 particle diameters")
    return None
