"""The "Your own agent" page (docs/own_agent.md): its example runs and its spec loads as written."""

from __future__ import annotations

import re
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "docs" / "own_agent.md"


def _block(marker: str, language: str) -> str:
    text = PAGE.read_text()
    match = re.search(rf"<!-- {marker}[^>]*-->\s*```{language}\n(.*?)```", text, re.S)
    assert match, f"docs/own_agent.md lost its marked {language} block ({marker})"
    return match.group(1)


def test_own_agent_example_runs(capsys) -> None:
    namespace: dict = {}
    exec(compile(_block("own-agent-example", "python"), str(PAGE), "exec"), namespace)
    out = capsys.readouterr().out
    summaries = namespace["summaries"]
    assert set(summaries) == {"proportional", "servo", "servo-tuned"}
    for name, summary in summaries.items():
        assert summary["episodes"] == 5 and summary["errors"] == 0, name
        assert f"{name}: success " in out
    assert summaries["proportional"]["success_rate"].value > 0  # the example controller works


def test_own_agent_spec_loads(tmp_path: Path) -> None:
    from ctr_oct_env.agents.benchmark import load_spec

    spec_file = tmp_path / "mine.yaml"
    spec_file.write_text(_block("own-agent-spec", "yaml"))
    spec = load_spec(spec_file)
    assert [a.name for a in spec.agents] == ["ppo", "my-ppo"]
    assert spec.agents[1].config == "my_ppo.yaml" and spec.servos == ["servo", "servo-tuned"]
