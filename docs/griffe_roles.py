"""A griffe extension (mkdocs.yml: mkdocstrings' ``extensions``): Sphinx roles in docstrings as code.

planboot's docstrings cross-reference with Sphinx roles (``:class:`TaskSpec```, ``:func:`~x.y```),
which help() and IDEs show as they are and which mkdocstrings would print literally. On the site
each becomes inline code of its target (``~`` keeps the last name only, as Sphinx does).
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")


def plain(text: str) -> str:
    """``:class:`~a.B``` -> ```B```, ``:func:`a.f``` -> ```a.f```."""
    return ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)


class SphinxRoles(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain(obj.docstring.value)
