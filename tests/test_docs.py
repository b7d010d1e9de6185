"""The user-facing text: a short README, lines that fit, and links that lead somewhere."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted((ROOT / "docs").glob("*.md"))
MAX_README_LINES = 200
MAX_LINE = 100
# [text](target) and ![alt](target); the target stops at whitespace or the closing parenthesis
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def prose_lines(text: str):
    """(line number, line) of the lines outside fenced code blocks."""
    fence = None
    for n, line in enumerate(text.splitlines(), 1):
        stripped = line.lstrip()
        marker = stripped[:3]
        if marker in ("```", "~~~"):
            if fence is None:
                fence = marker
            elif marker == fence:
                fence = None
            continue
        if fence is None:
            yield n, line


def long_lines(text: str, limit: int = MAX_LINE):
    """Lines over the limit, outside code blocks and tables (lines starting with '|')."""
    return [(n, len(line)) for n, line in prose_lines(text)
            if len(line) > limit and not line.lstrip().startswith("|")]


def relative_links(text: str):
    """The link targets that name a file of the repository, without their #fragment."""
    out = []
    for _, line in prose_lines(text):
        line = re.sub(r"`[^`]*`", "", line)  # inline code is not a link
        for target in LINK.findall(line):
            if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#"):
                continue  # http:, mailto: ... and anchors in the same page
            out.append(target.split("#", 1)[0])
    return out


def missing_targets(path: Path):
    return [t for t in relative_links(path.read_text(encoding="utf-8"))
            if not (path.parent / t).exists()]


def test_the_readme_is_at_most_200_lines():
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines; move detail to docs/"


def test_the_docs_exist():
    names = {p.name for p in DOCS}
    assert {"method.md", "findings.md", "benchmarks.md", "cli.md"} <= names
    assert (ROOT / "CHANGELOG.md").exists()


@pytest.mark.parametrize("path", [ROOT / "README.md", ROOT / "CHANGELOG.md", *DOCS],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_line_is_longer_than_100_characters_outside_tables_and_code(path):
    long = long_lines(path.read_text(encoding="utf-8"))
    assert not long, f"{path.name}: lines over {MAX_LINE} characters (line, length): {long}"


@pytest.mark.parametrize("path", [ROOT / "README.md", *DOCS],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_points_to_a_file_that_exists(path):
    missing = missing_targets(path)
    assert not missing, f"{path.name}: links to missing files: {missing}"


def test_the_checks_catch_what_they_are_for(tmp_path):
    text = "# t\n\n" + "x" * 101 + "\n| " + "y" * 120 + " |\n```\n" + "z" * 150 + "\n```\n"
    assert long_lines(text) == [(3, 101)]
    page = tmp_path / "page.md"
    page.write_text("[a](page.md) [b](gone.md#part) ![c](img/none.png) [d](https://x.org/y)\n"
                    "[e](#anchor) `[f](inline.md)`\n```\n[g](in-code.md)\n```\n")
    assert missing_targets(page) == ["gone.md", "img/none.png"]


HELP_BLOCK = re.compile(r"```console\n\$ soilstudy (?:([a-z-]+) )?--help\n(.*?)\n```", re.S)


def test_the_command_lines_help_in_the_docs_is_the_installed_ones(monkeypatch):
    # docs/cli.md shows `soilstudy [COMMAND] --help` verbatim: a new option or command must reach it
    from soilstudy import cli

    monkeypatch.setenv("COLUMNS", "80")  # argparse wraps to the terminal's width
    parser = cli.build_parser()
    (commands,) = [a.choices for a in parser._actions if isinstance(a.choices, dict)]
    blocks = HELP_BLOCK.findall((ROOT / "docs" / "cli.md").read_text(encoding="utf-8"))
    assert {name for name, _ in blocks} == {""} | set(commands)  # every command has its block
    for name, shown in blocks:
        now = (commands[name] if name else parser).format_help().rstrip()
        assert shown == now, f"docs/cli.md: the help of `soilstudy {name} --help` is not the current one"
