"""CITATION.cff and the README's BibTeX agree with the package and with each other."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

import ctr_oct_env

ROOT = Path(__file__).resolve().parents[1]


def _cff() -> dict:
    return yaml.safe_load((ROOT / "CITATION.cff").read_text())


def _bibtex() -> dict[str, dict[str, str]]:
    """The README's BibTeX entries: key -> {"type", field: value}, values without outer braces."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## How to cite\n.*?```bibtex\n(.*?)```", text, re.S)
    assert block, "README.md has no BibTeX block under 'How to cite'"
    entries = {}
    for kind, key, body in re.findall(r"@(\w+)\{(\w+),\n(.*?)\n\}", block.group(1), re.S):
        fields = {"type": kind}
        for name, value in re.findall(r"^\s*(\w+)\s*=\s*\{(.*?)\},?\s*$", body, re.S | re.M):
            fields[name] = " ".join(value.split())
        entries[key] = fields
    return entries


def _plain(title: str) -> str:
    """A BibTeX title without its case-protecting braces."""
    return title.replace("{", "").replace("}", "")


def test_citation_cff_describes_this_version() -> None:
    cff = _cff()
    assert cff["cff-version"] == "1.2.0"
    assert cff["title"] == "ctr-oct-env" and cff["type"] == "software"
    assert cff["authors"] == [{"name": "The ctr-oct-env developers"}]
    assert cff["license"] == "MIT"
    assert str(cff["version"]) == ctr_oct_env.__version__


def test_readme_bibtex_matches_citation_cff() -> None:
    cff, bib = _cff(), _bibtex()
    software = next(e for e in bib.values() if e["type"] == "software")
    assert software["title"] == cff["title"]
    assert software["version"] == ctr_oct_env.__version__
    (paper,) = cff["references"]
    entry = next(e for e in bib.values() if e["type"] != "software")
    assert _plain(entry["title"]) == paper["title"]
    authors = [a.strip() for a in entry["author"].split(" and ")]
    assert authors == [f"{a['family-names']}, {a['given-names']}" for a in paper["authors"]]


def test_the_paper_reference_names_only_what_the_paper_states() -> None:
    paper_dir = ROOT.parent / "shared" / "paper"
    (paper,) = _cff()["references"]
    assert {"year", "conference", "journal", "doi"}.isdisjoint(paper)  # the text gives none
    texts = sorted(paper_dir.glob("*.txt")) if paper_dir.is_dir() else []
    if texts:  # the paper's text, where this checkout has it
        text = " ".join(texts[0].read_text().split())
        assert paper["title"] in text
        for author in paper["authors"]:
            assert author["family-names"] in text
