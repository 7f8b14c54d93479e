"""`python -m safex` is the same as the `safex` console script."""

from safex.cli import main

raise SystemExit(main())
