"""Every Python example of README.md and docs/*.md runs, each in a fresh interpreter.

The ```python blocks are extracted from the Markdown and run one by one in a subprocess from the
repository root, as a reader would paste them. An HTML comment on the line right before a block's
fence changes how it runs:

- ``<!-- no-test: REASON -->``: not run (a deliberately partial block; the reason is required);
- ``<!-- test-replace: OLD => NEW -->``: run with the text OLD replaced by NEW (small overrides for
  long runs, or a scratch folder instead of a tracked file: ``{tmp}`` in NEW is the test's
  temporary folder); several such lines may precede one block, and OLD must occur in it;
- ``<!-- slow-test -->``: run only with the slow tests (``pytest -m slow``).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Seconds one example may take before it counts as failed.
TIMEOUT_S = 300

_FENCE = re.compile(r"^```python\s*$")
_NO_TEST = re.compile(r"^<!--\s*no-test:\s*(?P<reason>\S.*?)\s*-->$")
_REPLACE = re.compile(r"^<!--\s*test-replace:\s*(?P<old>.+?)\s*=>\s*(?P<new>.*?)\s*-->$")
_SLOW = re.compile(r"^<!--\s*slow-test\s*-->$")
_DIRECTIVE = re.compile(r"^<!--\s*(no-test|test-replace|slow-test)\b")


@dataclass
class Example:
    """One ```python block of a Markdown file and the directives written before it."""

    name: str  # file:line of the opening fence
    code: str = ""
    skip_reason: str | None = None
    replacements: list[tuple[str, str]] = field(default_factory=list)
    slow: bool = False


def _directives(lines: list[str], fence: int, label: str) -> Example:
    """The directives on the comment lines right above the fence at index ``fence``."""
    example = Example(name=f"{label}:{fence + 1}")
    i = fence - 1
    while i >= 0 and _DIRECTIVE.match(lines[i].strip()):
        text = lines[i].strip()
        if m := _NO_TEST.match(text):
            example.skip_reason = m["reason"]
        elif m := _REPLACE.match(text):
            example.replacements.insert(0, (m["old"], m["new"]))
        elif _SLOW.match(text):
            example.slow = True
        else:
            raise ValueError(
                f"{label}:{i + 1}: malformed directive {text!r}; write "
                "'<!-- no-test: REASON -->', '<!-- test-replace: OLD => NEW -->' or "
                "'<!-- slow-test -->'"
            )
        i -= 1
    return example


def extract_examples(path: Path, root: Path = ROOT) -> list[Example]:
    """The ```python blocks of one Markdown file, in order, named relative to ``root``."""
    label = str(path.relative_to(root))
    lines = path.read_text(encoding="utf-8").splitlines()
    examples = []
    i = 0
    while i < len(lines):
        if _FENCE.match(lines[i].strip()):
            example = _directives(lines, i, label)
            end = i + 1
            while end < len(lines) and lines[end].strip() != "```":
                end += 1
            if end == len(lines):
                raise ValueError(f"{example.name}: the ```python block is never closed")
            example.code = "\n".join(lines[i + 1 : end]) + "\n"
            examples.append(example)
            i = end
        i += 1
    return examples


EXAMPLES = [example for path in DOCS for example in extract_examples(path)]


def _param(example: Example) -> object:
    marks = [pytest.mark.slow] if example.slow else []
    return pytest.param(example, id=example.name, marks=marks)


def test_the_docs_have_examples() -> None:
    assert len(EXAMPLES) >= 6, [e.name for e in EXAMPLES]
    skipped = [e.name for e in EXAMPLES if e.skip_reason]
    assert len(skipped) <= 2, f"keep no-test exemptions few: {skipped}"


def test_extraction_reads_directives(tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(
        "text\n```python\nprint(1)\n```\n"
        "<!-- slow-test -->\n<!-- test-replace: 800 => 8 -->\n```python\nrun(800)\n```\n"
        "<!-- no-test: a fragment -->\n```python\nx.y\n```\n```bash\nls\n```\n",
        encoding="utf-8",
    )
    first, second, third = extract_examples(doc, root=tmp_path)
    assert (first.name, first.code, first.slow, first.skip_reason) == (
        "doc.md:2",
        "print(1)\n",
        False,
        None,
    )
    assert second.slow and second.replacements == [("800", "8")] and second.code == "run(800)\n"
    assert third.skip_reason == "a fragment"


@pytest.mark.parametrize("example", [_param(e) for e in EXAMPLES])
def test_doc_example_runs(example: Example, tmp_path: Path) -> None:
    if example.skip_reason:
        pytest.skip(f"marked no-test: {example.skip_reason}")
    code = example.code
    for old, new in example.replacements:
        assert old in code, f"{example.name}: test-replace text {old!r} is not in the block"
        code = code.replace(old, new.replace("{tmp}", str(tmp_path)))
    env = {**os.environ, "MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "dummy", "PYTHONHASHSEED": "0"}
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, f"{example.name} failed:\n{code}\n{proc.stderr[-3000:]}"
