"""Training configurations: rl-baselines3-zoo format YAML, read without importing torch.

A file under ``configs/agents/`` (installed as package data of ``ctr_oct_env.presets``) holds
one block per env id in rl-zoo3's format, which ``ctr-oct train`` and ``python -m rl_zoo3.train
-conf FILE`` both read: ``n_envs``, ``n_timesteps``, ``policy`` (an SB3 name or ``module.Class``),
``normalize`` (a bool, a mapping or zoo's string of a dict), ``env_kwargs``, ``env_wrapper``
(``module.Class``), then the algorithm's constructor arguments (``policy_kwargs`` as a mapping or
zoo's ``"dict(...)"`` string, ``replay_buffer_class: HerReplayBuffer``, ``lin_<x>`` schedules,
``noise_type``/``noise_std``). A second top-level key, ``ctr_oct``, which rl-zoo3 ignores, holds
only what has no rl-zoo3 key: the seed, the evaluation and checkpoint cadence, the vector-env
type and the pixel agent's encoder pretraining (rl-zoo3 takes the first three as ``--seed``,
``--eval-freq``, ``--eval-episodes``, ``--vec-env`` and has no pretraining)::

    CTROCT-Coords-v1:
      n_envs: 2
      n_timesteps: !!float 2e5
      policy: MlpPolicy
      normalize: "{'norm_obs': True, 'norm_reward': False}"
      env_kwargs: {task: xy}
      learning_rate: !!float 3e-4
      policy_kwargs: {net_arch: [64, 64]}
    ctr_oct:
      seed: 0
"""

from __future__ import annotations

import ast
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ctr_oct_env.agents.wrappers import wrapper_path
from ctr_oct_env.config import ConfigError, preset_text
from ctr_oct_env.registration import family
from ctr_oct_env.seeds import EVAL_CALLBACK_SEED_OFFSET as EVAL_CALLBACK_SEED_OFFSET
from ctr_oct_env.seeds import HELD_OUT_SEED as HELD_OUT_SEED
from ctr_oct_env.seeds import TUNING_SEED as TUNING_SEED

ALGOS: tuple[str, ...] = ("ppo", "sac", "td3", "sac-her")
VEC_ENVS: tuple[str, ...] = ("native", "subproc", "dummy")
SHORT_NAMES = {"CTROCT-Coords": "coords", "CTROCT-Image": "image", "CTROCT-Goal": "goal",
               "CTROCT3D-Coords": "coords3d", "CTROCT3D-Image": "image3d"}  # by family
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "env_wrapper")
RUN_KEYS = (  # the ctr_oct block; env_kwargs and wrapper are read there too (older configs)
    "seed",
    "env_kwargs",
    "wrapper",
    "pretrain",
    "distill",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "vec_env",
    "residual",
    "finish",
)

# Seed ranges: ctr_oct_env.seeds (training seed < EVAL_CALLBACK_SEED_OFFSET, checkpoint
# selection, tuning, held-out test), re-exported here for the agents' modules.


@dataclass
class TrainConfig:
    """One training run, fully resolved (what ``config.yaml`` of a run folder holds)."""

    algo: str
    env_id: str
    n_envs: int = 2
    n_timesteps: int = 100_000
    policy: str = "MlpPolicy"
    normalize: dict[str, Any] | None = None  # VecNormalize kwargs; None: no normalization
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    wrapper: str | None = None  # env_wrapper, module.Class (e.g. agents.wrappers.TrueSuccessBonus)
    pretrain: dict[str, Any] | None = None  # pixel encoder pretraining (agents.pretrain)
    distill: dict[str, Any] | None = None  # DAgger from a teacher before RL (agents.distill)
    eval_freq: int = 5_000  # in total env steps (divided by n_envs for the callback)
    eval_episodes: int = 20
    checkpoint_freq: int = 25_000  # in total env steps
    vec_env: str = "native"  # "native" (batched), "subproc" or "dummy"
    residual: dict[str, Any] | None = None  # the agent as the servo's residual (agents.residual)
    finish: dict[str, Any] | None = None  # evaluated with the Jacobian finisher (agents.finish)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_zoo_yaml(self) -> str:
        """The run as an rl-zoo3 style YAML (the ``ctr_oct`` block holds the run settings)."""
        block: dict[str, Any] = {
            "n_envs": self.n_envs,
            "n_timesteps": self.n_timesteps,
            "policy": self.policy,
            "normalize": repr(self.normalize) if self.normalize is not None else False,
            "env_kwargs": dict(self.env_kwargs),
            **self.hyperparameters,
        }
        if self.wrapper is not None:
            block["env_wrapper"] = wrapper_path(self.wrapper)
        run = {k: getattr(self, k) for k in RUN_KEYS if k not in ("env_kwargs", "wrapper")}
        return yaml.safe_dump({self.env_id: block, "ctr_oct": {"algo": self.algo, **run}})


def default_config_name(algo: str, env_id: str) -> str:
    """The shipped config of ``algo`` on ``env_id``: ``agents/<algo>_<env>.yaml`` (a preset)."""
    return f"agents/{algo.replace('-', '_')}_{short_name(env_id)}.yaml"


def short_name(env_id: str) -> str:
    """The run folders' and configs' name of ``env_id``'s family (``coords``, ``image3d``, ...)."""
    return SHORT_NAMES.get(family(env_id), env_id)


def _read(path: str | Path | None, algo: str, env_id: str) -> tuple[str, str]:
    """(YAML text, where it came from): ``path``, or the shipped preset when ``path`` is None."""
    if path is None:
        name = default_config_name(algo, env_id)
        try:
            return preset_text(name), f"preset {name}"
        except ConfigError:
            raise FileNotFoundError(
                f"no shipped config {name} for {algo} on {env_id} (pass --config PATH)"
            ) from None
    file = Path(path)
    if file.is_file():
        return file.read_text(), str(file)
    try:  # a shipped preset by its name under configs/ (what a shipped benchmark spec names)
        return preset_text(str(path)), f"preset {path}"
    except ConfigError:
        raise FileNotFoundError(f"config file {file} not found (pass --config PATH, or a shipped "
                                "preset such as agents/ppo_coords.yaml)") from None


ZOO_NAMES = {"nn.ReLU": "relu", "nn.Tanh": "tanh", "nn.ELU": "elu"}  # classes zoo strings name


def zoo_literal(text: str, key: str) -> Any:
    """A value rl-zoo3 would ``eval``, read without eval: literals, ``{...}``, ``[...]``,
    ``dict(k=v, ...)`` and the activation classes ``nn.ReLU``, ``nn.Tanh``, ``nn.ELU`` (returned
    as their names, which :func:`ctr_oct_env.agents.algos.policy_kwargs` resolves)."""

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Call) and ast.unparse(node.func) == "dict":
            if node.args:
                raise ValueError("dict() with positional arguments")
            return {kw.arg: value(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Dict):
            return {value(k): value(v) for k, v in zip(node.keys, node.values, strict=True)}
        if isinstance(node, (ast.List, ast.Tuple)):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Attribute) and ast.unparse(node) in ZOO_NAMES:
            return ZOO_NAMES[ast.unparse(node)]
        return ast.literal_eval(node)

    try:
        return value(ast.parse(text, mode="eval").body)
    except (ValueError, SyntaxError, TypeError) as err:
        raise ValueError(f"{key}: cannot read {text!r} ({err})") from None


def _parse_normalize(value: Any) -> dict[str, Any] | None:
    """rl-zoo3 accepts a bool or a string of a dict; we also accept a YAML mapping."""
    if isinstance(value, str):
        value = zoo_literal(value, "normalize")
    if value is True:
        return {}
    if not value:
        return None
    if not isinstance(value, dict):
        raise ValueError(f"normalize must be a bool or a mapping, got {value!r}")
    return dict(value)


def _hybrid_blocks(cfg: TrainConfig, env_id: str, file: Any) -> None:
    """Validate the ``residual`` and ``finish`` blocks (each a Coords agent's, not both)."""
    from ctr_oct_env.agents.finish import finish_settings
    from ctr_oct_env.agents.residual import residual_settings

    blocks = {"residual": (residual_settings, "a residual agent acts on the servo of "
                                              "CTROCT-Coords"),
              "finish": (finish_settings, "the finisher acts on a CTROCT-Coords agent's own "
                                          "moves")}  # fmt: skip
    given = [k for k in blocks if getattr(cfg, k) is not None]
    if len(given) > 1:
        raise ValueError(f"{file}: residual and finish are two kinds of agent: give one")
    for key in given:
        settings, what = blocks[key]
        if family(env_id) != "CTROCT-Coords":
            raise ValueError(f"{file}: {what}, not {env_id}")
        try:
            setattr(cfg, key, settings(getattr(cfg, key)))
        except ValueError as err:
            raise ValueError(f"{file}: {err}") from None


def load_config(
    algo: str, env_id: str, path: str | Path | None = None, **overrides: Any
) -> TrainConfig:
    """Read the YAML for ``algo`` on ``env_id`` and apply ``overrides`` (None values ignored)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {list(ALGOS)}")
    text, file = _read(path, algo, env_id)
    data = yaml.safe_load(text) or {}
    # the block of env_id, or of another version of its family (the envs of a family observe and
    # act alike, so one block's hyperparameters train any version)
    key = env_id if env_id in data else next(
        (k for k in data if k != "ctr_oct" and family(k) == family(env_id)), None)
    if key is None:
        known = [k for k in data if k != "ctr_oct"]
        raise ValueError(f"{file} has no block for env {env_id!r} (it has {known})")
    block = dict(data[key])
    run = dict(data.get("ctr_oct") or {})
    file_algo = run.pop("algo", algo)
    if file_algo != algo:
        raise ValueError(f"{file} is a {file_algo!r} config, not {algo!r}")
    unknown = set(run) - set(RUN_KEYS)
    if unknown:
        raise ValueError(f"{file}: unknown ctr_oct keys {sorted(unknown)}; known: {RUN_KEYS}")
    for key in ("env_kwargs", "wrapper"):
        zoo_key = "env_wrapper" if key == "wrapper" else key
        if key in run and zoo_key in block:
            raise ValueError(f"{file}: {key} is set twice (env block {zoo_key} and ctr_oct {key})")
    if "env_wrapper" in block:
        run["wrapper"] = block.pop("env_wrapper")
    if "env_kwargs" in block:
        run["env_kwargs"] = dict(block.pop("env_kwargs") or {})
    if isinstance(block.get("policy_kwargs"), str):
        block["policy_kwargs"] = zoo_literal(block["policy_kwargs"], "policy_kwargs")
    cfg = TrainConfig(
        algo=algo,
        env_id=env_id,
        n_envs=int(block.pop("n_envs", 2)),
        n_timesteps=int(float(block.pop("n_timesteps", 100_000))),
        policy=str(block.pop("policy", "MlpPolicy")),
        normalize=_parse_normalize(block.pop("normalize", False)),
        hyperparameters=block,
        **run,
    )
    for key, value in overrides.items():
        if value is not None:
            setattr(cfg, key, int(value) if key in ("seed", "n_timesteps", "n_envs") else value)
    try:
        cfg.wrapper = wrapper_path(cfg.wrapper)
    except ValueError as err:
        raise ValueError(f"{file}: {err}") from None
    _hybrid_blocks(cfg, env_id, file)
    if cfg.vec_env not in VEC_ENVS:
        raise ValueError(f"{file}: vec_env must be one of {VEC_ENVS}, not {cfg.vec_env!r}")
    if not 0 <= cfg.seed < EVAL_CALLBACK_SEED_OFFSET:
        raise ValueError(f"seed must be in [0, {EVAL_CALLBACK_SEED_OFFSET}), got {cfg.seed}")
    return cfg
