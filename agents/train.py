"""``ctr-oct train``: stable-baselines3 training of PPO, SAC, TD3 and SAC+HER on the CTROCT envs.

A run writes one folder (``--out``)::

    model.zip            final model            vecnormalize.pkl       its VecNormalize statistics
    best_model.zip       best on the eval env   best_vecnormalize.pkl  the statistics saved with it
    config.yaml          the exact config (rl-zoo3 format)
    meta.json            algo, env, seed, timesteps, wall-clock, package versions, command line
    evaluations.npz      EvalCallback log       eval_log.csv           the same as CSV
    learning_curve.png   eval return and success rate vs timesteps, training returns
    checkpoints/         CheckpointCallback zips (+ statistics, + replay buffer off-policy)
    monitor/             training episode logs  tb/ TensorBoard logs if tensorboard is installed,
                                                else sb3_log/progress.csv (SB3's own logger)

Workers are spawned with SubprocVecEnv from the id ``"ctr_oct_env:<id>"``, so each one imports
and registers the envs itself.
"""

from __future__ import annotations

import csv
import json
import platform
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from importlib import util
from pathlib import Path
from typing import Any

import numpy as np

import ctr_oct_env
from ctr_oct_env.agents.algos import (
    ALGO_CLASSES,
    OFF_POLICY,
    checkpoint_sibling,
    policy_class,
    policy_kwargs,
    replay_buffer_class,
)
from ctr_oct_env.agents.config import EVAL_CALLBACK_SEED_OFFSET, TrainConfig


def versions() -> dict[str, str]:
    """Versions of the packages a run depends on."""
    import gymnasium
    import stable_baselines3
    import torch

    return {
        "ctr_oct_env": ctr_oct_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def _linear(start: float) -> Callable[[float], float]:
    return lambda progress_remaining: progress_remaining * start


def algo_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """The constructor arguments of the algorithm from the config's hyperparameters."""
    kw = dict(cfg.hyperparameters)
    for key in ("learning_rate", "clip_range"):
        value = kw.get(key)
        if isinstance(value, str) and value.startswith("lin_"):
            kw[key] = _linear(float(value[4:]))
    pk = policy_kwargs(kw.pop("policy_kwargs", None))
    if pk:
        kw["policy_kwargs"] = pk
    noise_type, noise_std = kw.pop("noise_type", None), kw.pop("noise_std", None)
    if noise_type is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        if noise_type != "normal":
            raise ValueError(f"noise_type {noise_type!r} not supported (use 'normal')")
        kw["action_noise"] = NormalActionNoise(np.zeros(2), float(noise_std) * np.ones(2))
    if "replay_buffer_class" in kw:
        if cfg.algo not in OFF_POLICY:
            raise ValueError(f"replay_buffer_class: {cfg.algo} has no replay buffer")
        kw["replay_buffer_class"] = replay_buffer_class(kw["replay_buffer_class"])
    if cfg.algo == "sac-her":
        from stable_baselines3 import HerReplayBuffer

        given = kw.setdefault("replay_buffer_class", HerReplayBuffer)
        if given is not HerReplayBuffer:
            raise ValueError(f"--algo sac-her trains with HerReplayBuffer, not {given}")
        rb = dict(kw.get("replay_buffer_kwargs") or {})
        rb["copy_info_dict"] = True  # the Goal env's failure penalty reads info["failure"]
        kw["replay_buffer_kwargs"] = rb
    return kw


def make_vec(cfg: TrainConfig, n_envs: int, seed: int, monitor_dir: str | None, kind: str,
             training: bool = True):  # fmt: skip
    """``n_envs`` monitored envs seeded ``seed, seed + 1, ...`` as an SB3 ``VecEnv``, the agent
    acting as the servo's residual if the config says so (:mod:`ctr_oct_env.agents.residual`).
    See :func:`_make_vec`."""
    venv = _make_vec(cfg, n_envs, seed, monitor_dir, kind, training)
    if cfg.residual is None:
        return venv
    import gymnasium as gym

    from ctr_oct_env.agents.residual import residual_vec_env

    return residual_vec_env(venv, gym.make(cfg.env_id, **cfg.env_kwargs), cfg.residual)


def _make_vec(cfg: TrainConfig, n_envs: int, seed: int, monitor_dir: str | None, kind: str,
              training: bool = True):  # fmt: skip
    """``n_envs`` monitored envs seeded ``seed, seed + 1, ...`` as an SB3 ``VecEnv``.

    ``training=False`` leaves out a reward wrapper that uses the simulator's truth
    (``USES_TRUTH``): the env the EvalCallback selects the best model on rewards what a bench
    could (docs/agents.md, "Ground truth in training"); in the native chain an identity wrapper
    keeps its level.

    ``kind``: "native" (the id's batched vector env through :class:`NativeVecEnv`), "subproc"
    (one process per env) or "dummy" (in process, one after the other); all three give the same
    transitions for the same seeds. "single" is "dummy" behind the SB3 wrappers of "native"
    (VecMonitor, the wrapper's vector form), so that VecNormalize statistics sync from a native
    training env to it: the EvalCallback's env of one, faster than a native vector env of one.
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from ctr_oct_env.agents.wrappers import (
        USES_TRUTH,
        VECTOR_FORMS,
        vec_plain,
        wrapper_class,
        wrapper_path,
    )

    plain = not training and wrapper_path(cfg.wrapper) in USES_TRUTH

    if kind in ("native", "single"):
        import gymnasium as gym

        from ctr_oct_env.agents.vec_env import NativeVecEnv

        if kind == "native":
            mode = "vector_entry_point"
            native = gym.make_vec(cfg.env_id, n_envs, vectorization_mode=mode, **cfg.env_kwargs)
            venv = NativeVecEnv(native)
        else:
            venv = DummyVecEnv([lambda: gym.make(cfg.env_id, **cfg.env_kwargs)] * n_envs)
        venv.seed(seed)
        filename = None
        if monitor_dir is not None:
            Path(monitor_dir).mkdir(parents=True, exist_ok=True)
            filename = str(Path(monitor_dir) / "native")
        venv = VecMonitor(venv, filename, info_keywords=("is_success",))
        if cfg.wrapper is None:
            return venv
        if plain:
            return vec_plain(venv)
        vector_form = VECTOR_FORMS.get(wrapper_path(cfg.wrapper))
        if vector_form is None:
            raise ValueError(
                f"env_wrapper {cfg.wrapper!r} has no vector form for the native vector env; "
                "use --vec-env dummy or subproc"
            )
        return vector_form(venv)
    vec_cls = SubprocVecEnv if kind == "subproc" and n_envs > 1 else DummyVecEnv
    return make_vec_env(
        f"ctr_oct_env:{cfg.env_id}",
        n_envs=n_envs,
        seed=seed,
        env_kwargs=cfg.env_kwargs,
        monitor_dir=monitor_dir,
        vec_env_cls=vec_cls,
        wrapper_class=None if plain else wrapper_class(cfg.wrapper),
        monitor_kwargs={"info_keywords": ("is_success",)},
    )


def selection_env(cfg: TrainConfig) -> Any:
    """The EvalCallback's env, on which the best model is selected: one plain env (no
    truth-using reward wrapper) seeded ``EVAL_CALLBACK_SEED_OFFSET + seed``, in process and in a
    chain of the training env's depth so that its VecNormalize statistics sync (a native vector
    env of one steps slower and gives the same episodes)."""
    kind = "single" if cfg.vec_env == "native" else "dummy"
    env = make_vec(cfg, 1, EVAL_CALLBACK_SEED_OFFSET + cfg.seed, None, kind, training=False)
    return _vecnormalize(cfg, env, training=False, stats=None)


def eval_every(cfg: TrainConfig, rollout: int | None = None) -> int:
    """Callback calls between two evaluations of the EvalCallback.

    ``eval_freq`` counts env steps of the whole vector env, so an evaluation comes every
    ``eval_freq // n_envs`` calls (at least one). For an on-policy algorithm (``rollout``: its
    ``n_steps``, the calls of one rollout) the interval is at least one rollout: the policy
    changes only at an update, and two evaluations between the same two updates would evaluate
    the same policy. A run that ends before its first evaluation evaluates once at its end
    (``SeededEval``), so no run goes without one.
    """
    calls = max(cfg.eval_freq // max(cfg.n_envs, 1), 1)
    return max(calls, rollout) if rollout is not None else calls


def planned_steps(remaining: int, n_envs: int, rollout: int | None) -> int:
    """The env steps ``learn(remaining)`` takes: whole rollouts of ``rollout x n_envs`` steps
    (on-policy), else whole steps of the vector env."""
    chunk = n_envs * (rollout or 1)
    return -(-remaining // chunk) * chunk


def _progress_callback(total: int) -> Any:
    """A tqdm progress bar of the run's env steps on stderr, shown when stderr is a terminal
    (SB3's own bar needs ``rich``); the evaluations show in its postfix."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.bar: Any = None

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, unit="step", file=sys.stderr, disable=None,
                            dynamic_ncols=True, desc="training")  # fmt: skip

        def _on_step(self) -> bool:
            step = self.training_env.num_envs
            if self.bar.n + step > self.bar.total:  # an off-policy train_freq chunk went past
                self.bar.total = self.bar.n + step
            self.bar.update(step)
            return True

        def note(self, text: str) -> None:
            if self.bar is not None:
                self.bar.set_postfix_str(text)

        def _on_training_end(self) -> None:
            self.bar.close()

    return Progress()


def _callbacks(
    cfg: TrainConfig,
    out: Path,
    eval_env: Any,
    t_start: float,
    eval_wall_s: list,
    rollout: int | None = None,
    progress: Any = None,
) -> list[Any]:
    """The EvalCallback (every :func:`eval_every` calls, and at the end of a run that had no
    evaluation), the CheckpointCallback and, when given, the progress bar ``progress``."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

    class SaveStats(BaseCallback):
        """On a new best model, save the VecNormalize statistics that go with it."""

        def _on_step(self) -> bool:
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.save(str(out / "best_vecnormalize.pkl"))
            return True

    class SeededEval(EvalCallback):
        """EvalCallback whose every evaluation replays the same seeded episodes; it also notes
        when (wall-clock s since the run started) each evaluation ended, and evaluates the final
        model of a run that ended before its first evaluation."""

        def _on_step(self) -> bool:
            if self.n_calls % self.eval_freq == 0:
                return self.evaluate()
            return True

        def evaluate(self) -> bool:
            self.eval_env.seed(EVAL_CALLBACK_SEED_OFFSET + cfg.seed)
            if progress is not None:
                progress.note(f"evaluating {self.n_eval_episodes} episodes")
            every, self.eval_freq = self.eval_freq, 1  # EvalCallback evaluates when it divides
            try:
                going_on = super()._on_step()
            finally:
                self.eval_freq = every
            eval_wall_s.append(round(time.perf_counter() - t_start, 1))
            if progress is not None:
                done = self._is_success_buffer  # this evaluation's, if the env reports it
                rate = f", success {np.mean(done):.0%}" if done else ""
                progress.note(f"eval at {self.num_timesteps}: return {self.last_mean_reward:.3g}"
                              f"{rate}")  # fmt: skip
            return going_on

        def _on_training_end(self) -> None:
            if not eval_wall_s:
                self.num_timesteps = self.model.num_timesteps
                self.evaluate()

    per_env = max(cfg.n_envs, 1)
    evaluate = SeededEval(
        eval_env,
        callback_on_new_best=SaveStats(),
        n_eval_episodes=cfg.eval_episodes,
        eval_freq=eval_every(cfg, rollout),
        log_path=str(out),
        best_model_save_path=str(out),
        deterministic=True,
        verbose=0,
    )
    checkpoint = CheckpointCallback(
        save_freq=max(cfg.checkpoint_freq // per_env, 1),
        save_path=str(out / "checkpoints"),
        name_prefix=cfg.algo.replace("-", "_"),
        save_replay_buffer=cfg.algo in OFF_POLICY,
        save_vecnormalize=cfg.normalize is not None,
    )
    return [evaluate, checkpoint] + ([progress] if progress is not None else [])


def _vecnormalize(cfg: TrainConfig, venv: Any, training: bool, stats: Path | None) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    if cfg.normalize is None:
        return venv
    if stats is not None and stats.is_file():
        vn = VecNormalize.load(str(stats), venv)
    else:
        gamma = cfg.hyperparameters.get("gamma", 0.99)
        vn = VecNormalize(venv, gamma=gamma, **cfg.normalize)
    vn.training = training
    if not training:
        vn.norm_reward = False
    return vn


def train(
    cfg: TrainConfig,
    out: str | Path,
    resume: str | Path | None = None,
    progress_bar: bool = True,
    command: str | None = None,
    callbacks: Sequence[Any] = (),
) -> Path:
    """Train ``cfg`` into the folder ``out``; returns the folder.

    ``progress_bar``: a tqdm bar on stderr, shown when stderr is a terminal. ``callbacks`` (SB3
    callbacks) run after the run's own evaluation, checkpoint and progress callbacks: ``ctr-oct
    sweep`` reports its trials' intermediate results through one. A PPO run asked for fewer
    timesteps than one rollout says on stderr that it trains one whole rollout.
    """
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.utils import set_random_seed

    t_start = time.perf_counter()
    eval_wall_s: list[float] = []  # when each evaluation of the EvalCallback ended
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # the eval env is a DummyVecEnv next to SubprocVecEnv workers on purpose
    warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
    torch.set_num_threads(1)  # deterministic CPU kernels; the envs use the other cores
    set_random_seed(cfg.seed)
    algo_cls = getattr(sb3, ALGO_CLASSES[cfg.algo])
    kwargs = algo_kwargs(cfg)
    pretrain_log: dict[str, float] | None = None
    distill_log: dict[str, Any] | None = None
    resume_path = Path(resume) if resume is not None else None
    if resume_path is not None and not resume_path.is_file():
        raise FileNotFoundError(f"--resume: checkpoint {resume_path} not found")

    venv = make_vec(cfg, cfg.n_envs, cfg.seed, str(out / "monitor"), cfg.vec_env)
    stats = checkpoint_sibling(resume_path, "vecnormalize") if resume_path else None
    venv = _vecnormalize(cfg, venv, training=True, stats=stats)
    eval_env = selection_env(cfg)
    tb = str(out / "tb") if util.find_spec("tensorboard") is not None else None
    try:
        if resume_path is not None:
            model = algo_cls.load(str(resume_path), env=venv, tensorboard_log=tb, device="cpu")
            buffer = checkpoint_sibling(resume_path, "replay_buffer")
            if cfg.algo in OFF_POLICY and buffer is not None:
                model.load_replay_buffer(str(buffer))
        else:
            model = algo_cls(
                policy_class(cfg.policy),
                venv,
                seed=cfg.seed,
                tensorboard_log=tb,
                device="cpu",
                **kwargs,
            )
            if cfg.pretrain:
                pretrain_log = _pretrain(model, venv, cfg)
        if tb is None:  # SB3 would log to a new SB3-<date> folder in the system's temp dir
            from stable_baselines3.common.logger import configure

            model.set_logger(configure(str(out / "sb3_log"), ["csv"]))
        if cfg.distill:  # a resumed model is distilled further (new rounds, new data)
            distill_log = _distill(model, cfg)
        remaining = max(cfg.n_timesteps - model.num_timesteps, 0)
        rollout = int(model.n_steps) if cfg.algo not in OFF_POLICY else None
        steps = planned_steps(remaining, venv.num_envs, rollout)
        if rollout is not None and 0 < remaining < rollout * venv.num_envs:
            print(f"note: {remaining} timesteps is less than one {ALGO_CLASSES[cfg.algo]} rollout"
                  f" (n_steps {rollout} x {venv.num_envs} envs): the run will train {steps} "
                  "steps, one rollout", file=sys.stderr)  # fmt: skip
        progress = _progress_callback(steps) if progress_bar else None
        run_callbacks = _callbacks(cfg, out, eval_env, t_start, eval_wall_s, rollout, progress)
        t0 = time.perf_counter()
        model.learn(
            remaining,
            callback=[*run_callbacks, *callbacks],
            progress_bar=False,  # SB3's bar needs rich: the run's own tqdm bar is in run_callbacks
            reset_num_timesteps=resume_path is None,
            tb_log_name=cfg.algo,
        )
        learn_s = time.perf_counter() - t0
        model.save(str(out / "model.zip"))
        if cfg.normalize is not None:
            model.get_vec_normalize_env().save(str(out / "vecnormalize.pkl"))
    finally:
        venv.close()
        eval_env.close()
    (out / "config.yaml").write_text(cfg.to_zoo_yaml())
    meta = {
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "env_kwargs": cfg.env_kwargs,
        "seed": cfg.seed,
        "timesteps": int(model.num_timesteps),
        "wall_clock_s": round(time.perf_counter() - t_start, 1),  # all of it, pretraining too
        "learn_s": round(learn_s, 1),
        "evaluations": _evaluations(out, eval_wall_s),
        "resumed_from": str(resume_path) if resume_path else None,
        "pretrain": pretrain_log,
        "distill": distill_log,
        "versions": versions(),
        "torch_threads": 1,
        "n_envs": cfg.n_envs,
        "vec_env": cfg.vec_env,
        "command": command or " ".join(sys.argv),
        "config": cfg.to_dict(),
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2, default=str))
    _write_eval_log(out)
    learning_curve(out)
    return out


def _pretrain(model: Any, venv: Any, cfg: TrainConfig) -> dict[str, float]:
    """Supervised encoder pretraining (pixel agents), optionally freezing the encoder."""
    from ctr_oct_env.agents.pretrain import pretrain_encoder

    opts = dict(cfg.pretrain or {})
    freeze = bool(opts.pop("freeze", False))
    raw = getattr(venv, "venv", venv)  # below VecNormalize: leave its statistics alone
    log = pretrain_encoder(model, raw, seed=cfg.seed, **opts)
    if freeze:
        for p in model.policy.features_extractor.parameters():
            p.requires_grad_(False)
    return {**log, "freeze": float(freeze)}


def _distill(model: Any, cfg: TrainConfig) -> dict[str, Any]:
    """DAgger from ``cfg.distill["teacher"]`` (a shipped model name or a model path) on one env
    of the run's id and env_kwargs (agents.distill), before any RL step; the teacher is built on
    the run's env config (so that a finisher's ξ is the run's task's)."""
    import gymnasium as gym

    from ctr_oct_env.agents.distill import distill
    from ctr_oct_env.agents.loading import load_policy

    opts = dict(cfg.distill or {})
    teacher_name = str(opts.pop("teacher"))
    env = gym.make(cfg.env_id, **cfg.env_kwargs)
    teacher, _ = load_policy(teacher_name, config=cfg.env_kwargs.get("config"))
    return {"teacher": teacher_name, **distill(model, env, teacher, seed=cfg.seed, **opts)}


def _evaluations(out: Path, wall_s: list[float]) -> list[dict[str, float]]:
    """Each EvalCallback evaluation: timesteps, success rate and when it ended (s)."""
    path = out / "evaluations.npz"
    if not path.is_file():
        return []
    data = np.load(path)
    succ = data["successes"] if "successes" in data and data["successes"].size else None
    return [
        {
            "timesteps": int(t),
            "success_rate": float(np.mean(succ[i])) if succ is not None else float("nan"),
            "wall_clock_s": wall_s[i] if i < len(wall_s) else float("nan"),
        }
        for i, t in enumerate(data["timesteps"])
    ]


def _write_eval_log(out: Path) -> None:
    path = out / "evaluations.npz"
    if not path.is_file():
        return
    data = np.load(path)
    with (out / "eval_log.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "mean_return", "std_return", "mean_length", "success_rate"])
        succ = data["successes"] if "successes" in data and data["successes"].size else None
        for i, t in enumerate(data["timesteps"]):
            rate = float(np.mean(succ[i])) if succ is not None else float("nan")
            w.writerow(
                [
                    int(t),
                    float(np.mean(data["results"][i])),
                    float(np.std(data["results"][i])),
                    float(np.mean(data["ep_lengths"][i])),
                    rate,
                ]
            )


def learning_curve(out: Path) -> None:
    """``learning_curve.png``: eval return and success vs timesteps, training episode returns."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    monitor = sorted((out / "monitor").glob("*.monitor.csv"))
    rows = []
    for file in monitor:
        lines = file.read_text().splitlines()[2:]
        rows += [tuple(float(v) for v in ln.split(",")[:3]) for ln in lines if ln]
    if rows:
        r, length, _ = np.array(sorted(rows, key=lambda x: x[2])).T
        steps = np.cumsum(length)
        k = max(len(r) // 50, 1)
        smooth = np.convolve(r, np.ones(k) / k, mode="valid")
        ax1.plot(steps[k - 1 :], smooth, lw=1, label="training episodes (smoothed)")
    path = out / "evaluations.npz"
    if path.is_file():
        data = np.load(path)
        ax1.plot(data["timesteps"], data["results"].mean(axis=1), "o-", ms=3, label="eval env")
        if "successes" in data and data["successes"].size:
            ax2.plot(data["timesteps"], 100 * data["successes"].mean(axis=1), "o-", ms=3)
    ax1.set_xlabel("timesteps")
    ax1.set_ylabel("episode return")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("timesteps")
    ax2.set_ylabel("eval success rate (%)")
    ax2.set_ylim(-5, 105)
    fig.suptitle(out.name)
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=110)
    plt.close(fig)
