"""``./scanner check``: the checks CI runs before the tests, lint (ruff) and types (mypy).

Both read their configuration from the checkout (``ruff.toml``, ``mypy.ini``: the rule set and
what is checked are stated there) and run from the project's environment, pinned in
``requirements.lock``. Exit 0 when both are clean, 1 when either reports a finding.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

CHECKS: dict[str, list[str]] = {
    "ruff": [str(Path(sys.executable).with_name("ruff")), "check", "."],
    "mypy": [sys.executable, "-m", "mypy"],
}


def main(argv: list[str] | None = None) -> int:
    args = list(argv or [])
    if args and args[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    unknown = [a for a in args if a not in CHECKS]
    if unknown:
        print(f"scanner check: unknown check {unknown[0]!r}; choose from {', '.join(CHECKS)} (default: both)",
              file=sys.stderr)
        return 2
    root = Path(os.environ.get("SCANNER_ROOT", "."))
    failed = []
    for name in args or list(CHECKS):
        print(f"scanner check: {name}", file=sys.stderr, flush=True)
        if subprocess.run(CHECKS[name], cwd=root).returncode != 0:
            failed.append(name)
    if failed:
        print(f"scanner check: {' and '.join(failed)} reported findings", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
