"""``ctr-oct sweep``: Ray Tune with an Optuna search and ASHA, for an agent or for the servo.

Every trial is scored by the shared harness (:mod:`ctr_oct_env.evaluation`) on **tuning seeds**
(:data:`~ctr_oct_env.agents.config.TUNING_SEED` = 500 000, 500 001, ...), disjoint from the
training workers' seeds (< 50 000), the EvalCallback's (50 000 + seed) and the held-out seeds
(≥ 1 000 000) of ``ctr-oct evaluate`` and ``ctr-oct benchmark``: a sweep never sees a held-out
episode.

The objective (maximized) is :func:`objective`: the success rate minus
:data:`ITERATION_WEIGHT` (0.001) times the mean iterations of the successful episodes. Success
comes first, because reaching ξ on the *true* error is the task; among equally reliable
controllers the faster one wins, at a rate of one percentage point of success for ten iterations
(the episode limit is 100 iterations, so the speed term never exceeds 0.1). The final error is
reported but not optimized: success already bounds it by ξ, and an episode ends at the first
iteration inside ξ, so below ξ it measures the size of the last step, not the precision asked for.

- **Servo** (``ctr-oct sweep servo``): one trial is one :class:`ServoConfig`; ASHA's resource is
  the number of episodes: a trial is scored after each ``episodes / rungs`` new tuning episodes
  and stopped early when it falls behind. The search starts from the paper's servo (λ = 0.1) and
  the same servo at λ = 0.3 and 1.0, so the best is at least as good as those on the tuning seeds.
- **3-D servo** (``ctr-oct sweep servo3d``): the same for the one servo on a volume
  (:class:`~ctr_oct_env.baselines.visual_servo.ServoConfig` with the volume's probing: gain,
  adaptive-gain profile, probing amplitude and series; Broyden is not searched) on
  ``CTROCT3D-Coords-v1`` tuning episodes, scored by the one episode loop
  (:func:`ctr_oct_env.evaluation.run_seeds`: success is "reached" with the true 3-D error within
  ξ, iterations include the probing moves).
  The search starts from the named 3-D servos ``servo3d`` (λ = 0.3) and ``servo3d-fast``
  (λ = 0.6) and the paper's λ = 0.1. Its best is frozen in ``configs/servo3d_tuned.yaml``
  (``servo3d-tuned``), and chosen against ``servo3d`` on validation seeds by
  ``ctr-oct evaluate --env CTROCT3D-Coords-v1 --policies servo3d servo3d-tuned --split
  validation``.
- **Agent** (``ctr-oct sweep ppo|sac|td3|sac-her``): one trial is one training run of the shipped
  config with sampled hyperparameters, by the training code of ``ctr-oct train``; ASHA's resource
  is training time: the model is evaluated on the same ``episodes`` tuning episodes after each
  ``timesteps / rungs`` steps.

Output folder: ``best.yaml`` (the servo: ServoConfig overrides in the format of
``configs/servo_tuned.yaml``; the 3-D servo: Servo3DConfig overrides in the format of
``configs/servo3d_tuned.yaml``; an agent: an rl-zoo3 config that ``ctr-oct train --config`` and
``python -m rl_zoo3.train -conf`` both read), ``trials.csv`` (every trial's parameters and last
scores), ``sweep.json`` (the same, the settings and the wall-clock).
"""

from __future__ import annotations

import csv
import json
import math
import pickle
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ctr_oct_env.agents.config import ALGOS, TUNING_SEED, TrainConfig, load_config
from ctr_oct_env.registration import PLANE_IDS, family

ITERATION_WEIGHT = 0.001  # objective: success rate − 0.001 × mean iterations of the successes
SERVO = "servo"
SERVO3D = "servo3d"
SERVO3D_ENV = "CTROCT3D-Coords-v1"
TARGETS: tuple[str, ...] = (SERVO, SERVO3D, *ALGOS)
METRIC = "objective"

# Search spaces: name -> (kind, *arguments). Kinds: "log" (log-uniform low, high), "uniform",
# "choice" (values). ``net_width`` is the width of both hidden layers (policy_kwargs.net_arch).
SERVO_SPACE: dict[str, tuple[Any, ...]] = {
    "gain": ("log", 0.05, 1.0),
    "adaptive_gain": ("choice", [False, True]),
    "adaptive_gain_ratio": ("uniform", 1.0, 10.0),
    "gain_slope_per_um": ("log", 1e-3, 1e-1),
    "probe_alpha3_rad": ("log", 0.005, 0.05),
    "probe_rho_m": ("log", 10e-6, 100e-6),
    "probe_series": ("choice", [1, 2, 3, 4]),
    "broyden": ("choice", [False, True]),
}
PAPER_SERVO = {
    "gain": 0.1, "adaptive_gain": False, "adaptive_gain_ratio": 4.0, "gain_slope_per_um": 0.01,
    "probe_alpha3_rad": 0.02, "probe_rho_m": 50e-6, "probe_series": 2, "broyden": False,
}  # fmt: skip
SERVO_STARTS = [PAPER_SERVO, {**PAPER_SERVO, "gain": 0.3}, {**PAPER_SERVO, "gain": 1.0}]
# The volume's servo: probing is a fraction of the action (probe_action); Broyden not searched
SERVO3D_SPACE: dict[str, tuple[Any, ...]] = {
    "gain": ("log", 0.05, 1.0),
    "adaptive_gain": ("choice", [False, True]),
    "adaptive_gain_ratio": ("uniform", 1.0, 10.0),
    "gain_slope_per_um": ("log", 1e-3, 1e-1),
    "probe_action": ("log", 0.1, 1.0),
    "probe_series": ("choice", [1, 2, 3]),
}
SERVO3D_DEFAULTS = {
    "gain": 0.3, "adaptive_gain": False, "adaptive_gain_ratio": 4.0, "gain_slope_per_um": 0.01,
    "probe_action": 0.5, "probe_series": 1,
}  # fmt: skip
# servo3d (λ 0.3), servo3d-fast (λ 0.6), the paper's λ 0.1: the named 3-D servos' settings
SERVO3D_STARTS = [SERVO3D_DEFAULTS, {**SERVO3D_DEFAULTS, "gain": 0.6},
                  {**SERVO3D_DEFAULTS, "gain": 0.1}]  # fmt: skip
SERVO_SPACES: dict[str, dict[str, tuple[Any, ...]]] = {SERVO: SERVO_SPACE, SERVO3D: SERVO3D_SPACE}
_OFF_POLICY_SPACE: dict[str, tuple[Any, ...]] = {
    "learning_rate": ("log", 1e-4, 3e-3),
    "batch_size": ("choice", [64, 128, 256, 512]),
    "gamma": ("uniform", 0.9, 0.99),
    "tau": ("log", 0.005, 0.05),
    "train_freq": ("choice", [1, 2, 4]),
    "net_width": ("choice", [64, 128, 256]),
}
AGENT_SPACES: dict[str, dict[str, tuple[Any, ...]]] = {
    "ppo": {
        "learning_rate": ("log", 1e-4, 2e-3),
        "n_steps": ("choice", [256, 512, 1024, 2048]),
        "batch_size": ("choice", [64, 128, 256]),
        "n_epochs": ("choice", [5, 10, 20]),
        "gamma": ("uniform", 0.9, 0.995),
        "gae_lambda": ("uniform", 0.8, 0.99),
        "clip_range": ("uniform", 0.1, 0.3),
        "ent_coef": ("log", 1e-8, 1e-2),
        "net_width": ("choice", [64, 128, 256]),
    },
    "sac": _OFF_POLICY_SPACE,
    "sac-her": _OFF_POLICY_SPACE,
    "td3": {**_OFF_POLICY_SPACE, "noise_std": ("uniform", 0.05, 0.5)},
}
AGENT_SPACES["td3"].pop("tau")


def objective(success_rate: float, iterations_mean: float) -> float:
    """Success rate (0–1) minus :data:`ITERATION_WEIGHT` × mean iterations of the successes."""
    return float(success_rate) - ITERATION_WEIGHT * float(iterations_mean)


def score(outcomes: Sequence[Any], time_limit: int) -> dict[str, float]:
    """The trial metrics of a set of harness outcomes (iterations: time limit if none succeeded)."""
    recs = [o.record for o in outcomes if o.record is not None]
    raised = [o.error for o in outcomes if o.record is None]
    return _metrics([(r.success, r.steps, r.final_error_um) for r in recs], raised, time_limit)


def _metrics(recs: Sequence[tuple[bool, int, float]], raised: Sequence[str], time_limit: int
             ) -> dict[str, float]:
    """Objective and figures of (success, steps, final error µm) per episode; ``raised``: the
    errors of the episodes that raised (counted as failures)."""
    n = len(recs) + len(raised)
    success = [bool(ok) for ok, _, _ in recs] + [False] * len(raised)
    steps = [st for ok, st, _ in recs if ok]
    finals = [fe for _, _, fe in recs]
    rate = float(np.mean(success)) if success else 0.0
    iterations = float(np.mean(steps)) if steps else float(time_limit)
    if raised and len(raised) == n:
        raise RuntimeError(f"every episode raised, the first: {raised[0]}")
    return {
        METRIC: objective(rate, iterations),
        "success_rate": rate,
        "iterations_mean": iterations,
        "final_error_median_um": float(np.median(finals)) if finals else float("nan"),
        "episodes": float(n),
        "raised": float(len(raised)),
    }


def _tune_space(space: Mapping[str, tuple[Any, ...]]) -> dict[str, Any]:
    from ray import tune

    kinds = {"log": tune.loguniform, "uniform": tune.uniform, "choice": tune.choice}
    return {name: kinds[kind](*args) for name, (kind, *args) in space.items()}


def servo_config(params: Mapping[str, Any], target: str = SERVO) -> dict[str, Any]:
    """A trial's parameters as ServoConfig overrides of the ``target``'s search space (plain
    Python types, YAML-ready)."""
    out: dict[str, Any] = {}
    for key in SERVO_SPACES[target]:
        value = params[key]
        out[key] = value.item() if hasattr(value, "item") else value
    return out


def agent_hyperparameters(base: TrainConfig, params: Mapping[str, Any]) -> dict[str, Any]:
    """``base``'s hyperparameters with a trial's sampled values (``net_width`` → net_arch)."""
    hp = dict(base.hyperparameters)
    for key, value in params.items():
        value = value.item() if hasattr(value, "item") else value
        if key == "net_width":
            pk = dict(hp.get("policy_kwargs") or {})
            pk["net_arch"] = [int(value), int(value)]
            hp["policy_kwargs"] = pk
        elif key in AGENT_SPACES[base.algo]:
            hp[key] = value
    return hp


@dataclass(frozen=True)
class Context:
    """What every trial of one sweep shares (passed to the trainables by Tune)."""

    target: str
    env_id: str
    task: str | None
    episodes: int
    rungs: int
    timesteps: int
    out: str


def _report(metrics: dict[str, float]) -> None:
    from ray import tune

    tune.report(metrics)


def _chunks(episodes: int, rungs: int) -> list[list[int]]:
    seeds = list(range(TUNING_SEED, TUNING_SEED + episodes))
    return [[int(s) for s in c] for c in np.array_split(seeds, rungs) if len(c)]


def servo_trial(params: dict[str, Any], context: Context) -> None:
    """One servo configuration (the plane's or the volume's search space, by
    ``context.target``) on the tuning seeds of its id, scored after each chunk of episodes."""
    import gymnasium as gym

    import ctr_oct_env  # noqa: F401  (registers the ids in this worker)
    from ctr_oct_env import evaluation
    from ctr_oct_env.baselines.visual_servo import VisualServoPolicy

    env = gym.make(context.env_id, task=context.task)
    task = env.unwrapped.config.task
    policy = VisualServoPolicy.from_env(
        env, tolerance_um=task.tolerance_um, task=task.task,
        **servo_config(params, context.target),
    )  # fmt: skip
    outcomes: list[evaluation.Outcome] = []
    for chunk in _chunks(context.episodes, context.rungs):
        outcomes += evaluation.run_seeds(env, policy, chunk, name=context.target)
        _report(score(outcomes, env.spec.max_episode_steps))


def frozen_normalizer(model: Any) -> Any:
    """A detached copy of a model's VecNormalize statistics, not updated (None without one)."""
    vn = model.get_vec_normalize_env()
    if vn is None:
        return None
    copy = pickle.loads(pickle.dumps(vn))  # VecNormalize pickles without its envs
    copy.training = False
    return copy


def agent_trial(params: dict[str, Any], context: Context) -> None:
    """One training run with sampled hyperparameters, scored after each ``timesteps/rungs``."""
    import gymnasium as gym
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    import ctr_oct_env  # noqa: F401
    from ctr_oct_env import evaluation
    from ctr_oct_env.agents.loading import AgentPolicy
    from ctr_oct_env.agents.train import train

    cfg = load_config(context.target, context.env_id, n_timesteps=context.timesteps)
    cfg.hyperparameters = agent_hyperparameters(cfg, params)
    if context.task is not None:
        cfg.env_kwargs = {**cfg.env_kwargs, "task": context.task}
    cfg.eval_freq = cfg.checkpoint_freq = cfg.n_timesteps  # the trial's own scoring replaces them
    env = gym.make(cfg.env_id, **cfg.env_kwargs)
    seeds = list(range(TUNING_SEED, TUNING_SEED + context.episodes))
    every = max(cfg.n_timesteps // context.rungs, 1)

    class Report(BaseCallback):
        """Score the current policy on the tuning seeds every ``every`` steps."""

        def __init__(self) -> None:
            super().__init__()
            self.next = every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += every
                policy = AgentPolicy(self.model, frozen_normalizer(self.model))
                outcomes = evaluation.run_seeds(env, policy, seeds, name=context.target)
                _report(score(outcomes, env.spec.max_episode_steps))
            return True

    trial = tune.get_context().get_trial_id() or "trial"
    train(cfg, Path(context.out) / "trials" / trial, progress_bar=False, callbacks=[Report()])


@dataclass
class SweepResult:
    best_params: dict[str, Any]
    best_metrics: dict[str, float]
    best_yaml: Path
    trials: list[dict[str, Any]]
    wall_clock_s: float


def _check(target: str, env_id: str, trials: int, episodes: int, rungs: int,
           task: str | None = None) -> None:  # fmt: skip

    if target not in TARGETS:
        raise ValueError(f"unknown sweep target {target!r}; choose from {list(TARGETS)}")
    if target == SERVO3D:
        if env_id != SERVO3D_ENV:
            raise ValueError(f"the 3-D servo reads {SERVO3D_ENV} observations, not {env_id}")
        if task is not None:
            raise ValueError("--task: the 3-D task has no axis option (the servo3d target)")
    elif env_id not in PLANE_IDS:
        raise ValueError(f"unknown env {env_id!r}; choose from {list(PLANE_IDS)}")
    if target == SERVO and family(env_id) != "CTROCT-Coords":
        raise ValueError(f"the servo reads CTROCT-Coords observations, not {env_id}")
    if trials < 1:
        raise ValueError(f"--trials must be at least 1, got {trials}")
    if rungs < 1 or episodes < rungs:
        raise ValueError(f"need --episodes ≥ --rungs ≥ 1, got {episodes} episodes, {rungs} rungs")


def sweep(
    target: str,
    env_id: str | None = None,
    trials: int = 32,
    episodes: int = 100,
    rungs: int = 4,
    timesteps: int | None = None,
    task: str | None = None,
    out: str | Path | None = None,
    address: str | None = None,
    cpus: int | None = None,
    seed: int = 0,
    command: str = "ctr-oct sweep",
) -> SweepResult:
    """Run the sweep on Ray Tune; write ``best.yaml``, ``trials.csv`` and ``sweep.json``.

    ``env_id`` None: the target's own (``CTROCT3D-Coords-v1`` for ``servo3d``, else
    ``CTROCT-Coords-v1``)."""
    env_id = env_id or (SERVO3D_ENV if target == SERVO3D else "CTROCT-Coords-v1")
    _check(target, env_id, trials, episodes, rungs, task)
    servo = target in SERVO_SPACES
    base = None if servo else load_config(target, env_id, n_timesteps=timesteps)
    out_dir = Path(out or f"runs/sweep_{target}").resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    from ctr_oct_env.agents.distributed import start_ray

    ray, started = start_ray(address, cpus)
    try:
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch

        context = Context(
            target, env_id, task, episodes, rungs, base.n_timesteps if base else 0, str(out_dir)
        )
        if target == SERVO:
            space, starts, trainable, per_trial = SERVO_SPACE, SERVO_STARTS, servo_trial, 1
        elif target == SERVO3D:
            space, starts, trainable, per_trial = SERVO3D_SPACE, SERVO3D_STARTS, servo_trial, 1
        else:
            space, starts, trainable = AGENT_SPACES[target], None, agent_trial
            per_trial = base.n_envs if base.vec_env == "subproc" else 1
        searcher = OptunaSearch(points_to_evaluate=starts, seed=seed)
        scheduler = ASHAScheduler(max_t=rungs, grace_period=1, reduction_factor=2)
        cluster_cpus = int(ray.cluster_resources().get("CPU", 1))
        t0 = time.perf_counter()
        tuner = tune.Tuner(
            tune.with_resources(
                tune.with_parameters(trainable, context=context), {"cpu": per_trial}
            ),
            param_space=_tune_space(space),
            tune_config=tune.TuneConfig(
                metric=METRIC,
                mode="max",
                search_alg=searcher,
                scheduler=scheduler,
                num_samples=trials,
                max_concurrent_trials=max(cluster_cpus // per_trial, 1),
            ),
            run_config=tune.RunConfig(
                name="tune", storage_path=str(out_dir), verbose=0, log_to_file=True
            ),
        )
        grid = tuner.fit()
        wall = time.perf_counter() - t0
    finally:
        if started:
            ray.shutdown()
    rows = _rows(grid, space)
    errors = [r for r in rows if r.get("error")]
    done = [r for r in rows if not r.get("error") and np.isfinite(r.get(METRIC, math.nan))]
    if not done:
        raise RuntimeError(f"every trial failed: {errors[0]['error'] if errors else 'no result'}")
    best = max(done, key=lambda r: (r[METRIC], r["episodes"]))
    params = {k: best[k] for k in space}
    path = out_dir / "best.yaml"
    path.write_text(_best_yaml(target, base, params, best, command, len(rows)))
    _write_trials(out_dir, rows, space, wall, context, command)
    metrics = {k: best[k] for k in (METRIC, "success_rate", "iterations_mean", "episodes")}
    return SweepResult(params, metrics, path, rows, round(wall, 1))


def _rows(grid: Any, space: Mapping[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for result in grid:
        row = {k: result.config.get(k) for k in space}
        metrics = result.metrics or {}
        for key in (METRIC, "success_rate", "iterations_mean", "final_error_median_um"):
            row[key] = float(metrics.get(key, math.nan))
        row["episodes"] = float(metrics.get("episodes", 0.0))
        row["rungs"] = int(metrics.get("training_iteration", 0))
        row["error"] = str(result.error).splitlines()[0] if result.error else None
        rows.append(row)
    return rows


def _best_yaml(
    target: str,
    base: TrainConfig | None,
    params: dict[str, Any],
    best: dict[str, Any],
    command: str,
    n_trials: int,
) -> str:
    head = (
        f"# Best of {n_trials} trials of `{command}` (Ray Tune, Optuna TPE, ASHA) on tuning seeds\n"
        f"# {TUNING_SEED}+ (never the held-out seeds). Objective {best[METRIC]:.4f} = success "
        f"{best['success_rate']:.3f} − {ITERATION_WEIGHT} × {best['iterations_mean']:.1f} "
        f"iterations, over {best['episodes']:.0f} episodes.\n"
    )
    if base is None:
        return head + yaml.safe_dump(servo_config(params, target), sort_keys=False)
    base.hyperparameters = agent_hyperparameters(base, params)
    return head + base.to_zoo_yaml()


def _write_trials(
    out: Path,
    rows: list[dict[str, Any]],
    space: Mapping[str, Any],
    wall: float,
    context: Context,
    command: str,
) -> None:
    keys = list(rows[0]) if rows else list(space)
    with (out / "trials.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    info = {
        "command": command,
        "context": context.__dict__,
        "objective": f"success_rate - {ITERATION_WEIGHT} * iterations_mean",
        "tuning_seeds": f"{TUNING_SEED}-{TUNING_SEED + context.episodes - 1}",
        "wall_clock_s": round(wall, 1),
        "trials": rows,
    }
    (out / "sweep.json").write_text(json.dumps(info, indent=2, default=str))
