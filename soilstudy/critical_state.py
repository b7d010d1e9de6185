"""The soil's critical state at the optimum, in the periodic cell sheared on past the calibration.

The calibration's cell is sheared to a strain of 0.25, which finds every peak but not a critical
state: at the ring study's optimum every load still dilated there (dε_v/dγ 0.12 to 0.22), and
sheared to 1 its stress ratio fell a further 4.5 ± 1.7° (docs/findings.md). A user who takes the
material away for a flow (a tillage tool, a hopper, a ridge cut) needs that one. This stage runs
the calibration's shear test at the optimum, on seeds of its own, sheared to ``shear_strain``
(1 by default) with everything else as the study ran it. Per seed: the Mohr-Coulomb envelope of
the peaks and of the critical state (the script's: the stress ratio from ``critical_state_from``
of the shear on, the last 40 % by default); per load: the dilatancy there, and whether it is
steady, |dε_v/dγ| ≤ ``STEADY_DILATANCY``, the bound by which ``yade_scripts/simple_shear.py``
flags a load as "no critical state". A critical state is claimed only where every run finished
with an envelope, on two seeds at least, and every load is steady (``CriticalState.shortfall``
says which of these failed).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import pandas as pd

from soilstudy import mohr_coulomb
from soilstudy.errors import AnalysisError, ConfigError, did_you_mean
from soilstudy.points import Point

TEST = "simple-shear"  # the only test with a critical state: the ring stops a millimetre past its peak
KEYS = {"seeds", "shear_strain"}
STAGE = "critical state"
STEADY_DILATANCY = 0.05  # as yade_scripts/simple_shear.py flags a load's end (its STEADY_DILATANCY)


@dataclass(frozen=True)
class CriticalConfig:
    seeds: int = 3
    shear_strain: float = 1.0


def parse(raw: dict, where: str, shear_test: str) -> CriticalConfig:
    unknown = set(raw) - KEYS
    if unknown:
        raise ConfigError(f"{where}: [critical_state] has unknown key(s) {', '.join(sorted(unknown))}"
                          f"{did_you_mean(unknown, KEYS)}; allowed: {', '.join(sorted(KEYS))}")
    if shear_test != TEST:
        raise ConfigError(f"{where}: [critical_state] needs the periodic cell ([study] shear_test = \"{TEST}\"); "
                          f"the split ring stops after its peak. Remove the section or change the shear test")
    cfg = CriticalConfig(**raw)
    if not isinstance(cfg.seeds, int) or isinstance(cfg.seeds, bool) or cfg.seeds < 2:
        raise ConfigError(f"{where}: [critical_state] seeds = {cfg.seeds!r} must be a whole number, at least 2 "
                          "(a mean needs its scatter)")
    s = cfg.shear_strain  # its range is the script's (checked on the stage's document by load_config)
    if isinstance(s, bool) or not isinstance(s, int | float) or not s > 0:
        raise ConfigError(f"{where}: [critical_state] shear_strain = {s!r} must be a positive number")
    return cfg


@dataclass
class CriticalState:
    config: CriticalConfig
    seeds: list[int]
    loads: pd.DataFrame  # one row per run and load
    envelopes: pd.DataFrame  # one row per run: the peak and critical-state envelopes
    calibration_strain: float | None = None  # the shear strain of the calibration's own runs
    window_from: float = 0.6  # the critical state is the mean from this fraction of the shear on

    @property
    def steady(self) -> tuple[int, int]:
        """Loads whose dilatancy over the critical window is within the bound, of the loads that ran."""
        ok = self.loads.dropna(subset=["dilatancy_critical"])
        return int(ok["steady"].sum()), len(ok)

    @property
    def ok_runs(self) -> int:
        return int((self.envelopes["status"] == "ok").sum())

    @property
    def fitted(self) -> int:
        """Runs with a critical-state envelope (a run needs three loads for one)."""
        return int(self.envelopes["critical_friction_angle_deg"].notna().sum())

    @property
    def reached(self) -> bool:
        return self.shortfall == ""

    @property
    def shortfall(self) -> str:
        """Why no critical state is claimed, in a line ("" where one is)."""
        k, n = self.steady
        runs = len(self.envelopes)
        if n == 0:
            return "no run finished"
        if k < n:
            return f"{n - k} of {n} loads still dilate or contract at gamma = {self.config.shear_strain:g}"
        if self.ok_runs < runs:
            return f"only {self.ok_runs} of {runs} runs finished"
        if self.fitted < runs:
            return f"only {self.fitted} of {runs} runs gave an envelope"
        if runs < 2:
            return "one seed: no scatter to judge the envelope by"
        return ""  # every run finished with an envelope, on two seeds at least, and every load is steady

    def mean_sd(self, col: str) -> list:
        x = self.envelopes.loc[self.envelopes["status"] == "ok", col].dropna()
        return [float(x.mean()) if len(x) else None, float(x.std(ddof=1)) if len(x) > 1 else None, int(len(x))]

    def to_dict(self) -> dict:
        k, n = self.steady
        dil = self.loads["dilatancy_critical"].dropna()
        return {"seeds": self.seeds, "shear_strain": self.config.shear_strain,
                "calibration_shear_strain": self.calibration_strain, "critical_state_from": self.window_from,
                "reached": self.reached, "shortfall": self.shortfall, "ok_runs": self.ok_runs,
                "runs": len(self.envelopes),
                "steady_loads": k, "loads": n, "steady_dilatancy": STEADY_DILATANCY,
                "dilatancy_critical": [float(dil.min()), float(dil.max())] if len(dil) else None,
                # [mean, sd, seeds] over the seeds' envelopes
                "critical_friction_angle_deg": self.mean_sd("critical_friction_angle_deg"),
                "critical_cohesion_kPa": self.mean_sd("critical_cohesion_kPa"),
                "friction_angle_deg": self.mean_sd("friction_angle_deg"),
                "cohesion_kPa": self.mean_sd("cohesion_kPa")}


def tables(runs: list[tuple[int, object]], folder) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The loads and envelopes of ``runs`` ((seed, SimResult) pairs); a failed run keeps its row."""
    loads, envs = [], []
    for seed, res in runs:
        run = os.path.relpath(res.run_dir, folder) if res.run_dir else ""
        row = {"seed": seed, "status": res.status, "reason": res.reason or "", "run": run,
               "steps": res.steps if res.ok else float("nan"), "cpu_s": res.cpu_s}
        if res.ok:
            m = res.metrics
            try:
                peak = mohr_coulomb.fit(m["normal_stress_kPa"], m["peak_shear_stress_kPa"])
                cs = mohr_coulomb.fit(m["normal_stress_kPa"], m["critical_shear_stress_kPa"])
                row.update(friction_angle_deg=peak.friction_angle_deg, cohesion_kPa=peak.cohesion_kPa,
                           critical_friction_angle_deg=cs.friction_angle_deg, critical_cohesion_kPa=cs.cohesion_kPa)
            except AnalysisError as exc:  # too few loads for an envelope: the loads are still kept
                row["reason"] = f"no envelope: {exc}"
            for ld in m["loads"]:
                loads.append({"seed": seed, "normal_stress_kPa": ld["normal_stress_kPa"],
                              "peak_stress_ratio": ld["peak_stress_ratio"], "strain_at_peak": ld["strain_at_peak"],
                              "peak_found": ld["peak_found"], "critical_stress_ratio": ld["critical_stress_ratio"],
                              "dilatancy_critical": ld["dilatancy_critical"],
                              "steady": abs(ld["dilatancy_critical"]) <= STEADY_DILATANCY,
                              "coordination_critical": ld["coordination_critical"], "run": run})
        envs.append(row)
    cols = ["seed", "normal_stress_kPa", "peak_stress_ratio", "strain_at_peak", "peak_found", "critical_stress_ratio",
            "dilatancy_critical", "steady", "coordination_critical", "run"]
    env_cols = ["seed", "status", "reason", "run", "steps", "cpu_s", "friction_angle_deg", "cohesion_kPa",
                "critical_friction_angle_deg", "critical_cohesion_kPa"]
    return pd.DataFrame(loads, columns=cols), pd.DataFrame(envs).reindex(columns=env_cols)


def run(runner, contact: dict, cfg: CriticalConfig, seeds: list[int]) -> CriticalState:
    """The cell at ``contact`` on ``seeds``, sheared to ``cfg.shear_strain``, and its tables."""
    points = [Point(f"critical state, seed {s}", contact, s, extra(cfg)) for s in seeds]
    docs = runner.docs(points, (TEST,))
    results = runner.results(STAGE, docs)
    for p, r in zip(points, results, strict=True):
        runner.note_warnings(STAGE, p.label, TEST, r)
    loads, envs = tables(list(zip(seeds, results, strict=True)), runner.folder)
    geometry = runner.doc(TEST, contact, seeds[0])["geometry"]
    return CriticalState(cfg, list(seeds), loads, envs, float(geometry["shear_strain"]),
                         float(geometry["critical_state_from"]))


def extra(cfg: CriticalConfig) -> dict:
    """The stage's change to the calibration's shear-test document."""
    return {"geometry.shear_strain": float(cfg.shear_strain)}


def answer_line(cs: CriticalState) -> str:
    """The critical state in a sentence, for the report's answer: the envelope, or why there is none."""
    d = cs.to_dict()
    m, s, n = d["critical_friction_angle_deg"]
    head = f"**Critical state** (the cell at the optimum sheared to γ = {cs.config.shear_strain:g}, section 11): "
    if m is None:
        return head + f"none measured ({cs.shortfall})."
    c = d["critical_cohesion_kPa"][0]
    env = f"φ = {m:.1f}" + ("" if s is None else f" ± {s:.1f}") + f"°, c = {c:.1f} kPa on {n} seed{'s' * (n != 1)}"
    return head + (env + "." if cs.reached else f"{env}, but not a critical state: {cs.shortfall}.")


def lines(cs: CriticalState | None) -> list[str]:
    """The report's section: the critical-state envelope at the optimum, and whether it is one."""
    if cs is None:
        return []
    d = cs.to_dict()
    k, n = cs.steady

    def ms(key, fmt=".1f"):
        m, s, _ = d[key]
        return "–" if m is None else f"{m:{fmt}}" + ("" if s is None else f" ± {s:{fmt}}")

    last = f"the last {100 * (1 - cs.window_from):.0f} % of the shear"
    runs = len(cs.envelopes)
    if cs.reached:
        verdict = (f"Every load is steady (|dε_v/dγ| ≤ {STEADY_DILATANCY:g} over {last}): the envelope below is the "
                   "soil's critical state.")
    elif n == 0:
        verdict = f"**No run finished** ({runs} run{'s' * (runs != 1)}): no envelope, and no critical state to claim."
    elif k < n:
        verdict = (f"**{n - k} of {n} loads still dilate or contract** (|dε_v/dγ| above {STEADY_DILATANCY:g}) at the "
                   f"end of the shear: the envelope below is the end of a shear to γ = {cs.config.shear_strain:g}, "
                   "not a critical state.")
    else:
        verdict = f"Every load that ran is steady, but {cs.shortfall}: no critical state is claimed."
    L = ["## 11. The critical state at the optimum", "",
         f"The calibration's shear test at the optimum on seeds {', '.join(str(s) for s in cs.seeds)}, sheared to "
         f"γ = {cs.config.shear_strain:g} instead of the calibration's"
         + ("" if cs.calibration_strain is None else f" {cs.calibration_strain:g}")
         + f" (which finds the peaks, not a critical state). The critical state is the mean stress ratio over {last}.",
         "",
         verdict, "",
         "| envelope | φ (°), mean ± sd | c (kPa), mean ± sd | seeds |", "|---|---|---|---|",
         f"| peak | {ms('friction_angle_deg')} | {ms('cohesion_kPa')} | {d['friction_angle_deg'][2]} |",
         f"| critical state | {ms('critical_friction_angle_deg')} | {ms('critical_cohesion_kPa')} | "
         f"{d['critical_friction_angle_deg'][2]} |", ""]
    if len(cs.loads):
        by = cs.loads.groupby("normal_stress_kPa")
        L += ["| σ (kPa) | peak τ/σ | γ at peak | critical τ/σ | dε_v/dγ, critical | steady |", "|---|---|---|---|---|---|"]
        for s, g in by:
            L.append(f"| {s:g} | {g['peak_stress_ratio'].mean():.3f} | {g['strain_at_peak'].mean():.3f} | "
                     f"{g['critical_stress_ratio'].mean():.3f} | {g['dilatancy_critical'].min():+.3f} to "
                     f"{g['dilatancy_critical'].max():+.3f} | {int(g['steady'].sum())} of {len(g)} |")
        L.append("")
        rising = int((~cs.loads["peak_found"].astype(bool)).sum())
        if rising:
            L += [f"- {rising} of {len(cs.loads)} loads had no peak by the end of the shear: their peak is the "
                  "ratio at the end, a lower bound.", ""]
    failed = cs.envelopes[cs.envelopes["status"] != "ok"]
    L += [f"- Failed: seed {r['seed']}, {r['reason']}" for _, r in failed.iterrows()] + ([""] if len(failed) else [])
    return L + ["Every load: `critical_state_loads.csv`; every run: `critical_state.csv`.", ""]
