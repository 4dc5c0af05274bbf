"""Keep the README's generated blocks (the FMU variable table, the case-file example) equal to their sources.

    python -m viscostring.app.readme README.md      # rewrite every block between its markers

The FMU table comes from the table the FMU is built from (``fmi.string_table``), the case-file
example from the case schema with its real defaults (``app.case``); tests fail when the README
is stale.
"""

from __future__ import annotations

import sys
from pathlib import Path


def fmu_table_markdown(n_modes: int = 4) -> str:
    """Markdown table of the ViscoelasticString variables for a build with ``n_modes`` modes."""
    from ..fmi.docs import markdown_table
    from ..fmi.string_table import STRING_FMU
    return markdown_table(STRING_FMU, {"n_modes": n_modes}).strip()


def case_toml_example() -> str:
    """The case-file example: every key with its default, unit and label."""
    from .case import Case, case_to_toml
    return "```toml\n" + case_to_toml(Case(), comments=True).rstrip() + "\n```"


#: Block name -> generator of its content.
BLOCKS = {"fmu-table": fmu_table_markdown, "case-toml": case_toml_example}


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name}:start -->", f"<!-- {name}:end -->"


def render(text: str) -> str:
    """``text`` with every generated block replaced by its current content."""
    for name, generate in BLOCKS.items():
        start, end = markers(name)
        try:
            head, rest = text.split(start, 1)
            _, tail = rest.split(end, 1)
        except ValueError:
            raise ValueError(f"README has no {start} ... {end} block") from None
        text = f"{head}{start}\n{generate()}\n{end}{tail}"
    return text


def update(path) -> bool:
    """Rewrite the generated blocks in the file at ``path``; True if it changed."""
    path = Path(path)
    old = path.read_text()
    new = render(old)
    if new != old:
        path.write_text(new)
    return new != old


if __name__ == "__main__":
    changed = update(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    print("README blocks updated" if changed else "README blocks already up to date")
