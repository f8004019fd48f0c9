"""Every shipped model folder's README.md is its model card as generated from its meta.json."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from ctr_oct_env import cli
from ctr_oct_env.agents import model_card
from ctr_oct_env.agents.loading import MODELS_DIR

FOLDERS = model_card.shipped_folders()


def test_every_shipped_model_has_a_card() -> None:
    assert len(FOLDERS) >= 6
    names = model_card.shipped_names()
    assert {f.name for f in FOLDERS} <= set(names), "a shipped folder without a command name"


@pytest.mark.parametrize("folder", FOLDERS, ids=[f.name for f in FOLDERS])
def test_card_equals_what_its_meta_json_gives(folder: Path) -> None:
    card = folder / model_card.CARD
    assert card.is_file(), f"{folder.name} has no {model_card.CARD}; run `ctr-oct cards`"
    assert card.read_text() == model_card.card(folder), (
        f"{folder.name}/{model_card.CARD} differs from its meta.json; run `ctr-oct cards`"
    )


def test_card_shows_the_claims_not_the_check() -> None:
    folder = MODELS_DIR / "ppo_coords"
    meta = json.loads((folder / "meta.json").read_text())
    text = model_card.card(folder)
    assert meta["env_id"] in text and "ctr-oct evaluate --policies ppo" in text
    assert f"{100 * meta['claimed']['success_rate']:.0f} %" in text
    assert meta["claimed"]["seeds"] in text
    first_action = meta["claimed"]["check"]["actions"][0][0]  # the check is named, not copied
    assert "`check`" in text and f"{first_action[0]}" not in text and len(text) < 6000


def test_a_new_claim_makes_the_card_stale(tmp_path: Path, capsys) -> None:
    root = tmp_path / "models"
    shutil.copytree(MODELS_DIR / "sac_coords", root / "sac_coords")
    (root / "sac_coords" / model_card.CARD).unlink()  # a folder before its first card
    assert model_card.write_cards(root) == [root / "sac_coords" / "README.md"]
    assert model_card.write_cards(root, check=True) == []
    meta_file = root / "sac_coords" / "meta.json"
    meta = json.loads(meta_file.read_text())
    meta["claimed"]["success_rate"] = 0.5
    meta_file.write_text(json.dumps(meta))
    assert model_card.main(check=True, root=root) == 1
    assert "stale model cards: sac_coords" in capsys.readouterr().out
    assert model_card.main(root=root) == 0 and "| 50 % |" in model_card.card(root / "sac_coords")


def test_cards_command_checks_the_shipped_cards(capsys) -> None:
    assert cli.main(["cards", "--check"]) == 0
    assert "every model card is current" in capsys.readouterr().out


@pytest.mark.parametrize("folder", FOLDERS, ids=[f.name for f in FOLDERS])
def test_card_python_snippet_loads_the_model(folder: Path) -> None:
    code = re.search(r"```python\n(.*?)```", (folder / model_card.CARD).read_text(), re.S)
    assert code, f"{folder.name}: its card has no Python snippet"
    namespace: dict = {}
    exec(compile(code.group(1), str(folder / model_card.CARD), "exec"), namespace)
    env = namespace["env"]
    assert env.action_space.contains(namespace["action"].astype(env.action_space.dtype))
