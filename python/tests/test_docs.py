"""Every `python` example of the README and of the book's Python chapter runs as written."""

from __future__ import annotations

import os
import re

import pytest

from conftest import REPO

PAGES = ["README.md", "docs/python.md"]


def blocks():
    for page in PAGES:
        text = (REPO / page).read_text()
        for n, match in enumerate(re.finditer(r"^```python\n(.*?)^```", text, re.S | re.M)):
            yield pytest.param(match.group(1), id=f"{page}#{n}")


def test_the_pages_have_python_examples():
    assert len(list(blocks())) >= 4


@pytest.mark.parametrize("code", list(blocks()))
def test_example_runs(code, tmp_path, monkeypatch, capsys):
    # In an empty folder (the examples write runs/ there) that sees the checkout's models/, as
    # a user's folder beside a checkout would.
    (tmp_path / "models").symlink_to(REPO / "models")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "<example>", "exec"), {"__name__": "__example__"})
