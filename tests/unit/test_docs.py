"""The documentation builds and its links lead somewhere.

`mkdocs build --strict` (mkdocs.yml) fails on a link between pages that is broken, a missing
anchor or a page left out of the nav. Links that leave `docs/` are inline HTML
(`<a href="../PATH">`, which MkDocs leaves unchecked), and README.md's links are outside the
site altogether: both are checked here against the files of the repository.
"""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys
from urllib.parse import unquote, urlsplit

REPO = pathlib.Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"

FENCED = re.compile(r"^```.*?^```", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
MD_LINK = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HTML_LINK = re.compile(r"""<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']+)["']""", re.I)


def links(path: pathlib.Path) -> list[str]:
    """Every link target of a Markdown file, outside code blocks and code spans."""
    text = INLINE_CODE.sub("", FENCED.sub("", path.read_text(encoding="utf-8")))
    return MD_LINK.findall(text) + HTML_LINK.findall(text)


def relative_file_links(path: pathlib.Path) -> list[tuple[str, pathlib.Path]]:
    """(link, the file it names) for each relative link: no scheme, host or bare anchor."""
    found = []
    for link in links(path):
        parts = urlsplit(link)
        if parts.scheme or parts.netloc or not parts.path:
            continue
        found.append((link, (path.parent / unquote(parts.path)).resolve()))
    return found


def test_site_builds_with_strict(tmp_path: pathlib.Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
         "--site-dir", str(tmp_path / "site")],
        cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stdout}{result.stderr}"
    assert (tmp_path / "site" / "index.html").is_file()


def test_readme_links_name_files_of_the_repository() -> None:
    found = relative_file_links(REPO / "README.md")
    assert found, "README.md has no relative links: the parser is broken"
    missing = [link for link, target in found if not target.exists()]
    assert not missing, f"README.md links to paths that do not exist: {missing}"
    outside = [link for link, target in found if not target.is_relative_to(REPO)]
    assert not outside, f"README.md links out of the repository: {outside}"


def test_docs_links_out_of_docs_name_files_of_the_repository() -> None:
    # Links inside docs/ are mkdocs's to check; those that leave it are checked here.
    bad = []
    for page in sorted(DOCS.rglob("*.md")):
        for link, target in relative_file_links(page):
            if target.is_relative_to(DOCS):
                continue
            if not target.is_relative_to(REPO) or not target.exists():
                bad.append(f"{page.relative_to(REPO)}: {link}")
    assert not bad, f"links from docs/ to paths that do not exist: {bad}"
