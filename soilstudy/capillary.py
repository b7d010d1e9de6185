"""The tensile strength liquid bridges give the model's grains (``yade_scripts/capillary_tension.py``).

A measurement of the mechanism, not yet one of the study's tests: :func:`document` makes the
script's parameters (a periodic-shear document and its ``capillary`` block) and :func:`tension`
runs it in its own YADE process.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from . import measured, simulate

SCRIPT = simulate.SCRIPTS / "capillary_tension.py"
WATER_SURFACE_TENSION = 0.0728  # N/m at 20 C


def document(surface_tension: float, seed: int = 1, fidelity: str = "smoke", **capillary) -> dict:
    """The soil of the periodic shear test at ``fidelity`` with the lab's moisture, in bridges of
    surface tension ``surface_tension`` (N/m; 0: dry); ``capillary`` overrides the block's keys."""
    cap = {"surface_tension_N_m": surface_tension, "contact_angle_deg": 0.0,
           "moisture": measured.load_soil().moisture_percent / 100, "tensile_strain": 0.02,
           "inertial_number": 1e-2, "numerical_damping": 0.2, **capillary}
    return {"shear": simulate.build_params("simple-shear", fidelity, seed), "capillary": cap}


def tension(doc: dict, folder: Path, name: str = "tension", timeout_s: float = 1800) -> tuple[int, dict]:
    """Run the tension of ``doc`` in ``folder``; its exit status (0 ok, 1 failed, 2 bad document)
    and its result, written as ``<name>.json`` with the stretch as ``<name>.stretch.csv``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p, r = folder / f"{name}.params.json", folder / f"{name}.json"
    p.write_text(json.dumps(doc, indent=2))
    with open(folder / f"{name}.log", "w") as log:
        code = subprocess.run([simulate.YADE_PYTHON, str(SCRIPT), str(p), str(r)], stdout=log, stderr=log,
                              timeout=timeout_s).returncode
    return code, json.loads(r.read_text())
