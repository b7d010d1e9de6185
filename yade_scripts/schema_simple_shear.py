"""Parameter schema of the periodic simple-shear test (``simple_shear.py``); see ``schema_contact.py``."""

SECTIONS = {
    "geometry": {
        "n_particles": ("int", 50, 1_000_000),  # grains in the periodic cell (it is sized to hold them)
        "normal_stresses_kPa": ("stresses", 0.1, 1e5),
        "shear_strain": ("float", 0.01, 2.0),  # the shear strain gamma each load is sheared to
        "inertial_number": ("float", 1e-6, 1e-2),  # the shear rate of each load: I = rate d50 sqrt(rho / sigma)
        "critical_state_from": ("float", 0.1, 0.95),  # the critical state: the mean past this share of the strain
        "prep_stress_kPa": ("float", 0.1, 1e5),  # isotropic stress of the frictionless preparation
    },
    "bonds": {  # bonds.py; a strength of 0 is the Hertz-Mindlin soil
        "bond_strength_Pa": ("float", 0.0, 1e9),
        "numerical_damping": ("float", 0.0, 0.9),
    },
}


def check(doc):
    g = doc["geometry"]
    if g["prep_stress_kPa"] > min(g["normal_stresses_kPa"]):
        return (f"geometry: the preparation stress {g['prep_stress_kPa']:g} kPa must not exceed the smallest "
                f"normal stress {min(g['normal_stresses_kPa']):g} kPa (each load is a loading from it)")
    if g["inertial_number"] > 1e-3:
        return (f"geometry: inertial number {g['inertial_number']:g} is above 1e-3: the test would not be "
                "quasi-static; lower it")
    return None
