"""Model cards: the ``README.md`` of every shipped model folder, written from its ``meta.json``.

A card says what the model observes (its env id), how it was trained (algorithm, seed,
timesteps, wall-clock, the run's settings), the figures it claims on the held-out seeds (the
``claimed`` block that ``ctr-oct claim`` measures; its per-step ``check`` sub-block is named,
not copied) and how to load it. ``ctr-oct cards`` writes the cards, ``ctr-oct cards --check``
only compares them, and ``tests/test_model_cards.py`` fails when a card differs from what this
module makes of the current ``meta.json`` (a claim measured again and its card not rewritten).
Nothing in a card is typed by hand.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ctr_oct_env.agents.loading import MODELS_DIR, SHIPPED, observes_tolerance, resolve_policy

CARD = "README.md"
ALGO_NAMES = {"ppo": "PPO", "sac": "SAC", "td3": "TD3", "sac-her": "SAC + HER"}


def shipped_names() -> dict[str, str]:
    """Folder name → the name the commands take (``ppo``, ``sac3d``, ...)."""
    return {folder: name for name, folder in SHIPPED.items()}


def shipped_folders(root: str | Path = MODELS_DIR) -> list[Path]:
    """The model folders under ``root`` that have a ``meta.json``, by name."""
    return sorted(p.parent for p in Path(root).glob("*/meta.json"))


def _pct(rate: float) -> str:
    return f"{100.0 * rate:.0f} %"


def _kv_table(rows: list[tuple[str, str]]) -> str:
    lines = ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines)


def _command(command: str) -> str:
    """The training command as recorded, its executable by its name (not a machine's path)."""
    head, _, rest = command.partition(" ")
    return f"{Path(head).name} {rest}".strip()


def _training_rows(meta: dict[str, Any]) -> list[tuple[str, str]]:
    config = meta.get("config") or {}
    algo = str(meta.get("algo", config.get("algo", "?")))
    wall = f"{meta.get('wall_clock_s', float('nan')):.1f} s"
    if "learn_s" in meta:
        wall += f" (of which SB3 `learn` {meta['learn_s']:.1f} s)"
    envs = meta.get("n_envs", config.get("n_envs", "?"))
    rows = [
        ("algorithm", f"{ALGO_NAMES.get(algo, algo)} (stable-baselines3)"),
        ("policy", f"`{config.get('policy', '?')}`"),
        ("training seed", str(meta.get("seed", "?"))),
        ("timesteps", f"{int(meta.get('timesteps', 0)):,}"),
        ("training wall-clock", wall),
        ("envs", f"{envs} ({meta.get('vec_env', '?')})"),
    ]
    if meta.get("env_kwargs"):
        kwargs = ", ".join(f"{k}={v!r}" for k, v in meta["env_kwargs"].items())
        rows.append(("env settings", f"`{kwargs}`"))
    if config.get("wrapper"):
        rows.append(("training wrapper", f"`{config['wrapper']}`"))
    norm = config.get("normalize")
    if norm:
        on = [k for k in ("norm_obs", "norm_reward") if norm.get(k)]
        rows.append(("VecNormalize", ", ".join(on) or "off"))
    pretrain = config.get("pretrain") or meta.get("pretrain")
    if pretrain:
        rows.append(("encoder pretraining", ", ".join(f"{k} {v}" for k, v in pretrain.items())))
    distill = meta.get("distill")
    if distill:
        rounds = distill.get("rounds") or []
        rows.append(("distillation", f"DAgger from `{distill.get('teacher')}`, {len(rounds)} "
                     f"rounds, {distill.get('samples', '?')} samples"))  # fmt: skip
    if meta.get("resumed_from"):
        rows.append(("resumed from", f"`{meta['resumed_from']}`"))
    for run in meta.get("previous_runs") or []:
        rows.append(("an earlier run", f"seed {run.get('seed')}, "
                     f"{run.get('wall_clock_s', float('nan')):.1f} s wall-clock"))  # fmt: skip
    if meta.get("exported"):
        rows.append(("model file", f"`model.zip` (the run's `{meta['exported']}`)"))
    versions = meta.get("versions") or {}
    if versions:
        rows.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items())))
    if meta.get("command"):
        rows.append(("command", f"`{_command(str(meta['command']))}`"))
    return rows


def _claim_rows(claimed: dict[str, Any]) -> list[tuple[str, str]]:
    rows = []
    if "success_rate" in claimed:
        rows.append(("success, nominal simulator", _pct(claimed["success_rate"])))
    if "success_rate_randomized" in claimed:
        rows.append(("success, domain-randomized simulator",
                     _pct(claimed["success_rate_randomized"])))  # fmt: skip
    if "final_error_median_um" in claimed:
        rows.append(("final error, median (nominal)", f"{claimed['final_error_median_um']:.1f} µm"))
    if "iterations_to_success_median" in claimed:
        rows.append(("iterations to success, median (nominal)",
                     f"{claimed['iterations_to_success_median']:.1f}"))  # fmt: skip
    if "bench_s_to_success_median" in claimed:
        rows.append(("bench time to success, median (nominal)",
                     f"{claimed['bench_s_to_success_median']:.2f} s"))  # fmt: skip
    return rows


def _seed_list(seeds: list[int]) -> str:
    """``a-b`` for consecutive seeds, else the seeds one by one."""
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _claims(name: str, claimed: dict[str, Any] | None) -> str:
    if not claimed:
        return f"No claimed figures yet: `ctr-oct claim {name}` measures them into `meta.json`."
    text = (
        f"Measured by code, never typed: {claimed.get('source', 'ctr-oct claim')}, at commit "
        f"{claimed.get('commit', '?')}, on {claimed.get('episodes', '?')} held-out episodes per "
        f"condition, seeds {claimed.get('seeds', '?')} (the same starts and targets as every "
        f"policy of the published tables).\n\n{_kv_table(_claim_rows(claimed))}\n"
    )
    check = claimed.get("check")
    if check:
        seeds = check.get("seeds") or []
        where = check.get("recorded_on") or {}
        on = ", ".join(f"{k} {v}" for k, v in where.items())
        text += (
            f"\n`meta.json` also holds a `check` of this claim: its first {len(seeds)} held-out "
            f"episodes (seeds {_seed_list(seeds)}) recorded action by action"
            + (f" (recorded on {on})" if on else "")
            + ", which `tests/test_claims.py` replays.\n"
        )
    return text


def _load(name: str, folder: str, env_id: str, told: bool = False) -> str:
    evaluate = (
        f"ctr-oct evaluate --env CTROCT3D-Coords-v1 --policies {name}"
        if env_id.startswith("CTROCT3D-")
        else f"ctr-oct evaluate --policies {name}"
    )
    make = ('gym.make(spec.env_id, config={"task": {"observe_tolerance": True, '
            '"tolerance_um": 10.0}})  # ξ: your pick' if told else "gym.make(spec.env_id)")
    return f"""```bash
{evaluate}
```

In Python, as the harness loads it (with its VecNormalize statistics when it has them):

```python
import gymnasium as gym

import ctr_oct_env  # registers the env ids
from ctr_oct_env.agents.loading import MODELS_DIR, build_policy, resolve_policy

spec = resolve_policy(str(MODELS_DIR / "{folder}"))
env = {make}
policy = build_policy(spec, env)
obs, info = env.reset(seed=1_000_000)
action, _ = policy.predict(obs, deterministic=True)
```

Loading unpickles `model.zip` (and `vecnormalize.pkl`), which runs code: load only files you
trust."""


def _env_class(env_id: str) -> str:
    """The env class of a registered id, as an import path (``ctr_oct_env.envs.CoordsEnv``)."""
    import gymnasium as gym

    import ctr_oct_env  # noqa: F401  (registers the ids)

    entry = str(gym.spec(env_id).entry_point)
    module, _, cls = entry.partition(":")
    return f"{module}.{cls}"


def card(folder: str | Path) -> str:
    """The model card (Markdown) of a model folder, from its ``meta.json``."""
    path = Path(folder)
    meta = json.loads((path / "meta.json").read_text())
    name = shipped_names().get(path.name, path.name)
    env_id = str(meta.get("env_id", "?"))
    algo = str(meta.get("algo", "?"))
    files = [
        "`model.zip`: the policy",
        "`config.yaml`: the training config",
        "`meta.json`: the run's record and the claims",
    ]
    if (path / "vecnormalize.pkl").is_file():
        files.insert(1, "`vecnormalize.pkl`: its VecNormalize statistics (loading applies them)")
    listing = "\n".join(f"- {f}" for f in files)
    told = observes_tolerance(resolve_policy(str(path)))
    told_text = ("\nIt was trained on the tolerance-conditioned task (`task.tolerance_range_um`, "
                 "`task.observe_tolerance`): its observation ends with the episode's ξ, so it "
                 "runs on an env made with `observe_tolerance` and the ξ of your choice."
                 if told else "")
    residual = (meta.get("config") or {}).get("residual")
    if residual is not None:
        told_text += (f"\nIt is a residual policy (`ctr_oct_env.agents.residual`, the `residual` "
                      f"block of its config): its action is a learned correction added to the "
                      f"`{residual.get('servo', 'servo-tuned')}` servo's command; the harness and "
                      "`load_policy` run the servo beside it.")
    if (meta.get("config") or {}).get("finish") is not None:
        told_text += ("\nIt acts with the Jacobian finisher (`ctr_oct_env.agents.finish`, the "
                      "`finish` block of its config): the agent approaches, a Jacobian fitted to "
                      "its own moves takes the last steps; the harness and `load_policy` apply "
                      "it, as they apply the statistics.")
    return f"""# `{name}`: {ALGO_NAMES.get(algo, algo)} on `{env_id}`

<!-- Written by `ctr-oct cards` (ctr_oct_env/agents/model_card.py) from meta.json: do not edit;
`ctr-oct claim` rewrites it with the claims; `ctr-oct cards` rewrites every card. -->

The model card of the shipped model `{name}`, folder `ctr_oct_env/models/{path.name}/`:

{listing}

## What it observes

`{env_id}`: it reads that id's observations and sends its actions. The env's docstring,
`help({_env_class(env_id)})`, documents the spaces, the reward, the starts and the ends.{told_text}

## How it was trained

The run of `ctr-oct train`, as its `meta.json` records it (`config.yaml` holds its full config):

{_kv_table(_training_rows(meta))}

## What it claims

{_claims(name, meta.get("claimed"))}
## How to load it

{_load(name, path.name, env_id, told)}
"""


def write_cards(root: str | Path = MODELS_DIR, check: bool = False) -> list[Path]:
    """Write every model folder's card under ``root``; return the cards that changed (with
    ``check``: that differ from their folder's ``meta.json``, writing nothing)."""
    changed = []
    for folder in shipped_folders(root):
        text = card(folder)
        out = folder / CARD
        if not out.is_file() or out.read_text() != text:
            changed.append(out)
            if not check:
                out.write_text(text)
    return changed


def main(check: bool = False, root: str | Path = MODELS_DIR) -> int:
    """``ctr-oct cards [--check]``: 0 when every card is current (after writing them)."""
    changed = write_cards(root, check=check)
    names = ", ".join(p.parent.name for p in changed)
    if check:
        if changed:
            print(f"stale model cards: {names}; run `ctr-oct cards`")
            return 1
        print("every model card is current")
        return 0
    print(f"wrote model cards: {names}" if changed else "every model card is current")
    return 0
