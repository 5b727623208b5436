"""``./scanner test``: the whole pytest suite in tests/, in the set-up environment."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

NO_TESTS_COLLECTED = 5


def repo_root() -> Path:
    """The checkout that ``./scanner`` runs from (it exports SCANNER_ROOT)."""
    root = os.environ.get("SCANNER_ROOT")
    if not root:
        raise SystemExit("scanner test: SCANNER_ROOT is not set; run it as ./scanner test")
    return Path(root)


def main(argv: list[str] | None = None) -> int:
    args = list(argv or [])
    tests = repo_root() / "tests"
    if not any(not a.startswith("-") for a in args):
        args.append(str(tests))
    code = pytest.main(["-p", "no:cacheprovider", "--rootdir", str(tests.parent), *args])
    # An empty suite is not a failure of the set-up.
    return 0 if code == NO_TESTS_COLLECTED else int(code)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
