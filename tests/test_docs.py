"""What a reader sees: README and docs figures equal the result files the commands wrote."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from ctr_oct_env import publish, stats
from ctr_oct_env.actuators import drive_error
from ctr_oct_env.agents import finish
from ctr_oct_env.agents.benchmark import load_spec
from ctr_oct_env.envs import default_config

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / publish.RESULTS_DIR


def test_every_result_block_equals_its_file() -> None:
    for doc in publish.documents(ROOT):
        text = doc.read_text()
        for block in publish.blocks(text):
            file = RESULTS / f"{block.name}.md"
            assert file.is_file(), f"{doc.name}: block {block.name!r} has no {file}"
            assert block.content == file.read_text(), (
                f"{doc.name}: block {block.name!r} differs from {file.name}; run `ctr-oct report`"
            )


def test_every_result_file_is_shown_and_says_where_it_comes_from() -> None:
    shown = {b.name for doc in publish.documents(ROOT) for b in publish.blocks(doc.read_text())}
    for file in sorted(RESULTS.glob("*.md")):
        assert file.stem in shown, f"{file.name} is published nowhere"
        last = file.read_text().rstrip("\n").splitlines()[-1]
        assert last.startswith("<sub>Written by `ctr-oct ") and " at commit " in last, file.name


def test_no_result_file_was_measured_on_another_simulator() -> None:
    """``ctr-oct report --check``: every fragment was measured on the current simulator, on the
    latest env version."""
    assert publish.stale(RESULTS, finish.versions()) == {}


def test_a_behaviour_change_makes_the_fragments_measured_before_it_stale(
    tmp_path: Path, monkeypatch
) -> None:
    from ctr_oct_env import fingerprint

    ids = ("CTROCT-Coords-v0", "CTROCT-Coords-v1")
    path = publish.write_result("demo", "| a |", "ctr-oct demo", folder=tmp_path, env_ids=ids)
    assert publish.measured_on(path) == fingerprint.fingerprints(ids)
    assert publish.stale(tmp_path, {}) == {}
    (tmp_path / "old.md").write_text("| b |\n\n<sub>Written by `ctr-oct old` at commit x.</sub>\n")
    publish.write_result("v0", "| c |", "ctr-oct v0", folder=tmp_path, env_ids=ids[:1])
    found = publish.stale(tmp_path, {})
    assert set(found) == {"old", "v0"}  # no fingerprint; measured before -v1 existed
    assert "no simulator fingerprint" in found["old"] and "no -v1 id" in found["v0"]
    monkeypatch.setattr(fingerprint, "_cached", lambda env_id: "0123456789ab")
    assert "CTROCT-Coords-v1" in publish.stale(tmp_path, {})["demo"]


def test_a_fragment_of_the_finisher_is_stale_once_the_finisher_changes(tmp_path: Path) -> None:
    ids, now = ("CTROCT-Coords-v1",), finish.versions()
    path = publish.write_result("curve", "| a |", "ctr-oct demo", folder=tmp_path, env_ids=ids,
                                versions=now)  # fmt: skip
    publish.write_result("plain", "| b |", "ctr-oct demo", folder=tmp_path, env_ids=ids)
    assert publish.measured_with(path) == now == {"finisher": finish.VERSION}
    assert publish.stale(tmp_path, now) == {}
    found = publish.stale(tmp_path, {"finisher": finish.VERSION + 1})
    assert set(found) == {"curve"}, found  # the fragment that does not use it stays current
    assert f"finisher version {finish.VERSION} (now {finish.VERSION + 1})" in found["curve"]
    assert "not given" in publish.stale(tmp_path, {})["curve"]
    with pytest.raises(ValueError, match="'gain'"):
        publish.write_result("x", "| c |", "ctr-oct demo", folder=tmp_path, versions={"gain": 1.5})


def test_refresh_rewrites_a_stale_block(tmp_path: Path) -> None:
    results = tmp_path / "results"
    publish.write_result("demo", "| a |\n|---|\n| 1 |", "ctr-oct demo", folder=results,
                         env_ids=("CTROCT-Coords-v0",))  # fmt: skip
    doc = tmp_path / "README.md"
    doc.write_text("intro\n<!-- result: demo -->\nstale\n<!-- /result -->\nend\n")
    assert publish.refresh([doc], results) == [doc]
    block = next(publish.blocks(doc.read_text()))
    assert block.content == (results / "demo.md").read_text()
    assert "| 1 |" in block.content and "ctr-oct demo" in block.content
    assert publish.refresh([doc], results) == []


UNITS = r"(?:µm|um|mm|nm|m|ms|µs|s|%|dB|px|steps/s|/s|Hz|rad|°|GPa|kB|MB|GiB|×)"
FIGURE = re.compile(
    r"(?<![\w.])[-−+]?\d[\d,\u202f ]*(?:\.\d+)?(?:\s?[–-]\s?\d[\d,.]*)?\s?" + UNITS + r"(?!\w)"
)


def _inputs() -> dict[str, bool]:
    """Figures the docs may state outside result blocks: settings and the paper's values.

    Each is checked against the code, so an input cannot drift from the text either.
    """
    cfg = default_config()
    sim = cfg.sim
    tubes = sim.robot.tubes
    half = 0.5 * sim.robot.stage_travel_m  # OWIS stage figures, paper Sec. III: accuracy
    travel = np.linspace(-half, half, 5501)
    return {
        "30 µm": cfg.task.tolerance_um == 30.0,  # ξ, the default success radius
        # the paper's precision along X (Table II), the ξ of the precision benchmark spec
        "10 µm": load_spec("precision").tolerance_um == 10,
        "5 µm": load_spec("precision_5um").tolerance_um == 5,  # the tighter ξ
        # the tolerance-conditioned agent's training range and the tolerance bench's span
        "5-60 µm": _tolerance_span() == (5.0, 60.0),
        "60 µm": _tolerance_span()[1] == 60.0,
        "0.05 rad": cfg.joints.step[0] == 0.05,  # action scaling
        "100 µm": cfg.joints.step[1] == 100e-6,
        "500 ×": sim.imaging.width_px == 500,  # the paper's B-scan size and field
        "350 px": sim.imaging.height_px == 350,
        "3.0 mm": sim.imaging.width_m == 3.0e-3,
        "3.54 mm": sim.imaging.depth_m == 3.54e-3,
        "1300 nm": sim.imaging.wavelength_m == 1.3e-6,  # Telesto-II, paper Sec. V.A
        "240 µm": sim.fiber.outer_diameter_m == 240e-6,  # the capillary, paper Sec. III
        "16 µm": bool(np.ptp(drive_error(sim.actuators, sim.robot, 5, travel)) < 16e-6),
        "0.02°": math.isclose(math.degrees(sim.actuators.rotary_repeatability_rad), 0.02),
        "55 mm": sim.robot.stage_travel_m == 0.055,  # LIMES 90-55 travel
        "60 GPa": all(t.youngs_modulus_pa == 60e9 for t in tubes),  # NiTi, cited in the preset
        "95 %": stats.CONFIDENCE == 0.95,  # the intervals' confidence level
        "64 ×": cfg.image_size_px == 64,  # the Image env's views
    }


def _tolerance_span() -> tuple[float, float]:
    """The ξ range of configs/agents/ppo_coords_tolerance.yaml, if ctr-oct bench tolerance spans
    the same (else a mismatch the inputs' check reports)."""
    from ctr_oct_env.agents.config import load_config
    from ctr_oct_env.bench.tolerance import TOLERANCES_UM

    config = ROOT / "configs" / "agents" / "ppo_coords_tolerance.yaml"
    low, high = load_config("ppo", "CTROCT-Coords-v1", config).env_kwargs["config"]["task"][
        "tolerance_range_um"]
    span = (float(low), float(high))
    return span if (min(TOLERANCES_UM), max(TOLERANCES_UM)) == span else (0.0, 0.0)


def _prose(text: str) -> str:
    """``text`` without result blocks, code (fenced and inline) and link targets."""
    text = publish.BLOCK.sub("", text)
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`]*`", "", text)
    return re.sub(r"\]\([^)]*\)", "]", text)


def test_no_measured_figure_is_typed_outside_a_result_block() -> None:
    inputs = _inputs()
    assert all(inputs.values()), [k for k, ok in inputs.items() if not ok]
    typed = [
        (doc.name, m.group(0))
        for doc in publish.documents(ROOT)
        for m in FIGURE.finditer(_prose(doc.read_text()))
        if " ".join(m.group(0).split()) not in inputs
    ]
    assert not typed, f"figures typed by hand (put them in a result block): {typed}"
