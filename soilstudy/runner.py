"""The study's runs: each parameter document run once (``runs/<test>-<hash>/``, soilstudy.runstore),
on local processes or a Dask cluster, with its YADE time counted under the stage that used it, and its
progress written to ``progress.json``."""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

import numpy as np

from soilstudy import mohr_coulomb, runstore, simulate
from soilstudy.config import StudyConfig
from soilstudy.doe_route import RESPONSES
from soilstudy.jsonio import jsonable
from soilstudy.points import Point, PointResult

RETRY_SEED_SHIFT = 100_000  # a failed run's retry (Runner.evaluate) is on its seed + this


class Progress:
    def __init__(self, folder: Path, workers: int = 1, stream=sys.stderr):
        self.folder, self.workers, self.stream, self.t0 = folder, max(1, workers), stream, time.time()
        self.stage, self.done, self.total, self.failed, self.durations = "", 0, 0, 0, []

    def start(self, stage: str, total: int):
        self.stage, self.done, self.total = stage, 0, total
        self.show()

    def tick(self, seconds: float | None, ok: bool):
        """One run done: executed in ``seconds``, or None for one found in the folder (not timed)."""
        self.done += 1
        self.failed += 0 if ok else 1
        if seconds is not None:
            self.durations.append(seconds)
        self.show()

    def show(self):
        elapsed = time.time() - self.t0
        # runs in flight share the workers: the mean run time of this study so far, per worker
        mean = np.mean(self.durations) if self.durations else float("nan")
        left = math.ceil((self.total - self.done) / self.workers) * mean
        # before the first executed run of the study there is no run time to go by
        eta = "unknown" if math.isnan(left) else f"~{left / 60:.1f} min"
        msg = (f"[{self.stage}] {self.done}/{self.total} runs, {self.failed} failed, "
               f"elapsed {elapsed / 60:.1f} min, stage time left {eta} ({self.workers} workers)")
        print(msg, file=self.stream, flush=True)
        # strict JSON for other tools: an unknown time left is null, not NaN
        (self.folder / "progress.json").write_text(json.dumps(jsonable(
            {"stage": self.stage, "done": self.done, "total": self.total, "failed": self.failed,
             "elapsed_s": elapsed, "stage_left_s": left}), allow_nan=False))


class Runner:
    """Runs simulations (cached by parameter hash) on local processes or a Dask cluster."""

    def __init__(self, cfg: StudyConfig, folder: Path, scheduler: str | None = None, client=None):
        self.cfg, self.folder = cfg, folder
        self.runs_dir = folder / "runs"
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.store = runstore.RunStore(self.runs_dir)
        self.client = client
        self._pool: ThreadPoolExecutor | None = None  # local workers, kept across the stages
        self._inflight: dict[Path, object] = {}  # run folder -> future of a run not yet collected
        if scheduler and client is None:
            from distributed import Client

            self.client = Client(scheduler)
        self.progress = Progress(folder, cfg.workers)
        self.reused = 0
        self.executed = 0
        self.yade_seconds = 0.0  # YADE time of the runs this start executed (their CPU time: SimResult.yade_s)
        self.process_seconds = 0.0  # and their processes' wall time, which the speed-up is counted in
        self.execute_seconds = 0.0  # wall time with simulations in flight (the rest is the pipeline's own)
        self.stage_runs: dict[str, dict] = {}  # stage -> runs used and their YADE time, whichever start ran them
        # the runs this start has used: one that a later stage uses again (the joint design's column is
        # the extension's runs) is counted once, under the stage that used it first
        self._used: set[Path] = set()
        self.warnings: list[dict] = []  # one row per warning of a run the analysis used
        self._noted: set[str] = set()  # the runs whose warnings are in, each once whichever stages use it
        # every start of the study in this folder, kept up to date as runs finish (a study that
        # was stopped and started again costs the sum of its starts)
        self.starts_file = folder / "starts.json"
        try:
            self.starts = json.loads(self.starts_file.read_text())
            assert isinstance(self.starts, list)
        except (FileNotFoundError, ValueError, AssertionError):
            self.starts = []
        self.t0 = time.time()
        self.starts.append({"started": time.strftime("%Y-%m-%d %H:%M:%S %z", time.localtime(self.t0)),
                            "wall_s": 0.0, "executed": 0, "yade_s": 0.0, "yade_wall_s": 0.0})
        self.save_starts()

    def save_starts(self):
        self.starts[-1].update(wall_s=time.time() - self.t0, executed=self.executed, yade_s=self.yade_seconds,
                               yade_wall_s=self.process_seconds)
        tmp = self.starts_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.starts, indent=1))
        os.replace(tmp, self.starts_file)

    def doc(self, test: str, contact: dict, seed: int, extra: dict | None = None, fidelity: str | None = None) -> dict:
        """The document of one run: the study's fidelity (or ``fidelity``), its overrides for ``test``, then ``extra``."""
        c = dict(contact)
        if "restitution_soil" in c:
            c["restitution_soil_tangential"] = c["restitution_soil"]
        if c.get("surface_energy_J_m2", 0) > 0:
            c["adhesion"] = True
        return simulate.build_params(test, fidelity or self.cfg.fidelity, seed, contact=c, measured_dir=self.cfg.measured_dir,
                                     overrides={**self.cfg.overrides.get(test, {}), **(extra or {})})

    def _run_dir(self, doc) -> Path:
        return self.store.folder(doc)

    def cached(self, doc) -> simulate.SimResult | None:
        d = self._run_dir(doc)
        if (d / "result.json").exists():
            return simulate.load_result(d, doc)
        return None

    def _execute(self, docs: list[dict], stage: str) -> list[simulate.SimResult]:
        """The runs of ``docs`` (found in the folder or executed), counted under ``stage``."""
        t0 = time.time()
        try:
            out, first = self._execute_all(docs)
        finally:
            self.execute_seconds += time.time() - t0
        used = self.stage_runs.setdefault(stage, {"runs": 0, "yade_s": 0.0})
        used["runs"] += sum(first)
        used["yade_s"] += sum(r.yade_s for r, f in zip(out, first, strict=True) if f)
        return out

    def ahead(self, docs: list[dict]):
        """Start the runs of ``docs`` now, for a later stage to collect (``_execute`` finds them in
        flight by their folder), so that no worker waits while a stage waits for its last run."""
        for doc in docs:
            key = self._run_dir(doc)
            if key not in self._inflight and self.cached(doc) is None:
                self._inflight[key] = self._submit(doc)

    def _submit(self, doc: dict):
        run_dir = self._run_dir(doc)
        if self.client is not None:
            return self.client.submit(simulate.run, doc["test"], doc, timeout=self.cfg.timeout_s,
                                      run_dir=str(run_dir), pure=False, fill_dir=str(self.fill_dir))
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.cfg.workers)
        return self._pool.submit(simulate.run, doc["test"], doc, timeout=self.cfg.timeout_s, run_dir=run_dir,
                                 fill_dir=self.fill_dir)

    @property
    def fill_dir(self) -> Path:
        """Where the study's ridges keep their fills, one per seed and document (not committed)."""
        return self.folder / "fills"

    def _completed(self, futures: list):
        """The futures as they finish; a signal's stop is looked at twice a second."""
        simulate.check_interrupt()
        if self.client is not None:
            from distributed import as_completed

            for f in as_completed(futures):
                simulate.check_interrupt()
                yield f
            return
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            simulate.check_interrupt()
            yield from done

    def _execute_all(self, docs: list[dict]) -> tuple[list[simulate.SimResult], list[bool]]:
        """The runs of ``docs``, and for each whether this start uses it for the first time."""
        simulate.check_interrupt()
        out: list = [None] * len(docs)
        keys = [self._run_dir(doc) for doc in docs]
        first = []
        for key in keys:
            first.append(key not in self._used)
            self._used.add(key)
        waiting: dict = {}  # future -> (its folder, the indices of docs it answers)
        for k, (doc, key) in enumerate(zip(docs, keys, strict=True)):
            hit = None if key in self._inflight else self.cached(doc)  # a run started ahead is counted as run
            if hit is not None:
                out[k] = hit
                self.reused += first[k]
                self.progress.tick(None, hit.ok)
                continue
            if key not in self._inflight:
                self._inflight[key] = self._submit(doc)
            waiting.setdefault(self._inflight[key], (key, []))[1].append(k)
        try:
            for f in self._completed(list(waiting)):
                key, ks = waiting[f]
                res = f.result()
                del self._inflight[key]
                for k in ks:
                    out[k] = res
                self._account(res)
        except BaseException:  # Ctrl-C, a signal: start nothing more, end the running YADE processes
            self.stop()
            raise
        return out, first

    def stop(self):
        """End the runs in flight (those started ahead too) and start no more."""
        if self._pool is not None:
            simulate.stop_runs()  # a worker about to start its process now does not start it
            self._pool.shutdown(wait=True, cancel_futures=True)  # quick: the killed runs return at once
            simulate.allow_runs()
            self._pool = None
        elif self.client is not None and self._inflight:
            self.client.cancel(list(self._inflight.values()))
        self._inflight.clear()

    def close(self):
        """The study is over: runs started ahead that no stage collected (it failed first) are ended."""
        if self._inflight:
            self.stop()
        elif self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def accounts(self) -> dict:
        """What this start ran and reused, and the time: ``yade_s`` the CPU time of the runs it executed,
        ``used_yade_s`` that of every run the stages used (whichever start ran it: the study's cost),
        ``parallel_speedup`` the runs' process wall time over the time runs were in flight (how many
        ran at once; None when nothing ran)."""
        return {"reused": self.reused, "executed": self.executed, "yade_s": self.yade_seconds,
                "yade_wall_s": self.process_seconds, "simulating_wall_s": self.execute_seconds,
                "used_yade_s": sum(v["yade_s"] for v in self.stage_runs.values()),
                "parallel_speedup": self.process_seconds / self.execute_seconds
                if self.executed and self.execute_seconds > 0 else None, "stage_runs": self.stage_runs}

    def _account(self, res):
        self.executed += 1
        self.yade_seconds += res.yade_s
        self.process_seconds += res.wall_time_s
        self.progress.tick(res.wall_time_s, res.ok)
        self.save_starts()

    def docs(self, points: Sequence[Point], tests: Sequence[str] | None = None) -> list[dict]:
        """The parameter documents of ``points``: each point's ``tests`` in turn (the funnel and the
        study's shear test by default)."""
        tests = ("repose", self.cfg.shear_test) if tests is None else tests
        return [self.doc(t, p.contact, p.seed, p.extra) for p in points for t in tests]

    def results(self, stage: str, docs: list[dict]) -> list[simulate.SimResult]:
        """The runs of ``docs`` (stored or executed), counted under ``stage``, in order."""
        self.progress.start(stage, len(docs))
        return self._execute(docs, stage)

    def collect(self, doc: dict, stage: str, label: str) -> simulate.SimResult:
        """The one run of ``doc`` (started ahead or not) as the whole of ``stage``, its warnings noted."""
        self.progress.start(stage, 1)
        r = self._execute([doc], stage)[0]
        self.note_warnings(stage, label, doc["test"], r)
        return r

    def evaluate(self, stage: str, points: Sequence[Point], tests: Sequence[str] | None = None) -> list[PointResult]:
        """Responses of each point; a failed run is retried once with another seed."""
        tests = ("repose", self.cfg.shear_test) if tests is None else tuple(tests)
        self.progress.start(stage, len(points) * len(tests))
        results = self._execute(self.docs(points, tests), stage)
        by_point = [dict(zip(tests, results[i * len(tests):(i + 1) * len(tests)], strict=True))
                    for i in range(len(points))]
        retry = [(i, t) for i, runs in enumerate(by_point) for t, r in runs.items() if not r.ok]
        attempts = {i: 1 for i in range(len(points))}
        if retry:
            self.progress.start(f"{stage} (retries)", len(retry))
            rdocs = [self.doc(t, points[i].contact, points[i].seed + RETRY_SEED_SHIFT, points[i].extra) for i, t in retry]
            for (i, t), r in zip(retry, self._execute(rdocs, stage), strict=True):
                by_point[i][f"{t}_first_failure"] = by_point[i][t]
                by_point[i][t] = r
                attempts[i] = 2
        for p, runs in zip(points, by_point, strict=True):
            for t in tests:
                self.note_warnings(stage, p.label, t, runs[t])
        return [self._responses(p, runs, attempts[i]) for i, (p, runs) in enumerate(zip(points, by_point, strict=True))]

    def note_warnings(self, stage: str, label: str, test: str, r: simulate.SimResult):
        run = os.path.relpath(r.run_dir, self.folder) if r.run_dir else ""
        if run in self._noted:  # a run two stages use (the joint design's column is the extension's runs)
            return
        if run:
            self._noted.add(run)
        self.warnings += [{"stage": stage, "point": label, "test": test, "seed": r.params.get("seed"), "run": run,
                           "warning": w} for w in r.warnings]

    def _responses(self, point: Point, runs: dict, attempts: int) -> PointResult:
        resp = {r: float("nan") for r in RESPONSES}
        missing = []
        rep = runs.get("repose")
        if rep is not None:
            if rep.ok:
                resp["repose_angle_deg"] = rep.metrics["repose_angle_deg"]
            else:
                missing.append(f"repose: {rep.reason}")
        sh = runs.get(self.cfg.shear_test)
        if sh is not None:
            if sh.ok:
                fit = mohr_coulomb.fit(sh.metrics["normal_stress_kPa"], sh.metrics["peak_shear_stress_kPa"])
                resp["friction_angle_deg"] = fit.friction_angle_deg
                resp["cohesion_kPa"] = fit.cohesion_kPa
            else:
                missing.append(f"shear: {sh.reason}")
        return PointResult(point, resp, runs, missing, attempts)
