"""MkDocs hooks (``hooks:`` in mkdocs.yml): the generated reference pages.

A page holding ``<!-- planboot:task-reference -->`` gets the task-file reference generated from
``planboot.tasks.spec``; one holding ``<!-- planboot:cli-reference -->`` gets the command-line
reference generated from ``planboot.cli.build_parser()`` (both in ``planboot._docs``). The package
is imported from this checkout's ``src/``, so the site documents the code beside it.
"""

from __future__ import annotations

import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _docs():
    if str(SRC) not in sys.path:
        sys.path.insert(0, str(SRC))
    from planboot import _docs

    return _docs


def on_page_markdown(markdown, page, config, files):
    docs = _docs()
    if docs.TASK_MARKER in markdown:
        markdown = markdown.replace(docs.TASK_MARKER, docs.task_reference_markdown())
    if docs.CLI_MARKER in markdown:
        markdown = markdown.replace(docs.CLI_MARKER, docs.cli_reference_markdown())
    return markdown
