"""The documentation is self-contained: nothing points outside a clone, every relative link resolves.

Checked: README.md, VALIDATION.md and docs/*.md (their relative Markdown links and anchors), the
package's sources and the FMU documentation pages (no reference to the team desk beside the
repository), and every --help text (each docs/ file it names exists).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "VALIDATION.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Strings that point outside the repository (the team desk next to the clone).
FOREIGN = ("../shared", "shared/physics", "shared/belt_drive", "/work/shared")
LINK = re.compile(r"\]\(([^)\s]+)\)")
DOC_PATH = re.compile(r"\bdocs/[\w.-]+\.md\b")


def _anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings, plus explicit <a id="..."> anchors."""
    text = page.read_text(encoding="utf-8")
    out = set(re.findall(r'<a id="([^"]+)"', text))
    for heading in re.findall(r"^#+\s+(.*)$", text, re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


def test_docs_folder_has_the_four_pages():
    names = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert {"model.md", "misprints.md", "belt_drive.md", "validation.md"} <= names, names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_pages_link_only_to_files_in_the_clone(page):
    text = page.read_text(encoding="utf-8")
    for needle in FOREIGN:
        assert needle not in text, f"{page.name} points outside the repository: {needle!r}"
    broken = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):          # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(target)
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            broken.append(target)
    assert not broken, f"{page.name}: broken relative links {broken}"


def test_the_package_names_no_file_outside_the_clone():
    offenders = []
    for path in sorted((ROOT / "fmu_src").rglob("*.py")) + sorted((ROOT / "tests").rglob("*.py")) \
            + sorted((ROOT / "benchmarks").rglob("*.py")) + [ROOT / "build_fmu.py"]:
        if path == Path(__file__).resolve():
            continue                                   # this file names them to look for them
        text = path.read_text(encoding="utf-8")
        for needle in FOREIGN:
            if needle in text:
                offenders.append(f"{path.relative_to(ROOT)}: {needle}")
    assert not offenders, offenders


def test_fmu_documentation_pages_name_only_files_of_the_clone():
    from viscostring.fmi.docs import documentation_html
    from viscostring.fmi.drive_table import DRIVE_FMU
    from viscostring.fmi.string_table import STRING_FMU
    for info in (STRING_FMU, DRIVE_FMU):
        page = documentation_html(info)
        for needle in FOREIGN:
            assert needle not in page, f"{info.model_name} documentation points outside: {needle}"
        for doc in DOC_PATH.findall(page):
            assert (ROOT / doc).is_file(), f"{info.model_name} documentation names {doc}, not in the clone"


def _help_texts(parser: argparse.ArgumentParser):
    yield parser.format_help()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _help_texts(sub)


def test_every_help_names_only_files_of_the_clone():
    from viscostring.app.cli import build_parser
    named = set()
    for text in _help_texts(build_parser()):
        for needle in FOREIGN:
            assert needle not in text, f"--help points outside the repository: {needle}"
        named |= set(DOC_PATH.findall(text))
    assert named, "the belt help should point to docs/belt_drive.md"
    missing = sorted(d for d in named if not (ROOT / d).is_file())
    assert not missing, f"--help names files not in the clone: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_imports_shown_in_the_pages_exist(page):
    """Every ``from viscostring... import a, b`` in a page's code blocks names something real."""
    import importlib
    text = page.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    for block in blocks:
        found = re.findall(r"^from (viscostring[\w.]*) import \(([^)]*)\)", block, re.M)
        found += re.findall(r"^from (viscostring[\w.]*) import ([^(\n]+)$", block, re.M)
        assert found or "from viscostring" not in block, f"{page.name}: import lines not recognised"
        for module, names in found:
            mod = importlib.import_module(module)
            for name in (n.strip() for n in names.replace("\n", " ").split(",") if n.strip()):
                assert hasattr(mod, name), f"{page.name}: {module} has no {name}"
