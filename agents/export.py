"""Shipping a trained model: copy a run's files, then measure and write what it claims.

``meta.json`` of a shipped model carries a ``claimed`` block: the held-out evaluation of that
model (the default protocol of ``ctr-oct evaluate``), measured by code at export (or again with
``ctr-oct claim``) and never typed by hand. It also records the first :data:`CHECK_EPISODES`
held-out episodes action by action (:mod:`ctr_oct_env.agents.replay`), which
``tests/test_claims.py`` replays open loop: any change of the model, the simulator or the harness
that moves one of those episodes fails the test until the claim is measured again.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ctr_oct_env import publish
from ctr_oct_env.agents.replay import model_env, record_check

CHECK_EPISODES = 20
VOLUME_CHECK_EPISODES = 5
CLAIM_EPISODES = 100  # the held-out protocol's episodes per condition


def export_model(run_dir: str | Path, dest: str | Path, best: bool = True) -> Path:
    """Copy a run's (best) model, statistics, meta.json and config into ``dest``."""
    run, dest = Path(run_dir), Path(dest)
    if not (run / "meta.json").is_file():
        raise FileNotFoundError(f"{run} is not a run folder of ctr-oct train (no meta.json)")
    dest.mkdir(parents=True, exist_ok=True)
    model = run / ("best_model.zip" if best and (run / "best_model.zip").is_file() else "model.zip")
    shutil.copy(model, dest / "model.zip")
    stats = run / (
        "best_vecnormalize.pkl" if model.name == "best_model.zip" else "vecnormalize.pkl"
    )
    if stats.is_file():
        shutil.copy(stats, dest / "vecnormalize.pkl")
    meta = json.loads((run / "meta.json").read_text())
    meta["exported"] = model.name
    (dest / "meta.json").write_text(json.dumps(meta, indent=2))
    shutil.copy(run / "config.yaml", dest / "config.yaml")
    return dest


def check_episodes(env_id: str) -> int:
    """How many held-out episodes a claim of a model observing ``env_id`` records action by
    action: :data:`CHECK_EPISODES`, a volume's :data:`VOLUME_CHECK_EPISODES` (its episodes are
    longer and slower to replay)."""
    from ctr_oct_env.registration import VOLUME_IDS

    return VOLUME_CHECK_EPISODES if env_id in VOLUME_IDS else CHECK_EPISODES


def measure_claims(model: str | Path, episodes: int = CLAIM_EPISODES) -> dict[str, Any]:
    """The ``claimed`` block of a model folder (or shipped name), plane or volume: nominal and
    randomized, by the held-out protocol of ``ctr-oct evaluate`` on the id it observes."""
    from ctr_oct_env.agents.evaluate import evaluate

    with tempfile.TemporaryDirectory() as tmp:
        _, result = evaluate(
            policies=[str(model)], episodes=episodes, out=tmp, plots=False, progress=False
        )
    name = result["specs"][0].name
    nominal, randomized = (result["summary"][c][name] for c in ("nominal", "randomized"))
    count = check_episodes(nominal["env_id"])
    if episodes < count:
        raise ValueError(f"claims need at least {count} episodes, got {episodes}")
    seeds = result["meta"]["seeds"]
    return {
        "source": "ctr-oct claim (the held-out protocol of ctr-oct evaluate)",
        "commit": publish.commit(),
        "env_id": nominal["env_id"],
        "episodes": episodes,
        "seeds": f"{seeds[0]}-{seeds[-1]}",
        "success_rate": nominal["success_rate"].value,
        "success_rate_randomized": randomized["success_rate"].value,
        "final_error_median_um": nominal["final_error_median_um"].value,
        "iterations_to_success_median": nominal["iterations_to_success_median"].value,
        "bench_s_to_success_median": nominal["bench_s_to_success_median"].value,
        "check": record_check(*model_env(model), seeds[:count]),
    }


def write_claims(model_dir: str | Path, episodes: int = CLAIM_EPISODES) -> dict[str, Any]:
    """Measure the claims of ``model_dir`` and write them into its ``meta.json``."""
    return write_meta(model_dir, "claimed", lambda folder: measure_claims(folder, episodes))


def write_meta(model_dir: str | Path, key: str, measure: Any) -> Any:
    """``meta[key] = measure(folder)`` in the ``meta.json`` of the model folder ``model_dir``."""
    folder = Path(model_dir)
    meta_file = folder / "meta.json"
    if not meta_file.is_file():
        raise FileNotFoundError(f"{folder} has no meta.json (export the run first)")
    value = measure(folder)
    meta = json.loads(meta_file.read_text())
    meta[key] = value
    meta_file.write_text(dumps(meta) + "\n")
    from ctr_oct_env.agents.model_card import CARD, card

    if (folder / CARD).is_file():  # a model card is rewritten with the claims it shows
        (folder / CARD).write_text(card(folder))
    return value


def dumps(value: Any, indent: str = "") -> str:
    """JSON indented by two spaces, with each list of numbers (an action, a trace) on one line."""
    inner = indent + "  "
    if isinstance(value, dict) and value:
        items = [f"{inner}{json.dumps(k)}: {dumps(v, inner)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{indent}}}"
    if isinstance(value, list) and value and any(isinstance(v, dict | list) for v in value):
        return "[\n" + ",\n".join(inner + dumps(v, inner) for v in value) + f"\n{indent}]"
    return json.dumps(value, separators=(", ", ": "))


def rerecord_check(model_dir: str | Path) -> dict[str, Any]:
    """Record the check episodes of ``model_dir`` again on this machine (its seeds), leaving the
    claimed figures as they are; for a check recorded before the actions were, or elsewhere."""
    folder = Path(model_dir)
    meta = json.loads((folder / "meta.json").read_text())
    seeds = meta["claimed"]["check"]["seeds"]

    def measure(f: Path) -> dict[str, Any]:
        return {**meta["claimed"], "check": record_check(*model_env(f), seeds)}

    return write_meta(folder, "claimed", measure)["check"]
