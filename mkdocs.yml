# The documentation site: `make docs` (mkdocs build --strict) writes it into site/.
# tests/unit/test_docs.py builds it the same way into a temporary directory.
site_name: safex
site_description: Distributed experiment platform for constrained (safe) reinforcement learning
docs_dir: docs
site_dir: site
theme:
  name: readthedocs            # built into mkdocs: no theme package
# A page is site/PAGE.html, one level below the checkout's root when built there, so a page's
# links to repository files (inline HTML, <a href="../PATH">: mkdocs cannot link out of
# docs/ and leaves raw HTML unchecked) lead to the file; tests/unit/test_docs.py checks them.
use_directory_urls: false
# Under --strict every warning fails the build: a broken link between pages, a link to a
# missing anchor, a page left out of the nav.
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - toc:
      permalink: false
  - tables
  - fenced_code
nav:
  - Home: index.md
  - Environments: envs.md
  - Algorithms: algorithms.md
  - Sweeps: sweeps.md
  - Evaluation: evaluation.md
  - Fidelity: fidelity.md
  - Results: results.md
  - Testing: testing.md
  - Architecture: architecture.md
