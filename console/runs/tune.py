"""Gain tuning and parameter sweeps over many headless runs, on Ray Tune (docs/method.md §12).

    tactile-console tune --task edge-servo [--param NAME=LO:HI[:log] ...] [--trials 32]
                         [--seeds 0,1,2] [--objective settle_time_s] [--grid] [--duration 6]
                         [--address HOST:PORT] [--workers N] [--out DIR]

- A **trial** is one headless run of the task (``console.runs.runner.run_task``) per seed with the
  trial's values: task parameters through the preset, the console's gains and impedance as
  ``gains=`` / ``impedance=`` overrides (``console/runs/tune_space.py`` names them). Its objective is
  the **median over the seeds**; a run that loses the contact, exceeds the preset's force limit,
  trips the safety monitor or gives no number (never settled) makes the trial **failed**: it is
  recorded with its reason and carries no objective (the searcher alone is told the worst
  score, ``FAILED_SCORE``: TPE ranks the trials, so it learns only that the region is bad).
- The search is Ray Tune's ``Tuner`` with its Optuna searcher (TPE, seeded; the defaults are the
  first point evaluated); ``--grid`` is a full factorial sweep (``tune.grid_search``, Ray's basic
  variant generator) instead.
- The engine is a local Ray started in this process (``ray.init(address="local")``: never a
  cluster that happens to run on the machine), one worker per core; ``--address`` joins an
  existing cluster (``ray start --head`` on one machine, ``ray start --address HEAD:PORT`` on the
  others). Workers import ``console.runs.tune.ray_trial`` from the installed package; each trial asks
  for one CPU; actors are reused between trials.
- Progress (trials done, failed, best so far, ETA) is printed and written to ``OUT/progress.json``
  as each trial finishes, and every finished trial is appended to ``OUT/trials.jsonl`` at once,
  so Ctrl-C keeps them. Then ``console/runs/tune_report.py`` writes the CSV, JSON, map, best
  parameter file and the re-run of the best and the default values on held-out seeds.

Nothing here runs in the console's control process: the console's Tune panel starts this
command as a process of its own (``panels/tune.py``).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import tempfile
import time
from typing import Any

import numpy as np

from console.runtime.backend import BackendFactory
from console.tasks.presets import load_preset
from console.runs import tune_report
from console.runs.tune_report import plot_map
from console.runs.trial import FIGURES, OBJECTIVES, TuneSpec, evaluate
from console.runs.tune_space import default_values

FAILED_SCORE = 1e9  # what the searcher is told of a failed trial: TPE ranks trials, so this only says "worst"
MAP_EVERY_S = 3.0  # the map is redrawn at most this often while the tune runs


def ray_trial(config: dict[str, Any], spec: dict[str, Any]) -> None:
    """The Ray Tune trainable (function API): one trial, reported once."""
    from ray import tune  # lazy: Ray starts only for a tune, and costs ~1 s to import

    values = {spec["names"][k]: v for k, v in config.items() if k in spec["names"]}
    res = evaluate(spec["task"], values, spec["seeds"], spec["duration_s"], spec["objective"], spec["factory"],
                   spec["fixed"])
    score = res["objective"] if res["objective"] is not None else (FAILED_SCORE if spec["mode"] == "min"
                                                                   else -FAILED_SCORE)
    tune.report({"score": score, "trial_json": json.dumps(res, default=float)})


# -- the driver -----------------------------------------------------------------------------------
def _param_space(spec: TuneSpec) -> dict[str, Any]:
    from ray import tune  # lazy: Ray starts only for a tune, and costs ~1 s to import

    out: dict[str, Any] = {}
    for s in spec.space:
        if spec.grid:
            out[s.key] = tune.grid_search(list(s.values))
        elif s.values:
            out[s.key] = tune.choice(list(s.values))
        elif s.integer:
            out[s.key] = tune.lograndint(int(s.lo), int(s.hi) + 1) if s.log else tune.randint(int(s.lo), int(s.hi) + 1)
        else:
            out[s.key] = tune.loguniform(s.lo, s.hi) if s.log else tune.uniform(s.lo, s.hi)
    return out


def n_trials(spec: TuneSpec) -> int:
    return int(np.prod([len(s.values) for s in spec.space])) if spec.grid else spec.trials


class Progress:
    """Trials done, failed, the best so far and an ETA: printed, and in ``OUT/progress.json``."""

    def __init__(self, spec: TuneSpec, total: int, stream=sys.stdout):
        self.spec, self.total, self.stream = spec, total, stream
        self.t0 = time.monotonic()
        self.trials: list[dict[str, Any]] = []
        self.state = "running"
        self.jsonl = spec.out / "trials.jsonl"
        self.jsonl.write_text("")
        self.defaults = default_values(load_preset(spec.task, spec.fixed), spec.space)
        self._map_t = 0.0
        self.write()

    def best(self) -> dict[str, Any] | None:
        ok = [t for t in self.trials if t["objective"] is not None]
        if not ok:
            return None
        key = (lambda t: t["objective"]) if self.spec.mode == "min" else (lambda t: -t["objective"])
        return min(ok, key=key)

    def add(self, trial: dict[str, Any]) -> None:
        trial = dict(trial, trial=len(self.trials))
        self.trials.append(trial)
        with self.jsonl.open("a") as f:
            f.write(json.dumps(trial, default=float) + "\n")
        self.write()
        if time.monotonic() - self._map_t >= MAP_EVERY_S:  # the map while it runs (the console shows it)
            self._map_t = time.monotonic()
            try:
                plot_map(self.spec.out / "map.png", self.spec, self.trials, self.defaults)
            except Exception as e:  # a drawing problem must not end the tune
                print(f"tune: map not drawn: {e}", file=self.stream, flush=True)
        done, failed = len(self.trials), sum(t["failed"] for t in self.trials)
        b = self.best()
        unit = OBJECTIVES[self.spec.objective][1]
        best = (f"best {self.spec.objective} {b['objective']:.4g} {unit} ("
                + ", ".join(f"{k}={v:.4g}" for k, v in b["values"].items()) + ")") if b else "no result yet"
        eta = self.eta()
        print(f"tune: {done}/{self.total} trials done ({failed} failed); {best}; "
              f"ETA {'-' if eta is None else f'{eta:.0f} s'}", file=self.stream, flush=True)

    def eta(self) -> float | None:
        done = len(self.trials)
        if not done:
            return None
        return max(0.0, (time.monotonic() - self.t0) / done * (self.total - done))

    def write(self, **extra: Any) -> None:
        b = self.best()
        doc = {"state": self.state, "task": self.spec.task, "objective": self.spec.objective, "mode": self.spec.mode,
               "total": self.total, "done": len(self.trials), "failed": sum(t["failed"] for t in self.trials),
               "elapsed_s": time.monotonic() - self.t0, "eta_s": self.eta(),
               "best": None if b is None else {"objective": b["objective"], "values": b["values"]}, **extra}
        tmp = self.spec.out / "progress.json.tmp"
        tmp.write_text(json.dumps(doc, default=float))
        tmp.replace(self.spec.out / "progress.json")


def _callback(progress: Progress):
    from ray import tune  # lazy: Ray starts only for a tune, and costs ~1 s to import

    class _Reporter(tune.Callback):
        def on_trial_complete(self, iteration, trials, trial, **info):  # noqa: ARG002
            res = trial.last_result or {}
            if "trial_json" in res:
                progress.add(json.loads(res["trial_json"]))

        def on_trial_error(self, iteration, trials, trial, **info):  # noqa: ARG002
            values = {progress.spec.space[i].name: trial.config.get(s.key)
                      for i, s in enumerate(progress.spec.space)}
            progress.add({"values": values, "runs": [], "failed": True, "objective": None,
                          "reason": f"worker error (see {trial.local_path or 'the Ray logs'})",
                          **{k: None for k in FIGURES}, "contact_lost": False, "wall_s": None})

    return _Reporter()


# One simulation per CPU: the workers' numeric thread pools stay at one thread, or two workers on
# two cores oversubscribe them (measured on 2 cores: speed-up 1.31x -> 1.49x, docs/performance.md).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}


def start_ray(address: str | None, workers: int | None) -> int:
    """Start (embedded) or join (``address``) Ray; the number of trials run at once. Every
    worker runs with single-threaded numeric pools (``WORKER_ENV``)."""
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Ray's own progress table off: ours is printed
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    import ray  # lazy: Ray starts only for a tune, and costs ~1 s to import

    if address:
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=False,
                     runtime_env={"env_vars": WORKER_ENV})
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ConnectionError(f"cannot join the Ray cluster at {address}: {e}") from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        return max(1, min(workers or cpus, cpus))
    n = workers or os.cpu_count() or 1
    ray.init(address="local", num_cpus=n, include_dashboard=False, log_to_driver=False, configure_logging=False,
             object_store_memory=100 * 1024 * 1024, runtime_env={"env_vars": WORKER_ENV})
    return n


def run_trials(spec: TuneSpec, factory: BackendFactory, concurrency: int, progress: Progress) -> bool:
    """Run the tune's trials on the Ray already started; False if interrupted (Ctrl-C)."""
    from ray import tune  # lazy: Ray starts only for a tune, and costs ~1 s to import

    param_space = _param_space(spec)
    if spec.grid:
        search_alg, samples = None, 1
    else:
        import optuna  # lazy: Optuna loads only with the search
        from ray.tune.search.optuna import OptunaSearch

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        defaults = default_values(load_preset(spec.task, spec.fixed), spec.space)
        first = [{s.key: defaults[s.name] for s in spec.space}]
        if not all((defaults[s.name] in s.values) if s.values else (s.lo <= defaults[s.name] <= s.hi)
                   for s in spec.space):
            first = None  # the defaults lie outside the given ranges: start from the sampler
        search_alg = OptunaSearch(metric="score", mode=spec.mode, points_to_evaluate=first,
                                  sampler=optuna.samplers.TPESampler(seed=spec.search_seed))
        samples = spec.trials
    trainable = tune.with_resources(tune.with_parameters(ray_trial, spec=spec.worker_spec(factory)), {"cpu": 1})
    storage = tempfile.mkdtemp(prefix="tactile-tune-ray-")
    tuner = tune.Tuner(
        trainable, param_space=param_space,
        tune_config=tune.TuneConfig(metric="score", mode=spec.mode, search_alg=search_alg, num_samples=samples,
                                    max_concurrent_trials=concurrency, reuse_actors=True),
        run_config=tune.RunConfig(name="tune", storage_path=storage, verbose=0, callbacks=[_callback(progress)],
                                  failure_config=tune.FailureConfig(max_failures=0)))
    interrupted = False
    try:
        tuner.fit()
    except KeyboardInterrupt:
        interrupted = True
    finally:
    
        shutil.rmtree(storage, ignore_errors=True)
    return not interrupted and len(progress.trials) >= progress.total


def holdout_runs(spec: TuneSpec, factory: BackendFactory, best: dict[str, Any], defaults: dict[str, Any]
                 ) -> dict[str, dict[str, Any]]:
    """The best and the default values re-run on the held-out seeds, on Ray (both at once)."""
    import ray  # lazy: Ray starts only for a tune, and costs ~1 s to import

    remote = ray.remote(num_cpus=1)(evaluate)
    refs = {name: remote.remote(spec.task, vals, list(spec.holdout), spec.duration_s, spec.objective, factory,
                                spec.fixed)
            for name, vals in (("defaults", defaults), ("best", best))}
    return {name: ray.get(ref) for name, ref in refs.items()}


def tune_main(spec: TuneSpec, factory: BackendFactory, stream=sys.stdout) -> int:
    """The ``tune`` command: search, then the report (``console/runs/tune_report.py``). 0 on success,
    130 when interrupted (the finished trials are written), 1 if no trial succeeded."""
    spec.out.mkdir(parents=True, exist_ok=True)
    total = n_trials(spec)
    progress = Progress(spec, total, stream)
    t0 = time.perf_counter()
    concurrency = start_ray(spec.address, spec.workers)
    where = f"the Ray cluster at {spec.address}" if spec.address else "an embedded Ray"
    print(f"tune: {spec.task}: {total} trials x {len(spec.seeds)} seed(s) x {spec.duration_s:g} s on {where}, "
          f"{concurrency} at once; {'grid' if spec.grid else 'Optuna (TPE)'} over "
          + "; ".join(s.text() for s in spec.space) + f"; objective {spec.objective} ({spec.mode}, median over seeds)",
          file=stream, flush=True)
    import ray  # lazy: Ray starts only for a tune, and costs ~1 s to import

    try:
        complete = run_trials(spec, factory, concurrency, progress)
        holdout = None
        best = progress.best()
        defaults = default_values(load_preset(spec.task, spec.fixed), spec.space)
        if complete and best is not None and spec.holdout:
            print(f"tune: re-running the best and the default values on held-out seeds "
                  f"{', '.join(map(str, spec.holdout))}", file=stream, flush=True)
            prev = signal.getsignal(signal.SIGINT)
            try:
                holdout = holdout_runs(spec, factory, best["values"], defaults)
            except KeyboardInterrupt:
                complete = False
            finally:
                signal.signal(signal.SIGINT, prev)
    finally:
        ray.shutdown()
    progress.state = "done" if complete else "interrupted"
    files = tune_report.write_all(spec, progress.trials, defaults, holdout, time.perf_counter() - t0)
    progress.write(files=[str(f) for f in files])
    print(tune_report.summary_text(spec, progress.trials, defaults, holdout), file=stream, flush=True)
    print(f"tune: wrote {', '.join(str(f) for f in files)}", file=stream, flush=True)
    if not complete:
        print(f"tune: interrupted after {len(progress.trials)} of {total} trials; the finished ones are kept",
              file=stream, flush=True)
        return 130
    return 0 if progress.best() is not None else 1
