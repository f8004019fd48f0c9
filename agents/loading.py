"""Policies by name for the evaluation harness: the servo variants and trained SB3 models.

A trained model is a folder with ``model.zip``, ``meta.json`` (algo and env id, written by
``ctr-oct train``) and, if it was trained with VecNormalize, ``vecnormalize.pkl``; or a model
zip with those files beside it; or an **rl-zoo3 run folder** (``<log>/<algo>/<env_id>_<n>/``:
the final model ``<env_id>.zip``, and ``<env_id>/`` with ``args.yml``, ``config.yml`` and, when
it was trained with ``normalize``, ``vecnormalize.pkl``), loaded with those statistics. A model
whose config says it was trained with VecNormalize is refused when its statistics are missing,
and so is an rl-zoo3 ``best_model.zip`` of a normalized run (rl-zoo3 keeps only the final
model's statistics): without the right statistics every figure of it would be wrong.

**Loading a model or its statistics unpickles them, which can
run arbitrary code: only load files you trust.** The shipped models live in
``ctr_oct_env/models/``.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

import ctr_oct_env
from ctr_oct_env.agents.algos import ALGO_CLASSES, checkpoint_sibling
from ctr_oct_env.baselines.servos import SERVOS, make_servo, servo_env
from ctr_oct_env.registration import family

MODELS_DIR = Path(ctr_oct_env.__file__).resolve().parent / "models"
# Every shipped model, plane and volume: its name → its folder under models/ (meta.json there
# names the id it observes, see observes_volume).
SHIPPED: dict[str, str] = {"ppo": "ppo_coords", "sac": "sac_coords", "pixel": "sac_image",
                           "tolerance": "ppo_coords_tolerance", "finish": "ppo_coords_finish",
                           "residual": "ppo_coords_residual", "sac3d": "sac_coords3d",
                           "ppo3d": "ppo_coords3d", "pixel3d": "sac_image3d"}  # fmt: skip
ALGO_OF_POLICY_MODULE = {"stable_baselines3.sac": "sac", "stable_baselines3.td3": "td3"}
SERVO_ENV = "CTROCT-Coords-v1"
# what ``ctr-oct evaluate`` compares when no --policies is given (here, so that the command
# line's help can name them without importing the evaluation)
DEFAULT_POLICIES: tuple[str, ...] = ("servo", "servo-broyden", "servo-tuned", "ppo", "sac", "pixel")


def observes_volume(folder: str | Path) -> bool:
    """Whether the model in ``folder`` observes a 3-D (volume) id, from its meta.json (a folder
    without one: False)."""
    from ctr_oct_env.registration import VOLUME_IDS

    meta = Path(folder) / "meta.json"
    return meta.is_file() and json.loads(meta.read_text()).get("env_id") in VOLUME_IDS


class AgentPolicy:
    """An SB3 model with its frozen VecNormalize observation statistics (training off)."""

    def __init__(self, model: Any, obs_normalizer: Any | None) -> None:
        self.model = model
        self.obs_normalizer = obs_normalizer

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self.obs_normalizer is not None:
            observation = self.obs_normalizer.normalize_obs(observation)
        return self.model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )


@dataclass
class PolicySpec:
    """A named policy and the env id whose observations it reads."""

    name: str
    env_id: str
    kind: str  # "servo" or "agent"
    path: Path | None = None
    meta: dict[str, Any] | None = None
    stats: Path | None = None  # its VecNormalize statistics (None: trained without)


def observes_tolerance(spec: PolicySpec) -> bool:
    """Whether the agent ``spec`` was trained on a tolerance-conditioned task (its training
    env's ``task.observe_tolerance``): its observation ends with the episode's ξ, so the env it
    is evaluated on must observe ξ too."""
    env_kwargs = (spec.meta or {}).get("env_kwargs") or {}
    config = env_kwargs.get("config")
    task = config.get("task") if isinstance(config, dict) else None
    return bool(isinstance(task, dict) and task.get("observe_tolerance"))


def observed_config(spec: PolicySpec, config: Any) -> Any:
    """The env config ``config`` (an :class:`~ctr_oct_env.envs.EnvConfig`) as the policy
    ``spec`` must observe it: ``task.observe_tolerance`` on for a tolerance-conditioned agent
    (:func:`observes_tolerance`), unchanged for every other policy."""
    if not observes_tolerance(spec):
        return config
    return config.replace(task=config.task.replace(observe_tolerance=True))


class _ZooLoader(yaml.SafeLoader):
    """Safe YAML loader that also reads the OrderedDicts rl-zoo3 dumps (as plain dicts)."""


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
    lambda loader, node: dict(loader.construct_sequence(node.value[0], deep=True)),
)


def zoo_yaml(path: Path) -> dict[str, Any]:
    """``args.yml`` / ``config.yml`` of an rl-zoo3 run, read without unsafe loading."""
    return yaml.load(path.read_text(), Loader=_ZooLoader) or {}  # a SafeLoader subclass


def _zoo_params(path: Path) -> Path | None:
    """The ``<env_id>/`` folder (args.yml, config.yml) of an rl-zoo3 run folder or model zip."""
    folder = path if path.is_dir() else path.parent
    found = [p.parent for p in folder.glob("*/args.yml") if (p.parent / "config.yml").is_file()]
    return found[0] if len(found) == 1 else None


def _zoo_spec(path: Path, params: Path) -> tuple[Path, dict[str, Any], Path | None]:
    """(model zip, meta, statistics) of an rl-zoo3 run; refuses a run without its statistics."""
    args, config = zoo_yaml(params / "args.yml"), zoo_yaml(params / "config.yml")
    env_id, run = str(args.get("env", params.name)), params.parent
    zip_path = run / f"{params.name}.zip" if path.is_dir() else path
    if not zip_path.is_file():
        raise FileNotFoundError(f"rl-zoo3 run {run} has no final model {zip_path.name}")
    normalized = bool(config.get("normalize"))
    stats = params / "vecnormalize.pkl"
    if normalized and zip_path.name == "best_model.zip":
        raise ValueError(
            f"{zip_path}: rl-zoo3 keeps only the final model's VecNormalize statistics; "
            f"evaluate the run folder {run} (its final model) instead"
        )
    if normalized and not stats.is_file():
        raise ValueError(
            f"rl-zoo3 run {run} was trained with normalize={config['normalize']!r} but has no "
            f"{stats}: refusing to evaluate it without its statistics"
        )
    meta = {"algo": str(args.get("algo")), "env_id": env_id, "source": "rl-zoo3", "zoo": config}
    if meta["algo"] not in ALGO_CLASSES:
        raise ValueError(f"rl-zoo3 run {run}: algorithm {meta['algo']!r} is not supported")
    return zip_path, meta, stats if normalized else None


def _model_files(path: Path) -> tuple[Path, Path]:
    """(model zip, folder of its meta.json / statistics)."""
    if path.is_dir():
        zips = [path / "model.zip", path / "best_model.zip"]
        found = next((z for z in zips if z.is_file()), None)
        if found is None:
            raise FileNotFoundError(f"no model.zip in {path}")
        return found, path
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} not found")
    return path, path.parent


def model_note(name: str, spec: PolicySpec) -> str | None:
    """Which file a policy given as a folder stands for (one line), None for the others: a run
    folder of ``ctr-oct train`` is its final ``model.zip``, not its ``best_model.zip``."""
    if spec.kind != "agent" or spec.path is None or name in SHIPPED or not Path(name).is_dir():
        return None
    note = f"{name}: evaluating {spec.path}"
    best = spec.path.with_name("best_model.zip")
    if spec.path.name == "model.zip" and best.is_file():
        note += f" (the run's final model; pass {best} for the EvalCallback's best)"
    return note


def _zip_info(zip_path: Path) -> tuple[str, str]:
    """(algorithm, env id) of an SB3 zip without meta.json, from its readable ``data`` entry.

    The algorithm comes from the recorded policy class, the env from the observation space's
    type and shape (Dict: the Goal env; channels-first image: the Image env; else Coords).
    """
    try:
        with zipfile.ZipFile(zip_path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as err:
        raise ValueError(f"{zip_path} is not a stable-baselines3 model file ({err})") from err
    module = str(data.get("policy_class", {}).get("__module__", ""))
    algo = next((a for p, a in ALGO_OF_POLICY_MODULE.items() if module.startswith(p)), None)
    if algo is None and "clip_range" in data:  # PPO's policies live in sb3.common.policies
        algo = "ppo"
    if algo is None:
        raise ValueError(f"{zip_path}: unsupported policy class module {module!r}")
    buffer = data.get("replay_buffer_class")
    if algo == "sac" and isinstance(buffer, dict) and ".her." in str(buffer.get("__module__")):
        algo = "sac-her"
    space = data.get("observation_space", {})
    if "Dict" in str(space.get(":type:", "")):
        return algo, "CTROCT-Goal-v1"
    return algo, ("CTROCT-Image-v1" if len(space.get("_shape") or ()) == 3 else SERVO_ENV)


FINISHED = "+finish"  # a Coords agent's name or path + this: evaluated with the finisher


def resolve_policy(name: str) -> PolicySpec:
    """A servo variant, a shipped model name, or a path to a model folder / zip; any of the
    agents + ``"+finish"`` (``ppo+finish``): that agent with the Jacobian finisher at its
    defaults (:mod:`ctr_oct_env.agents.finish`)."""
    if name.endswith(FINISHED) and name != FINISHED:
        return _finished(resolve_policy(name.removesuffix(FINISHED)), name)
    if name in SERVOS:
        return PolicySpec(name, servo_env(name), "servo")
    if name in SHIPPED:
        path = MODELS_DIR / SHIPPED[name]
        if not (path / "model.zip").is_file():
            raise FileNotFoundError(f"shipped model {name!r} is missing: {path / 'model.zip'}")
    else:
        path = Path(name)
        if not path.exists():
            if "/" in name or name.endswith(".zip"):
                raise FileNotFoundError(f"model file {name} not found")
            known = [*SERVOS, *SHIPPED]
            raise ValueError(f"unknown policy {name!r}; use one of {known} or a model path")
    zoo = _zoo_params(path)
    if zoo is not None and not (path / "meta.json").is_file():
        zip_path, meta, stats = _zoo_spec(path, zoo)
        label = zoo.parent.name if path.is_dir() else zip_path.stem
        return PolicySpec(label, meta["env_id"], "agent", zip_path, meta, stats)
    zip_path, folder = _model_files(path)
    meta_file = folder / "meta.json"
    if meta_file.is_file():
        meta = json.loads(meta_file.read_text())
    else:
        algo, env_id = _zip_info(zip_path)
        meta = {"algo": algo, "env_id": env_id}
    stats = checkpoint_sibling(zip_path, "vecnormalize")
    normalize = (meta.get("config") or {}).get("normalize")
    if normalize is not None and stats is None:
        raise ValueError(
            f"{zip_path} was trained with VecNormalize {normalize} but its statistics file is "
            "missing: refusing to evaluate it without them"
        )
    label = name if name in SHIPPED else (folder.name if path.is_dir() else zip_path.stem)
    return PolicySpec(label, meta.get("env_id", SERVO_ENV), "agent", zip_path, meta, stats)


def _finished(spec: PolicySpec, name: str) -> PolicySpec:
    """``spec`` (a Coords agent) evaluated with the finisher at its defaults."""
    from ctr_oct_env.agents.finish import FINISH_DEFAULTS

    config = (spec.meta or {}).get("config") or {}
    if spec.kind != "agent" or family(spec.env_id) != "CTROCT-Coords" or config.get("residual"):
        raise ValueError(f"policy {name!r}: the finisher acts on a CTROCT-Coords agent's own "
                         f"moves, not on {spec.name!r} ({spec.kind}, {spec.env_id})")  # fmt: skip
    finish = config.get("finish") or FINISH_DEFAULTS
    meta = {**(spec.meta or {}), "config": {**config, "finish": finish}}
    return PolicySpec(f"{spec.name}{FINISHED}", spec.env_id, "agent", spec.path, meta, spec.stats)


def _space_str(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Dict):
        return "Dict(" + ", ".join(f"{k}: {_space_str(s)}" for k, s in space.spaces.items()) + ")"
    return f"{type(space).__name__}{tuple(space.shape)} {space.dtype}"


def _same_space(a: gym.Space, b: gym.Space) -> bool:
    if isinstance(a, gym.spaces.Dict) or isinstance(b, gym.spaces.Dict):
        return (
            isinstance(a, gym.spaces.Dict)
            and isinstance(b, gym.spaces.Dict)
            and a.spaces.keys() == b.spaces.keys()
            and all(_same_space(a[k], b[k]) for k in a.spaces)
        )
    return type(a) is type(b) and a.shape == b.shape and a.dtype == b.dtype


def build_policy(spec: PolicySpec, env: gym.Env) -> Any:
    """The policy object for ``env`` (raises ValueError if it cannot read its observations)."""
    env_id = env.spec.id if env.spec is not None else "?"
    if spec.kind == "servo":
        if family(env_id) != family(spec.env_id):  # any version of its Coords id
            raise ValueError(f"policy {spec.name!r} needs {spec.env_id} observations, not "
                             f"{env_id}")
        return make_servo(spec.name, env)
    import stable_baselines3 as sb3
    import torch

    from ctr_oct_env.agents.algos import policy_kwargs

    torch.set_num_threads(1)  # small nets: one thread is fastest, and never oversubscribes

    algo = spec.meta["algo"]
    cls = getattr(sb3, ALGO_CLASSES[algo])
    custom: dict[str, Any] = {}
    if algo != "ppo":  # a HER model would rebuild its buffer from an env; evaluation needs none
        custom |= {"replay_buffer_class": None, "replay_buffer_kwargs": {}, "buffer_size": 1}
    config_pk = (spec.meta.get("config") or {}).get("hyperparameters", {}).get("policy_kwargs")
    if config_pk:  # classes by their current import path, not the one pickled at training time
        custom["policy_kwargs"] = policy_kwargs(config_pk)
    try:
        model = cls.load(str(spec.path), device="cpu", custom_objects=custom or None)
    except (zipfile.BadZipFile, KeyError, ValueError, RuntimeError, EOFError) as err:
        raise ValueError(f"cannot load {spec.path} as a {algo} model: {err}") from err
    residual = (spec.meta.get("config") or {}).get("residual")
    observed = env.observation_space
    if residual is not None:  # the agent observes the env, the servo's command and its phase
        from ctr_oct_env.agents.residual import augmented_space

        observed = augmented_space(env.observation_space, env.action_space.shape[0])
    if not _same_space(model.observation_space, observed):
        raise ValueError(
            f"model {spec.path} was trained on observations {_space_str(model.observation_space)}"
            f" but {env_id} gives {_space_str(observed)}"
        )
    if not _same_space(model.action_space, env.action_space):
        raise ValueError(f"model {spec.path} has action space {model.action_space}, not 2-D")
    normalizer = None
    if spec.stats is not None:
        with spec.stats.open("rb") as f:
            normalizer = pickle.load(f)  # trusted files only (see the module docstring)
        normalizer.training = False
    if residual is not None:
        from ctr_oct_env.agents.residual import ResidualPolicy

        return ResidualPolicy(AgentPolicy(model, normalizer), env, residual)
    finish = (spec.meta.get("config") or {}).get("finish")
    if finish is not None:  # the agent approaches, a Jacobian of its own moves finishes
        from ctr_oct_env.agents.finish import JacobianFinish

        return JacobianFinish(AgentPolicy(model, normalizer), env, finish)
    return AgentPolicy(model, normalizer)


def load_policy(name: str, config: Any = None) -> tuple[Any, gym.Env]:
    """(the policy ``name`` as :func:`build_policy` makes it, an env of the id it observes at
    the latest version, plane or volume, on ``config``: None its family's default): a teacher,
    a bench's policy, a model to look at."""
    from ctr_oct_env.registration import latest

    spec = resolve_policy(name)
    env = gym.make(latest(spec.env_id), config=config)
    return build_policy(spec, env), env
