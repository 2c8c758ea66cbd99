"""The README and the docs/ guide stay true: links resolve, commands parse, the quick start is CI's.

These read the documents as text and the command line as its argparse parser; nothing is run.
"""

from __future__ import annotations

import argparse
import re
import shlex
import tomllib
from pathlib import Path

import pytest

from ftpgcs.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [README, *DOCS]
README_MAX_LINES = 200
INSTALL_AND_RUN = "python3 -m pip install -e . && ftpgcs demo"
INSTALL_AND_TEST = "python3 -m pip install -e '.[test]' && python3 -m pytest -q"

_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_CODE_SPAN = re.compile(r"`[^`]*`")
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", re.MULTILINE | re.DOTALL)
_SHELLS = {"sh", "bash", "shell", "console"}
_SEPARATORS = {"&&", "||", ";", "|", "&"}


def _page_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


def _prose(text: str) -> str:
    """The page without its fenced blocks and code spans, where a bracket is code, not a link."""
    return _CODE_SPAN.sub("code", _FENCE.sub("", text))


def _links(path: Path) -> list[str]:
    return _LINK.findall(_prose(path.read_text(encoding="utf-8")))


def _slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces to '-'."""
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    headings = re.findall(r"^#{1,6} (.+)$", _FENCE.sub("", path.read_text(encoding="utf-8")), re.M)
    return {_slug(h) for h in headings}


def _shell_blocks(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    return [body for lang, body in _FENCE.findall(text) if lang in _SHELLS]


def _commands(block: str) -> list[list[str]]:
    """Each simple command of a shell block, as words (comments and separators dropped)."""
    commands: list[list[str]] = []
    for line in block.splitlines():
        current: list[str] = []
        for word in shlex.split(line, comments=True):
            if word in _SEPARATORS:
                if current:
                    commands.append(current)
                current = []
            else:
                current.append(word)
        if current:
            commands.append(current)
    return commands


def _ftpgcs_commands() -> list[tuple[str, list[str]]]:
    return [
        (_page_id(page), words[1:])
        for page in PAGES
        for block in _shell_blocks(page)
        for words in _commands(block)
        if words[0] == "ftpgcs"
    ]


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_the_guide_has_its_pages() -> None:
    names = {p.name for p in DOCS}
    assert {
        "scenarios.md",
        "planning.md",
        "default-planner.md",
        "missions.md",
        "link.md",
        "replanning.md",
        "signing.md",
        "sitl.md",
        "benchmarks.md",
        "layout.md",
    } <= names


def test_the_readme_is_a_short_front_page() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) < README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_the_readme_links_every_docs_page() -> None:
    linked = {(README.parent / link.split("#")[0]).resolve() for link in _links(README)}
    missing = [_page_id(p) for p in DOCS if p.resolve() not in linked]
    assert not missing, f"docs pages the README does not link: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_relative_link_points_at_a_file_that_exists(page: Path) -> None:
    broken = []
    for link in _links(page):
        if re.match(r"^[a-z]+:", link):  # http:, https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        path = (page.parent / target).resolve() if target else page
        if not path.exists():
            broken.append(f"{link} (no file {path})")
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(f"{link} (no heading #{anchor} in {path.name})")
    assert not broken, f"{_page_id(page)}: broken links: {broken}"


def test_the_picture_is_small() -> None:
    images = [
        (README.parent / link).resolve()
        for link in _links(README)
        if link.lower().endswith((".png", ".jpg", ".svg"))
    ]
    assert images, "the README shows no picture"
    for image in images:
        assert image.stat().st_size < 300_000, f"{image.name} is {image.stat().st_size} bytes"


def test_the_readme_shows_the_two_quick_start_commands() -> None:
    lines = {line.strip() for block in _shell_blocks(README) for line in block.splitlines()}
    assert INSTALL_AND_RUN in lines
    assert INSTALL_AND_TEST in lines


def test_the_test_command_is_the_one_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    install, test = (part.strip() for part in INSTALL_AND_TEST.split("&&"))
    ci_installs = [line for line in ci if line.startswith("python3 -m pip install")]
    assert ci_installs and all("-e '.[test]'" in line for line in ci_installs)
    assert install.endswith("-e '.[test]'")
    assert [line.strip() for line in ci if line.strip().startswith("python3 -m pytest")] == [test]


def test_the_run_command_is_the_entry_point_pyproject_declares() -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    script, subcommand = INSTALL_AND_RUN.split("&&")[1].split()
    assert pyproject["project"]["scripts"][script] == "ftpgcs.cli:main"
    assert subcommand in _subcommands(build_parser())


def test_the_docs_show_every_command() -> None:
    shown = {words[0] for _, words in _ftpgcs_commands() if words}
    missing = sorted(set(_subcommands(build_parser())) - shown)
    assert not missing, f"commands no shell block of the docs shows: {missing}"


@pytest.mark.parametrize(
    ("page", "words"), _ftpgcs_commands(), ids=lambda v: v if isinstance(v, str) else " ".join(v)
)
def test_every_command_the_docs_show_parses(page: str, words: list[str]) -> None:
    parser = build_parser()
    commands = _subcommands(parser)
    assert words and words[0] in commands, f"{page}: `ftpgcs {words[0]}` is no ftpgcs command"
    if words[0] == "bench":
        assert len(words) > 1 and words[1] in _subcommands(commands["bench"]), (
            f"{page}: `ftpgcs {' '.join(words[:2])}` is no bench command"
        )
    try:
        parser.parse_args(words)
    except SystemExit as exit_:
        pytest.fail(f"{page}: `ftpgcs {' '.join(words)}` does not parse (exit {exit_.code})")
    for word in words:
        if word.endswith(".toml"):
            assert (ROOT / word).is_file(), f"{page}: {word} is not in the repository"


def _named_paths(page: Path) -> list[str]:
    """Paths the page names in code spans: `planning/vrp.py`, `ftpgcs/autopilots/`, `tests/x.py`."""
    text = _FENCE.sub("", page.read_text(encoding="utf-8"))
    spans = re.findall(r"`([^`\s]+)`", text)
    return [s for s in spans if "/" in s and re.fullmatch(r"[\w.*/-]+(\.py|/)", s)]


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_module_path_the_docs_name_exists(page: Path) -> None:
    missing = [
        name
        for name in _named_paths(page)
        if not any(any(base.glob(name.rstrip("/"))) for base in (ROOT, ROOT / "ftpgcs"))
    ]
    assert not missing, f"{_page_id(page)} names paths that do not exist: {missing}"
