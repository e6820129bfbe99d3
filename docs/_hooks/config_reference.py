"""MkDocs hook: writes the config reference's tables into ``config.md`` at build time, from the schema.

``docs/config.md`` holds the prose and one marker line; :func:`render_config_page` replaces the marker with
:func:`edrm.config._reference.config_reference_markdown`, so the page cannot drift from the code
(``tests/test_docs.py`` renders the page the same way and compares its keys with the schema's).
"""

from __future__ import annotations

from typing import Any

from mkdocs.exceptions import PluginError

#: The line of ``docs/config.md`` that the generated tables replace.
MARKER = "<!-- config-reference: the tables below are generated from edrm.config's schema -->"
#: The page that carries the marker.
CONFIG_PAGE = "config.md"


def render_config_page(markdown: str) -> str:
    """``markdown`` (the source of ``config.md``) with the marker replaced by the generated tables."""
    from edrm.config._reference import config_reference_markdown

    if markdown.count(MARKER) != 1:
        raise PluginError(f"{CONFIG_PAGE} must hold the marker line exactly once: {MARKER}")
    return markdown.replace(MARKER, config_reference_markdown())


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """MkDocs event: the config page gets its tables; every other page is left as it is."""
    if page.file.src_uri == CONFIG_PAGE:
        return render_config_page(markdown)
    return markdown
