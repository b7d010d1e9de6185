"""Parameter schema of the contact check (``contact_check.py``): its geometry section.

Each test's sections beyond the common ones (material, contact, control in ``params.py``)
live in a file of their own, ``schema_<test>.py``, so that a new key for one test changes
the version, and so the stored runs, of that test alone. ``SECTIONS`` maps a section to
its schema, key: (kind, low, high) as in ``params.py``; ``check(doc)`` returns the first
reason the document cannot run, or None.
"""

SECTIONS = {
    "geometry": {
        "sphere_diameter_m": ("float", 1e-4, 1.0),
        "drop_height_m": ("float", 1e-4, 10.0),
        "rolling_speed_m_s": ("float", 1e-3, 100.0),
    },
}


def check(doc):
    return None
