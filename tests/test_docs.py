"""The product describes itself as it is: no history narrative, docs within their size, and
every relative link resolving.

History (what was tried, in which order, what a table was before) belongs to CHANGELOG.md and
git; README.md, docs/, study files, benchmarks, the docstrings and comments of the packages
and ``fourcnet run --help`` say what a thing is and does. Each failure lists ``file:line``.
"""

from __future__ import annotations

import ast
import io
import re
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 200
DOCS_MAX_LINES = 1800  # eight guides (results, training, extending, architecture, bridge,
#                       reliability, worlds, viewer) and the envs page
PACKAGES = ("testbed", "planner", "predictor", "experiments", "examples")

NARRATIVE = [
    re.compile(r"\bsessions? ?\d", re.IGNORECASE),  # "session 12", "sessions 7-21", "session12"
    re.compile(r"\bround \d+\b(?!-\d)", re.IGNORECASE),  # numbered rounds of work
    re.compile(r"\bissue #?\d+", re.IGNORECASE),  # tracker issue numbers
    re.compile(r"(?<![\w&/])#\d{1,3}\b"),  # "#12" in prose (not a heading, colour or anchor)
    re.compile(r"(?:^|\s)I (?:measured|ran|report|found|trained)\b"),  # first person
    re.compile(r"\bwe (?:measured|found|ran)\b", re.IGNORECASE),
    re.compile(r"\bthe default (?:up to|until|before|since)\b", re.IGNORECASE),
]


def narrative(text: str) -> str | None:
    """Return the first narrative phrase in ``text``, or None."""
    for pattern in NARRATIVE:
        m = pattern.search(text)
        if m:
            return m.group(0).strip()
    return None


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def _text_hits(path: Path) -> list[str]:
    """Return ``file:line: phrase`` for every narrative line of a text file."""
    hits = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        phrase = narrative(line)
        if phrase:
            hits.append(f"{_rel(path)}:{n}: {phrase!r} in {line.strip()[:100]!r}")
    return hits


def _prose_of_python(source: str) -> list[tuple[int, str]]:
    """Return ``(line, text)`` for every comment and every docstring of ``source``: module,
    class and function docstrings and the string statements that document fields."""
    out: list[tuple[int, str]] = []
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            out.append((tok.start[0], tok.string))
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            for k, line in enumerate(node.value.value.splitlines()):
                out.append((node.lineno + k, line))
    return out


def _python_hits(path: Path) -> list[str]:
    """Return ``file:line: phrase`` for every narrative comment or docstring line."""
    hits = []
    for n, line in _prose_of_python(path.read_text(encoding="utf-8")):
        phrase = narrative(line)
        if phrase:
            hits.append(f"{_rel(path)}:{n}: {phrase!r} in {line.strip()[:100]!r}")
    return hits


def _markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _report(hits: list[str]) -> str:
    return f"{len(hits)} narrative line(s); say what it is, history goes to CHANGELOG.md:\n" + (
        "\n".join(hits)
    )


def test_narrative_patterns_catch_history_and_spare_descriptions() -> None:
    for text in ("Session 22: the table", "since session 15", "sessions 7-21", "issue 10",
                 "see #12.", "I measured 3 ms", "we found that", "the default up to 14",
                 "round 3 of tuning"):
        assert narrative(text), text
    for text in ("## Results", "colour #1f77b4", "a Zenoh session id", "[x](#table-ii)",
                 "the default is 0.5 m", "exchange rounds", "I = mean over the disc",
                 "round 8-9-gons"):
        assert narrative(text) is None, text


def test_no_history_narrative_in_readme_and_docs() -> None:
    hits = [h for path in _markdown_files() for h in _text_hits(path)]
    assert not hits, _report(hits)


def test_no_history_narrative_in_study_files() -> None:
    hits = [h for path in sorted((ROOT / "runs").rglob("*.toml")) for h in _text_hits(path)
            if "/out/" not in str(path)]
    assert not hits, _report(hits)


def test_no_history_narrative_in_benchmarks() -> None:
    hits = [h for path in sorted((ROOT / "benchmarks").glob("*.py")) for h in _text_hits(path)]
    assert not hits, _report(hits)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_history_narrative_in_docstrings_and_comments(package: str) -> None:
    folder = ROOT / package
    if not folder.is_dir():
        pytest.skip(f"no {package}/ in this checkout")
    hits = [h for path in sorted(folder.rglob("*.py")) for h in _python_hits(path)]
    assert not hits, _report(hits)


def test_fourcnet_run_help_has_no_narrative() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "testbed.cli", "run", "--help"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    hits = [f"fourcnet run --help:{n}: {narrative(line)!r} in {line.strip()[:100]!r}"
            for n, line in enumerate(proc.stdout.splitlines(), 1) if narrative(line)]
    assert not hits, _report(hits)


def test_readme_and_docs_stay_within_their_size() -> None:
    readme = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert readme <= README_MAX_LINES, f"README.md has {readme} lines (at most {README_MAX_LINES})"
    sizes = {_rel(p): len(p.read_text(encoding="utf-8").splitlines())
             for p in sorted((ROOT / "docs").rglob("*.md"))}
    total = sum(sizes.values())
    assert total <= DOCS_MAX_LINES, (
        f"docs/ Markdown has {total} lines (at most {DOCS_MAX_LINES}): {sizes}"
    )


LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def test_every_relative_link_in_readme_and_docs_exists() -> None:
    missing = []
    for path in _markdown_files():
        in_code = False
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if line.lstrip().startswith("```"):
                in_code = not in_code
            if in_code:
                continue
            for target in LINK.findall(line):
                if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                    continue  # a URL (https:, mailto:) or an anchor in the same page
                file = target.split("#", 1)[0]
                if not (path.parent / file).exists():
                    missing.append(f"{_rel(path)}:{n}: {target}")
    assert not missing, "links to files that do not exist:\n" + "\n".join(missing)
