"""A griffe extension for the docs site (mkdocs.yml): Sphinx roles in docstrings as code.

The docstrings cross-reference with Sphinx roles (``:func:`~ctr_oct_env.tasks.is_failure```),
which Markdown would show as written. This extension turns each into inline code of its target,
the last part only when the target starts with ``~`` (as Sphinx shows it).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:attr|class|data|exc|func|meth|mod|obj):`(~?)([^`]+)`")


def _code(match: re.Match[str]) -> str:
    short, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if short else target}`"


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring griffe loads."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = ROLE.sub(_code, obj.docstring.value)
