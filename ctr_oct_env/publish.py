"""Published figures: Markdown fragments written by the commands that measure them.

Every figure a reader sees in ``README.md`` and ``docs/`` sits in a *result block*::

    <!-- result: NAME -->
    ...the content of docs/results/NAME.md, verbatim...
    <!-- /result -->

``docs/results/NAME.md`` is written by a measuring command (``ctr-oct evaluate --publish``,
``ctr-oct bench imaging --publish``, ...) through :func:`write_result`, which ends the fragment
with a provenance line (the command, the commit, the machine, the date, and the behavioural
fingerprint of every id's simulator, :mod:`ctr_oct_env.fingerprint`). ``ctr-oct report``
copies the fragments into the blocks (:func:`refresh`); a test checks the blocks equal the files,
so a published figure can only change by re-running the command that measures it.
``ctr-oct report --check`` (:func:`stale`) lists the fragments whose fingerprints are not the
current simulator's, that have none, or that name no id at the latest env version, so a
behaviour change cannot hide behind figures measured before it. A fragment whose figures also
depend on a policy-side mechanism (the Jacobian finisher) records that mechanism's version,
given by the command that wrote it, and is stale once the version the check is given moves
(the policies live above this module: ``ctr-oct report --check`` passes their versions).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
import subprocess
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

RESULTS_DIR = Path("docs") / "results"
DOCUMENTS = ("README.md", "docs/*.md")
_NAME = r"[a-z0-9_]+"
BLOCK = re.compile(rf"<!-- result: ({_NAME}) -->\n(.*?)<!-- /result -->", re.S)


@dataclass(frozen=True)
class Block:
    """One result block of a document: the fragment's name and the text between the markers."""

    name: str
    content: str
    start: int  # offsets of the content in the document
    end: int


def _git(*args: str, cwd: Path) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def commit(cwd: Path | None = None) -> str:
    """The short commit of the checkout at ``cwd``, ``+changes`` if tracked files differ.

    Changes to the outputs of the publishing commands themselves (``docs/results/``, the
    shipped models' ``meta.json`` claims and the model cards ``ctr-oct cards`` writes from
    them) do not count.
    """
    here = Path(cwd or Path.cwd())
    sha = _git("rev-parse", "--short", "HEAD", cwd=here)
    if not sha:
        return "no git checkout"
    outputs = (f":(exclude){RESULTS_DIR.as_posix()}", ":(exclude,glob)**/models/*/meta.json",
               ":(exclude,glob)**/models/*/README.md")  # fmt: skip
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", *outputs, cwd=here)
    return f"{sha}+changes" if dirty else sha


def machine() -> str:
    """CPU model, core count, OS and Python: where a figure was measured."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, "
        f"Python {platform.python_version()}"
    )


SIMULATOR = "; simulator "  # the provenance line's fingerprints: "; simulator ID HASH, ID HASH"
_FINGERPRINT = re.compile(r"(CTROCT[\w-]+) ([0-9a-f]{12})")
_VERSION = re.compile(r"; ([a-z]+) version (\d+)")  # "; finisher version 2"


def provenance(command: str, cwd: Path | None = None,
               fingerprints: dict[str, str] | None = None,
               versions: dict[str, int] | None = None) -> str:  # fmt: skip
    """The line that ends every fragment: what wrote it, from which commit, where and when, on
    which simulator (``fingerprints``: id → fingerprint) and with which versions of the policy
    mechanisms its figures depend on (``versions``: name → version)."""
    today = _dt.datetime.now(_dt.timezone.utc).date().isoformat()
    sim = SIMULATOR + ", ".join(f"{k} {v}" for k, v in fingerprints.items()) if fingerprints else ""
    sim += "".join(f"; {k} version {v}" for k, v in (versions or {}).items())
    return (f"<sub>Written by `{command}` at commit {commit(cwd)} on {machine()}, {today}"
            f"{sim}.</sub>\n")  # fmt: skip


def write_result(
    name: str, body: str, command: str, folder: str | Path = RESULTS_DIR,
    env_ids: tuple[str, ...] | None = None, versions: dict[str, int] | None = None,
) -> Path:  # fmt: skip
    """Write ``folder/name.md``: ``body`` (Markdown) followed by the provenance line, with the
    fingerprints of ``env_ids`` (None: every id, the conservative choice: a change of any id's
    behaviour then marks the fragment stale) and ``versions``, the version of each policy
    mechanism its figures depend on (name → version, e.g. ``{"finisher": 2}``)."""
    from ctr_oct_env.fingerprint import fingerprints

    if not re.fullmatch(_NAME, name):
        raise ValueError(f"result name {name!r}: use lower-case letters, digits and '_'")
    for mechanism, version in (versions or {}).items():
        if not re.fullmatch("[a-z]+", mechanism) or isinstance(version, bool) \
                or not isinstance(version, int):  # fmt: skip
            raise ValueError(f"versions: {mechanism!r}: {version!r}: give a lower-case name "
                             "and an integer version")  # fmt: skip
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.md"
    line = provenance(command, fingerprints=fingerprints(env_ids), versions=versions)
    path.write_text(body.rstrip("\n") + "\n\n" + line)
    return path


def measured_on(path: str | Path) -> dict[str, str] | None:
    """The fingerprints a fragment's provenance line records; None if it has none."""
    last = Path(path).read_text().rstrip("\n").splitlines()[-1]
    if SIMULATOR not in last:
        return None
    return dict(_FINGERPRINT.findall(last.split(SIMULATOR, 1)[1]))


def measured_with(path: str | Path) -> dict[str, int]:
    """The policy mechanisms' versions a fragment's provenance line records (name → version)."""
    last = Path(path).read_text().rstrip("\n").splitlines()[-1]
    return {name: int(v) for name, v in _VERSION.findall(last)}


def stale(folder: str | Path, versions: dict[str, int]) -> dict[str, str]:
    """Fragment name → why it is stale: it has no fingerprints, they differ from the current
    simulator's, they name no id at :data:`~ctr_oct_env.registration.LATEST_VERSION` (it was
    measured before that version existed), or a policy mechanism it records is not at its
    current version in ``versions`` (name → version; ``ctr_oct_env.agents.finish.versions``)."""
    from ctr_oct_env.fingerprint import fingerprints
    from ctr_oct_env.registration import LATEST_VERSION

    current = None
    out = {}
    for path in sorted(Path(folder).glob("*.md")):
        recorded = measured_on(path)
        if not recorded:
            out[path.stem] = "no simulator fingerprint in its provenance line"
            continue
        if not any(k.endswith(f"-v{LATEST_VERSION}") for k in recorded):
            out[path.stem] = f"measured on no -v{LATEST_VERSION} id: " + ", ".join(recorded)
            continue
        current = current or fingerprints()
        moved = [k for k, v in recorded.items() if current.get(k) != v]
        if moved:
            out[path.stem] = "measured on another simulator: " + ", ".join(
                f"{k} {recorded[k]} (now {current.get(k, 'not an id')})" for k in moved)
            continue
        used = measured_with(path)
        moved = [k for k, v in used.items() if versions.get(k) != v]
        if moved:
            out[path.stem] = "measured with another policy mechanism: " + ", ".join(
                f"{k} version {used[k]} (now {versions.get(k, 'not given')})" for k in moved)
    return out


def blocks(text: str) -> Iterator[Block]:
    """The result blocks of a document, in order."""
    for m in BLOCK.finditer(text):
        yield Block(m.group(1), m.group(2), m.start(2), m.end(2))


def documents(root: str | Path = ".") -> list[Path]:
    """README.md and docs/*.md under ``root`` (the files that may hold result blocks)."""
    base = Path(root)
    found: list[Path] = []
    for pattern in DOCUMENTS:
        found += sorted(base.glob(pattern))
    return [p for p in found if p.is_file()]


def render(text: str, folder: str | Path = RESULTS_DIR) -> str:
    """``text`` with every block's content replaced by its fragment file."""
    out, last = [], 0
    for b in blocks(text):
        file = Path(folder) / f"{b.name}.md"
        if not file.is_file():
            raise FileNotFoundError(f"result block {b.name!r} has no fragment {file}")
        out += [text[last : b.start], file.read_text()]
        last = b.end
    return "".join(out) + text[last:]


def refresh(paths: Iterable[str | Path], folder: str | Path = RESULTS_DIR) -> list[Path]:
    """Rewrite the blocks of ``paths`` from ``folder``; returns the files that changed."""
    changed = []
    for path in map(Path, paths):
        text = path.read_text()
        new = render(text, folder)
        if new != text:
            path.write_text(new)
            changed.append(path)
    return changed
