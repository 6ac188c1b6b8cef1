"""The product describes itself as it is now: no numbered labels of past work (those belong in
commit messages and CHANGELOG.md), and no reference to a path outside the repository."""
import re
import subprocess

import pytest

from conftest import REPO

# A label of past work followed by its number, as `grep -i -E '\b(session|issue) [0-9]'` finds it.
HISTORY = re.compile(r"\b(session|issue) [0-9]", re.IGNORECASE)
# A clone has no sibling folders: nothing may lead out of it (written so this file does not match).
OUTSIDE = re.compile(r"\.\./shared|shared[/]VALIDATION", re.IGNORECASE)
EXEMPT = {"CHANGELOG.md"}


def tracked_text_files():
    try:
        listing = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True,
                                 text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: no list of tracked files")
    for name in filter(None, listing.split("\0")):
        path = REPO / name
        if name in EXEMPT or not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:        # images and other binary files
            continue
        yield name, data.decode("utf-8", errors="replace")


def offending_lines(pattern):
    found = []
    for name, text in tracked_text_files():
        for number, line in enumerate(text.splitlines(), start=1):
            if pattern.search(line):
                found.append(f"{name}:{number}: {line.strip()[:120]}")
    return found


def test_no_numbered_labels_of_past_work_outside_the_changelog():
    found = offending_lines(HISTORY)
    assert not found, "history belongs in CHANGELOG.md:\n" + "\n".join(found)


def test_no_file_points_outside_the_repository():
    found = offending_lines(OUTSIDE)
    assert not found, "cite docs/validation.md and the published source instead:\n" + "\n".join(found)


LINK = re.compile(r"\]\(([^)\s]+)\)")


def anchors(markdown):
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    found = set()
    for line in markdown.splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            found.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return found


def tracked_paths():
    """Every file git tracks and every folder holding one: a link must lead to something a
    clone has, not to a file that exists only in this working tree (an ignored image)."""
    try:
        listing = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True,
                                 text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: no list of tracked files")
    paths = set()
    for name in filter(None, listing.split("\0")):
        path = (REPO / name).resolve()
        paths.add(path)
        paths.update(path.parents)
    return paths


def test_documentation_links_resolve_inside_the_repository():
    pages = [REPO / "README.md", REPO / "cases" / "README.md", REPO / "bench" / "README.md",
             *sorted((REPO / "docs").glob("*.md"))]
    tracked = tracked_paths()
    broken = []
    for page in pages:
        for target in LINK.findall(page.read_text()):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = target.partition("#")
            resolved = (page.parent / path).resolve() if path else page
            if resolved not in tracked or REPO.resolve() not in (resolved, *resolved.parents):
                broken.append(f"{page.relative_to(REPO)}: {target}")
            elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved.read_text()):
                broken.append(f"{page.relative_to(REPO)}: {target} (no such heading)")
    assert not broken, "\n".join(broken)
