"""The repository is self-contained: no tracked text file refers to a path outside it (notes kept
beside the checkout, the machine's own folders, a relative path that climbs above the root), and
the relative links of README.md and docs/*.md lead to tracked files (and to headings that exist).

The patterns are spelled so that this file does not match them itself."""

from __future__ import annotations

import posixpath
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Tracked files that are not read: generated, and full of names that are not paths.
NOT_READ = {"Cargo.lock"}

#: References that always point outside the repository, whatever the file's place.
OUTSIDE = [
    ("a sibling folder of the checkout", re.compile(r"\.\./shared\b")),
    ("the design notes kept outside the repository", re.compile(r"\bDESIGN\.md\b")),
    ("a folder of the machine", re.compile(r"/work(?=/)")),
]

#: A relative path: one or more `../` (not inside a longer path or a URL) followed by a name.
CLIMB = re.compile(r"(?<![\w./])(?:\.\./)+[\w][\w.-]*(?:/[\w.-]+)*")


def tracked() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.decode().split("\0") if p]


def read_text(path: str) -> str | None:
    """The file's text, or None for a binary (a NUL byte or not UTF-8) or missing file."""
    try:
        data = (ROOT / path).read_bytes()
    except OSError:
        return None
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def outside_references(path: str, text: str) -> list[str]:
    """`path:line: what (the text)` for every reference in `text` to a path outside the
    repository; relative paths are resolved from the file's own folder."""
    folder = posixpath.dirname(path)
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        for what, pattern in OUTSIDE:
            for m in pattern.finditer(line):
                found.append(f"{path}:{number}: {what} ({m.group(0)!r})")
        for m in CLIMB.finditer(line):
            if posixpath.normpath(posixpath.join(folder, m.group(0))).split("/")[0] == "..":
                found.append(f"{path}:{number}: a path above the repository root ({m.group(0)!r})")
    return found


def test_the_matcher_flags_outside_paths_only() -> None:
    dots = ".."
    bad = [
        f"see `{dots}/shared/notes` for the derivation",
        "// " + "DESIGN" + ".md section 2",
        "cargo test in " + "/work" + "/main",
        f"[notes]({dots}/notes.md)",
        f"/// the paper ({dots}/{dots}/papers/one.txt)",
    ]
    for line in bad:
        assert outside_references("README.md", line), line
    assert outside_references("rust/snake_core/src/lib.rs", f"//! ({dots}/{dots}/{dots}/{dots}/x.md)")
    good = [
        "for i in 0..n { x[..i].iter() }",
        "Self { n: 10, ..Default::default() }",
        "from ..scenarios import draw_set",
        "https://example.org/a/../b",
        "the workers (rust/snake_core/src/workers.rs) share the work",
    ]
    for line in good:
        assert not outside_references("README.md", line), line
    assert not outside_references("rust/snake_py/Cargo.toml", f'snake_core = {{ path = "{dots}/snake_core" }}')
    assert not outside_references("rust/snake_core/src/lib.rs", f"//! ({dots}/{dots}/{dots}/README.md)")
    assert not outside_references("docs/model.md", f"![switch]({dots}/docs/figures/switch.png)")


def test_no_tracked_file_refers_to_a_path_outside_the_repository() -> None:
    found = []
    for path in tracked():
        if path in NOT_READ:
            continue
        text = read_text(path)
        if text is not None:
            found.extend(outside_references(path, text))
    assert not found, "references to paths outside the repository:\n" + "\n".join(found)


# ------------------------------------------------------------------------------------------------
# Links of the Markdown docs
# ------------------------------------------------------------------------------------------------

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
CODE_SPAN = re.compile(r"`[^`\n]*`")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)


def slugs(markdown: str) -> set[str]:
    """The anchors GitHub gives the headings: lower case, punctuation dropped, spaces to dashes,
    a repeated one numbered."""
    seen: dict[str, int] = {}
    out = set()
    for m in HEADING.finditer(FENCE.sub("", markdown)):
        text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", m.group(1)).strip().lower()
        slug = re.sub(r"[^\w\- ]", "", text).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def markdown_docs(files: list[str]) -> list[str]:
    return [p for p in files if p == "README.md" or (p.startswith("docs/") and p.endswith(".md"))]


def test_relative_links_of_the_docs_resolve_to_tracked_files() -> None:
    files = tracked()
    known = set(files)
    folders = {posixpath.dirname(p) for p in files}
    folders |= {"/".join(f.split("/")[:i]) for f in list(folders) for i in range(1, f.count("/") + 1)}
    docs = markdown_docs(files)
    assert "README.md" in docs
    broken = []
    for doc in docs:
        text = (ROOT / doc).read_text()
        prose = CODE_SPAN.sub("", FENCE.sub("", text))
        for m in LINK.finditer(prose):
            target = m.group(1)
            if re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", target):
                continue  # a URL
            path, _, anchor = target.partition("#")
            resolved = posixpath.normpath(posixpath.join(posixpath.dirname(doc), path)) if path else doc
            if resolved not in known and resolved.rstrip("/") not in folders:
                broken.append(f"{doc}: {target} ({resolved} is not a tracked file)")
            elif anchor and resolved.endswith(".md") and anchor not in slugs((ROOT / resolved).read_text()):
                broken.append(f"{doc}: {target} (no heading #{anchor} in {resolved})")
    assert not broken, "broken links:\n" + "\n".join(broken)
