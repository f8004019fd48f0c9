"""``ctr-oct benchmark``: every (agent, env, task, seed) of a spec trained and evaluated on Ray.

A spec (YAML; shipped: ``configs/benchmarks/default.yaml`` = PPO and SAC on Coords, 5 seeds,
task xy; ``configs/benchmarks/pixels.yaml``: the pixel agent at ξ = 10 µm) lists the agents
(algorithm, env id, optional config and timesteps), the training seeds, the tasks, the held-out
episodes per run, the conditions and the servos to compare with. Each run is one Ray task that
calls the training code of ``ctr-oct train`` (:func:`ctr_oct_env.agents.train.train`) and then the
held-out protocol of ``ctr-oct evaluate`` (:func:`ctr_oct_env.agents.evaluate.evaluate`, seeds
1 000 000, ...) on the run's best model; the servos are evaluated once per task on the same
seeds. The runs are aggregated across seeds with rliable (:mod:`ctr_oct_env.agents.across_runs`).

- **Ray**: a local Ray started in this process on 127.0.0.1 by default (nothing to set up),
  or ``--address`` / ``RAY_ADDRESS`` for an existing cluster, whose nodes must have this package
  installed: each worker imports it (the remote functions live in this module, and training
  makes its envs from ``"ctr_oct_env:<id>"``).
- **CPUs**: a run reserves one CPU (the native vector env steps its envs in the trainer's
  process), ``n_envs`` with ``vec_env: subproc`` (one worker process per env), or
  ``--cpus-per-run``; every process it starts uses one thread
  (:data:`~ctr_oct_env.agents.distributed.THREAD_ENV`), so runs never oversubscribe the cores.
- **Resumable**: a run writes ``run.json`` when it is done; a rerun skips it (and refuses a run
  folder made with another config). **Retries**: a run that fails is retried once, then reported
  in the report's failed-runs table and in ``benchmark.json``, never dropped.

Output folder: ``runs/<id>/`` (each run: the files of ``ctr-oct train``, ``heldout/`` with the
evaluation's files, ``run.json``), ``servos/<name>_<task>/``, ``report.md``, ``runs.csv``,
``benchmark.json`` and the figures.
"""

from __future__ import annotations

import csv
import hashlib
import json
import tempfile
import time
import traceback
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ctr_oct_env.agents.config import ALGOS, TrainConfig, load_config, short_name
from ctr_oct_env.agents.evaluate import CONDITIONS, DEFAULT_EPISODES
from ctr_oct_env.calibration.transfer import resolve as resolve_config
from ctr_oct_env.config import ConfigError, preset_text
from ctr_oct_env.registration import PLANE_IDS

SPECS_DIR = "benchmarks"  # configs/benchmarks/<name>.yaml, package data
DEFAULT_SPEC = "default"
RETRIES = 1
SPEC_KEYS = ("name", "agents", "seeds", "tasks", "episodes", "conditions", "servos", "tolerance_um",
             "eval_config", "description")  # fmt: skip
AGENT_KEYS = ("name", "algo", "env", "config", "env_config", "timesteps", "train_tolerance_um")


@dataclass(frozen=True)
class AgentEntry:
    """One agent of a spec: an algorithm on an env id, from a config (default: the shipped one)."""

    name: str
    algo: str
    env: str
    config: str | None = None
    timesteps: int | None = None
    # the env config it trains on (None: its training config's), e.g. "calibration:calibrated"
    # (ctr_oct_env.calibration.transfer), a preset name or a YAML path
    env_config: str | None = None
    # the ξ it trains at, µm, when it differs from the spec's tolerance_um (evaluation's): an
    # agent that aims inside the stopping radius (None: the spec's, else its config's)
    train_tolerance_um: float | None = None


@dataclass
class Spec:
    """A benchmark: agents × seeds × tasks, each run evaluated on ``episodes`` held-out seeds."""

    name: str
    agents: list[AgentEntry]
    seeds: list[int]
    tasks: list[str] = field(default_factory=lambda: ["xy"])
    episodes: int = DEFAULT_EPISODES
    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))
    servos: list[str] = field(default_factory=lambda: ["servo", "servo-tuned"])
    # ξ to train (replacing the configs') and evaluate at, servos too (None: the env's)
    tolerance_um: float | None = None
    # the env config every run and servo is evaluated on, the conditions applied to it (None: the
    # default), e.g. "calibration:bench" (ctr_oct_env.calibration.transfer)
    eval_config: str | None = None
    description: str = ""


@dataclass(frozen=True)
class Run:
    """One (agent, task, seed) of a spec, fully resolved."""

    id: str
    agent: str
    task: str
    seed: int
    config: dict[str, Any]  # TrainConfig.to_dict()
    episodes: int
    conditions: tuple[str, ...]
    tolerance_um: float | None = None  # the evaluation's ξ (None: the env's)
    eval_config: str | None = None  # the evaluation's env config (None: the default)

    def fingerprint(self) -> str:
        """What makes two runs the same run (its config and protocol), as a short hash."""
        # fields added since runs were first recorded count only when set, so a finished run of
        # an older version is still found (resumable) as long as it did not use them
        config = {k: v for k, v in self.config.items()
                  if not (k in ("residual", "finish") and v is None)}
        protocol = {"config": config, "episodes": self.episodes, "conditions": self.conditions}
        if self.tolerance_um is not None:
            protocol["tolerance_um"] = self.tolerance_um
        if self.eval_config is not None:
            protocol["eval_config"] = resolve_config(self.eval_config)
        text = json.dumps(protocol, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _spec_text(spec: str | Path) -> tuple[str, str]:
    text = str(spec)
    if "/" in text or text.endswith((".yaml", ".yml")):
        path = Path(text)
        if not path.is_file():
            raise FileNotFoundError(f"benchmark spec {path} not found")
        return path.read_text(), str(path)
    try:
        return preset_text(f"{SPECS_DIR}/{text}.yaml"), f"shipped spec {text!r}"
    except ConfigError:
        raise ValueError(f"unknown benchmark spec {text!r} (shipped: {shipped_specs()})") from None


def shipped_specs() -> list[str]:
    """Names of the specs shipped in ``configs/benchmarks/``."""
    from importlib import resources

    folder = resources.files("ctr_oct_env.presets").joinpath(SPECS_DIR)
    return sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".yaml"))


def load_spec(
    spec: str | Path = DEFAULT_SPEC,
    seeds: Sequence[int] | None = None,
    timesteps: int | None = None,
    episodes: int | None = None,
    tasks: Sequence[str] | None = None,
) -> Spec:
    """A shipped spec by name or a YAML path, with command-line overrides (None: keep)."""
    from ctr_oct_env.baselines.servos import PLANE_SERVOS, SERVOS

    text, where = _spec_text(spec)
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; known: {list(SPEC_KEYS)}")
    agents = []
    for i, raw in enumerate(data.get("agents") or []):
        bad = sorted(set(raw) - set(AGENT_KEYS))
        if bad:
            raise ValueError(f"{where}: agents[{i}]: unknown keys {bad}; known: {AGENT_KEYS}")
        entry = AgentEntry(
            name=str(raw.get("name", raw.get("algo"))),
            algo=str(raw.get("algo")),
            env=str(raw.get("env", "CTROCT-Coords-v1")),
            config=raw.get("config"),
            timesteps=timesteps if timesteps is not None else raw.get("timesteps"),
            env_config=raw.get("env_config"),
            train_tolerance_um=raw.get("train_tolerance_um"),
        )
        if entry.algo not in ALGOS:
            raise ValueError(f"{where}: agents[{i}]: unknown algo {entry.algo!r}; use {ALGOS}")
        if entry.env not in PLANE_IDS:
            raise ValueError(f"{where}: agents[{i}]: unknown env {entry.env!r}")
        agents.append(entry)
    if not agents:
        raise ValueError(f"{where}: no agents")
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: agent names must differ, got {names}")
    out = Spec(
        name=str(data.get("name", Path(str(spec)).stem)),
        agents=agents,
        seeds=[int(s) for s in (seeds if seeds is not None else data.get("seeds", [0]))],
        tasks=list(tasks if tasks is not None else data.get("tasks", ["xy"])),
        episodes=int(episodes if episodes is not None else data.get("episodes", DEFAULT_EPISODES)),
        conditions=list(data.get("conditions", list(CONDITIONS))),
        servos=list(data.get("servos", ["servo", "servo-tuned"])),
        tolerance_um=data.get("tolerance_um"),
        eval_config=data.get("eval_config"),
        description=str(data.get("description", "")),
    )
    _check_spec(out, where, {n: SERVOS[n] for n in PLANE_SERVOS})  # the specs' ids are planes
    return out


def _check_env_config(value: Any, where: str) -> None:
    """A spec's env config reference: a calibration scenario, a preset name or a YAML path."""
    from ctr_oct_env.calibration import transfer
    from ctr_oct_env.envs import EnvConfig

    if value is None:
        return
    if not isinstance(value, str):
        raise ValueError(f"{where}: {value!r}: give a preset name, a YAML path or "
                         f"'{transfer.PREFIX}<scenario>'")  # fmt: skip
    try:
        transfer.check(value)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    if not value.startswith(transfer.PREFIX):
        EnvConfig.from_any(value)  # a bad preset or file fails here, naming it


def _check_spec(spec: Spec, where: str, servos: dict[str, Any]) -> None:
    _check_env_config(spec.eval_config, f"{where}: eval_config")
    for a in spec.agents:
        _check_env_config(a.env_config, f"{where}: agent {a.name!r}: env_config")
    if not spec.seeds or len(set(spec.seeds)) != len(spec.seeds):
        raise ValueError(f"{where}: seeds must be distinct and at least one, got {spec.seeds}")
    if spec.episodes < 1:
        raise ValueError(f"{where}: episodes must be at least 1, got {spec.episodes}")
    bad = [t for t in spec.tasks if t not in ("x", "y", "xy")]
    if bad or not spec.tasks:
        raise ValueError(f"{where}: tasks must be among x, y, xy, got {spec.tasks}")
    bad = [c for c in spec.conditions if c not in CONDITIONS]
    if bad or not spec.conditions:
        raise ValueError(f"{where}: conditions must be among {list(CONDITIONS)}, got {bad}")
    bad = [s for s in spec.servos if s not in servos]
    if bad:
        raise ValueError(f"{where}: unknown servo(s) {bad}; choose from {list(servos)}")
    tols = [("tolerance_um", spec.tolerance_um)] + [
        (f"agent {a.name!r}: train_tolerance_um", a.train_tolerance_um) for a in spec.agents]
    for key, tol in tols:
        if tol is not None and (isinstance(tol, bool) or not isinstance(tol, int | float)
                                or tol <= 0):
            raise ValueError(f"{where}: {key} must be a positive number of µm, got {tol!r}")


def runs(spec: Spec) -> list[Run]:
    """Every (agent, task, seed) run of ``spec``, its training config resolved and checked."""
    out = []
    for agent in spec.agents:
        for task in spec.tasks:
            for seed in spec.seeds:
                cfg = load_config(
                    agent.algo, agent.env, agent.config, seed=seed, n_timesteps=agent.timesteps
                )
                cfg.env_kwargs = {**cfg.env_kwargs, "task": task}
                if agent.env_config is not None:
                    cfg.env_kwargs["config"] = resolve_config(agent.env_config)
                train_tol = agent.train_tolerance_um or spec.tolerance_um
                if train_tol is not None:
                    cfg.env_kwargs["config"] = _at_tolerance(cfg.env_kwargs.get("config"),
                                                             train_tol, agent.name)
                cfg.eval_freq = min(cfg.eval_freq, cfg.n_timesteps)
                short = short_name(agent.env)
                run_id = f"{agent.name}_{short}_{task}_s{seed}"
                out.append(
                    Run(run_id, agent.name, task, seed, cfg.to_dict(), spec.episodes,
                        tuple(spec.conditions), spec.tolerance_um, spec.eval_config)
                )  # fmt: skip
    return out


def _at_tolerance(config: Any, tolerance_um: float, agent: str) -> dict[str, Any]:
    """An agent's env config (None or a mapping) with the spec's ξ, which replaces the one the
    agent's training config sets (the spec's ``tolerance_um`` is the benchmark's ξ)."""
    if config is not None and not isinstance(config, dict):
        raise ValueError(f"agent {agent!r}: a spec's tolerance_um needs its env config as a "
                         f"mapping, not {config!r}")  # fmt: skip
    task = dict((config or {}).get("task") or {})
    return {**(config or {}), "task": {**task, "tolerance_um": tolerance_um}}


def _config(run: Run) -> TrainConfig:
    return TrainConfig(**run.config)


def run_one(run: Run, folder: str) -> dict[str, Any]:
    """Train and evaluate one run in ``folder`` (what a Ray task executes); returns its record."""
    from ctr_oct_env.agents.train import train

    out = Path(folder)
    t0 = time.perf_counter()
    train(_config(run), out, progress_bar=False, command=f"ctr-oct benchmark (run {run.id})")
    train_s = time.perf_counter() - t0
    best = out / "best_model.zip"
    model = best if best.is_file() else out / "model.zip"
    t1 = time.perf_counter()
    results, episodes = _evaluate_model(run, model)
    eval_s = time.perf_counter() - t1
    meta = json.loads((out / "meta.json").read_text())
    record = {**_finisher_version(run),
        "id": run.id,
        "agent": run.agent,
        "task": run.task,
        "seed": run.seed,
        "status": "done",
        "fingerprint": run.fingerprint(),
        "model": model.name,
        "timesteps": meta["timesteps"],
        "train_s": round(train_s, 1),
        "eval_s": round(eval_s, 1),
        "results": results,
        "episodes": episodes,
    }
    (out / "run.json").write_text(json.dumps(record, indent=1, default=float))
    return record


def _evaluate_model(run: Run, model: Path) -> tuple[dict[str, Any], dict[str, list]]:
    """A run's held-out evaluation of its saved ``model``: (figures, episode rows) per
    condition."""
    from ctr_oct_env.agents.evaluate import evaluate, summary_row

    _, result = evaluate(
        policies=[str(model)],
        episodes=run.episodes,
        out=model.parent / "heldout",
        config=resolve_config(run.eval_config),
        task=run.task,
        tolerance_um=run.tolerance_um,
        conditions=run.conditions,
        plots=False,
        progress=False,
    )
    name = result["specs"][0].name
    results = {c: summary_row(result["summary"][c][name]) for c in run.conditions}
    episodes = {c: [o.row() for o in result["results"][c][name]] for c in run.conditions}
    return results, episodes


SAME_EPISODE = ("seed", "success", "steps", "reason", "final_error_um")  # what a re-run keeps


def retimed(record: dict[str, Any], rows: dict[str, list], folder: Path) -> dict[str, Any]:
    """``record`` (a finished run's or servo's, made before episode rows carried their bench
    time) with the episode rows of a re-run of its evaluation ``rows``, after checking that the
    re-run gave the same episodes (:data:`SAME_EPISODE`); written back to ``folder``."""
    for cond, old in record["episodes"].items():
        new = rows[cond]
        same = len(old) == len(new) and all(
            all(o.get(k) == n.get(k) for k in SAME_EPISODE) for o, n in zip(old, new, strict=True)
        )
        if not same:
            raise ValueError(
                f"{folder}: re-evaluating {record['id']} to record its bench time gave other "
                f"{cond} episodes than its run.json: it was made on another simulator; use "
                "another --out"
            )
    record = {**record, "episodes": rows}
    (folder / "run.json").write_text(json.dumps(record, indent=1, default=float))
    return record


def _finisher_version(run: Run) -> dict[str, int]:
    """What a run evaluated with the Jacobian finisher records of it: the finisher's version."""
    from ctr_oct_env.agents.finish import versions

    return {} if run.config.get("finish") is None else versions()


def _stale_finisher(run: Run, record: dict[str, Any]) -> bool:
    """Whether a finished run was evaluated by an older finisher (records before version 2 do
    not say: version 1)."""
    mine = _finisher_version(run)
    return bool(mine) and record.get("finisher", 1) != mine["finisher"]


def reevaluated(run: Run, record: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``record`` (a finished run's, evaluated by an older finisher) with its saved model
    evaluated again by the current one (its training is the same: the finisher does not train);
    written back to ``folder``."""
    t0 = time.perf_counter()
    results, episodes = _evaluate_model(run, folder / record["model"])
    record = {**record, **_finisher_version(run), "results": results, "episodes": episodes,
              "eval_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
    (folder / "run.json").write_text(json.dumps(record, indent=1, default=float))
    return record


def _untimed(record: dict[str, Any]) -> bool:
    """Whether a finished record's episode rows predate their bench time (``bench_s``)."""
    rows = [e for eps in record["episodes"].values() for e in eps if e.get("error") is None]
    return any(e.get("bench_s") is None for e in rows)


def servo_fingerprint(servo: str, task: str, episodes: int, conditions: Sequence[str],
                      tolerance_um: float | None = None, eval_config: str | None = None) -> str:
    """What makes two servo evaluations the same (short hash)."""
    protocol = [servo, task, episodes, list(conditions)]
    protocol += [tolerance_um] if tolerance_um is not None else []
    protocol += [resolve_config(eval_config)] if eval_config is not None else []
    text = json.dumps(protocol, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def servo_one(servo: str, task: str, episodes: int, conditions: Sequence[str],
              tolerance_um: float | None, eval_config: str | None, folder: str) -> dict:
    """One servo on one task, held-out seeds, every condition (what a Ray task executes)."""
    from ctr_oct_env.agents.evaluate import evaluate, summary_row

    out = Path(folder)
    _, result = evaluate(
        policies=[servo], episodes=episodes, out=out, config=resolve_config(eval_config),
        task=task, conditions=conditions, tolerance_um=tolerance_um, plots=False,
        progress=False,
    )  # fmt: skip
    record = {
        "id": f"{servo}_{task}",
        "agent": servo,
        "task": task,
        "status": "done",
        "fingerprint": servo_fingerprint(servo, task, episodes, conditions, tolerance_um,
                                         eval_config),
        "results": {c: summary_row(result["summary"][c][servo]) for c in conditions},
        "episodes": {c: [o.row() for o in result["results"][c][servo]] for c in conditions},
    }
    (out / "run.json").write_text(json.dumps(record, indent=1, default=float))
    return record


def _finished(folder: Path, fingerprint: str) -> dict[str, Any] | None:
    """The record of a finished run in ``folder`` (None: not finished); refuses another config."""
    file = folder / "run.json"
    if not file.is_file():
        return None
    record = json.loads(file.read_text())
    if record.get("status") != "done":
        return None
    if record.get("fingerprint") != fingerprint:
        raise ValueError(
            f"{folder} holds run {record.get('id')} made with another config or protocol; "
            "use another --out or remove that folder"
        )
    return record


@dataclass
class Outcome:
    """What ``benchmark`` returns: every record, the failures, the folder and the wall-clock."""

    spec: Spec
    records: list[dict[str, Any]]
    servos: list[dict[str, Any]]
    failed: list[dict[str, Any]]
    skipped: list[str]
    out: Path
    wall_clock_s: float
    cpus_per_run: int
    cluster_cpus: float


def benchmark(
    spec: Spec,
    out: str | Path = "reports/benchmark",
    address: str | None = None,
    cpus: int | None = None,
    cpus_per_run: int | None = None,
    progress: bool = True,
) -> Outcome:
    """Run every missing run of ``spec`` on Ray (retrying a failure once); aggregate; report."""
    from ctr_oct_env.agents.distributed import start_ray

    out_dir = Path(out).resolve()
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    todo = runs(spec)
    per_run = cpus_per_run or max(
        (r.config["n_envs"] if r.config["vec_env"] == "subproc" else 1) for r in todo
    )
    if per_run < 1:
        raise ValueError(f"--cpus-per-run must be at least 1, got {per_run}")
    jobs: dict[str, tuple[str, tuple[Any, ...], str]] = {}  # id -> (kind, args, fingerprint)
    done: dict[str, dict[str, Any]] = {}
    for r in todo:
        folder = out_dir / "runs" / r.id
        jobs[r.id] = ("run", (r, str(folder)), r.fingerprint())
    for servo in spec.servos:
        for task in spec.tasks:
            sid = f"{servo}_{task}"
            fp = servo_fingerprint(servo, task, spec.episodes, spec.conditions, spec.tolerance_um,
                                   spec.eval_config)  # fmt: skip
            jobs[sid] = (
                "servo",
                (servo, task, spec.episodes, tuple(spec.conditions), spec.tolerance_um,
                 spec.eval_config, str(out_dir / "servos" / sid)),
                fp,
            )  # fmt: skip
    for jid, (kind, args, fp) in jobs.items():
        found = _finished(Path(args[-1]), fp)
        if found is not None and kind == "run" and _stale_finisher(args[0], found):
            if progress:
                print(f"benchmark: {jid} found finished, evaluated again by the finisher's "
                      "version (its model unchanged)", flush=True)  # fmt: skip
            found = reevaluated(args[0], found, Path(args[-1]))
        elif found is not None and _untimed(found):  # evaluated again, not trained again
            if progress:
                print(f"benchmark: {jid} found finished, its evaluation re-run for its bench "
                      "time", flush=True)  # fmt: skip
            folder = Path(args[-1])
            if kind == "run":
                rows = _evaluate_model(args[0], folder / found["model"])[1]
            else:
                with tempfile.TemporaryDirectory() as tmp:
                    rows = servo_one(*args[:-1], tmp)["episodes"]
            found = retimed(found, rows, folder)
        if found is not None:
            done[jid] = found
    skipped = sorted(done)
    pending = [j for j in jobs if j not in done]
    failed: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    cluster_cpus = float("nan")
    if pending:
        ray, started = start_ray(address, cpus)
        try:
            cluster_cpus = float(ray.cluster_resources().get("CPU", 0))
            if cluster_cpus < per_run:
                raise ValueError(
                    f"a run needs {per_run} CPUs and the Ray cluster has {cluster_cpus:g}"
                )
            remote_run = ray.remote(num_cpus=per_run, max_retries=0)(_guarded_run)
            remote_servo = ray.remote(num_cpus=1, max_retries=0)(_guarded_servo)
            attempts = dict.fromkeys(pending, 0)

            def submit(jid: str) -> Any:
                attempts[jid] += 1
                kind, args, _ = jobs[jid]
                return (remote_run if kind == "run" else remote_servo).remote(*args)

            refs = {submit(j): j for j in pending}
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                jid = refs.pop(ready[0])
                try:
                    result = ray.get(ready[0])
                except Exception as err:  # a worker that died: same as a raised run
                    result = {"status": "failed", "error": f"{type(err).__name__}: {err}"}
                if result.get("status") == "done":
                    done[jid] = result
                    if progress:
                        print(f"benchmark: {jid} done ({len(done)}/{len(jobs)})", flush=True)
                elif attempts[jid] <= RETRIES:
                    if progress:
                        print(f"benchmark: {jid} failed, retrying: {result['error']}", flush=True)
                    refs[submit(jid)] = jid
                else:
                    failed.append({"id": jid, "attempts": attempts[jid], **result})
                    _write_failure(Path(jobs[jid][1][-1]), jid, attempts[jid], result)
                    if progress:
                        print(f"benchmark: {jid} FAILED twice: {result['error']}", flush=True)
        finally:
            if started:
                ray.shutdown()
    wall = time.perf_counter() - t0
    servo_ids = {f"{s}_{t}" for s in spec.servos for t in spec.tasks}
    records = [done[r.id] for r in todo if r.id in done]
    servos = [done[j] for j in jobs if j in servo_ids and j in done]
    return Outcome(spec, records, servos, failed, skipped, out_dir, round(wall, 1), per_run,
                   cluster_cpus)  # fmt: skip


def _guarded(fn: Any, *args: Any) -> dict[str, Any]:
    try:
        return fn(*args)
    except Exception as err:  # reported to the driver, which retries or records it
        return {
            "status": "failed",
            "error": f"{type(err).__name__}: {err}",
            "traceback": traceback.format_exc(limit=8),
        }


def _guarded_run(run: Run, folder: str) -> dict[str, Any]:
    """:func:`run_one`, an exception returned as a failed record (the driver retries it)."""
    return _guarded(run_one, run, folder)


def _guarded_servo(*args: Any) -> dict[str, Any]:
    """:func:`servo_one`, an exception returned as a failed record."""
    return _guarded(servo_one, *args)


def _write_failure(folder: Path, jid: str, attempts: int, result: dict[str, Any]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    record = {"id": jid, "status": "failed", "attempts": attempts, **result}
    (folder / "run.json").write_text(json.dumps(record, indent=1, default=str))


def write_outputs(outcome: Outcome, command: str) -> tuple[str, dict[str, Any]]:
    """Aggregate across runs, write ``report.md``, ``runs.csv``, ``benchmark.json``, figures."""
    from ctr_oct_env.agents import across_runs

    agg = across_runs.aggregate(outcome.records, outcome.servos, outcome.spec)
    figures = across_runs.plots(agg, outcome.out)
    rows = across_runs.run_rows(outcome.records)
    with (outcome.out / "runs.csv").open("w", newline="") as f:
        if rows:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    info = {
        "spec": asdict(outcome.spec),
        "command": command,
        "wall_clock_s": outcome.wall_clock_s,
        "cpus_per_run": outcome.cpus_per_run,
        "cluster_cpus": outcome.cluster_cpus,
        "skipped": outcome.skipped,
        "failed": outcome.failed,
        "aggregate": across_runs.jsonable(agg),
    }
    (outcome.out / "benchmark.json").write_text(json.dumps(info, indent=1, default=str))
    md = across_runs.report(agg, outcome, figures, command)
    (outcome.out / "report.md").write_text(md)
    return md, agg


PUBLISHED = ("performance_profile.png", "interval_estimates.png")


def publish_results(agg: dict[str, Any], outcome: Outcome, command: str, folder: Path) -> None:
    """The docs' benchmark blocks: protocol, one across-runs table per condition, P(X > Y),
    the per-run table; and the figures. Named ``benchmark_*`` for the default spec,
    ``benchmark_<spec>_*`` for another shipped one."""
    import shutil

    from ctr_oct_env import publish
    from ctr_oct_env.agents import across_runs

    p = "benchmark" if outcome.spec.name == DEFAULT_SPEC else f"benchmark_{outcome.spec.name}"
    versions = {k: v for r in runs(outcome.spec) for k, v in _finisher_version(r).items()}
    bodies = {"protocol": across_runs.protocol(outcome),
              **{cond: across_runs.table(agg, cond) for cond in agg["conditions"]},
              "improvement": across_runs.improvement_table(agg),
              "findings": across_runs.findings(agg),
              "runs": across_runs.runs_table(outcome.records)}  # fmt: skip
    for part, body in bodies.items():
        publish.write_result(f"{p}_{part}", body, command, folder, versions=versions)
    for fig in PUBLISHED:
        if (outcome.out / fig).is_file():
            shutil.copy(outcome.out / fig, Path(folder) / f"{p}_{fig}")
