"""Parameter schema of the direct-shear test (``shear.py``); see ``schema_contact.py``."""

SECTIONS = {
    "geometry": {
        "box_diameter_m": ("float", 0.005, 2.0),
        "sample_height_m": ("float", 0.002, 2.0),
        "normal_stresses_kPa": ("stresses", 0.1, 1e5),
        "shear_displacement_m": ("float", 1e-5, 1.0),
        "shear_velocity_m_s": ("float", 1e-7, 10.0),
        "gap_m": ("float", 0.0, 0.1),
        "stop_after_peak_m": ("float", 0.0, 1.0),  # 0: always shear the whole displacement
        "n_particles": ("int", 0, 10_000_000),  # 0: fill to the measured bulk density
    },
    "bonds": {  # bonds.py; a strength of 0 is the Hertz-Mindlin soil
        "bond_strength_Pa": ("float", 0.0, 1e9),
        "numerical_damping": ("float", 0.0, 0.9),
    },
}


def check(doc):
    g, dmax = doc["geometry"], doc["material"]["psd_diameters_m"][-1]
    if g["sample_height_m"] < 4 * dmax or g["box_diameter_m"] < 6 * dmax:
        return (f"geometry: a shear cell {g['box_diameter_m']} m wide and {g['sample_height_m']} m "
                f"high cannot hold particles of {dmax} m (needs 6 and 4 diameters)")
    if g["shear_displacement_m"] > 0.5 * g["box_diameter_m"]:
        return "geometry: shear displacement must stay below half the box diameter"
    return None
