"""The kernels' decorator (``core._jit.jit``): compiled cold, then loaded from numba's cache lean.

Loading a cached kernel must give the same compiled code, so the same values bit for bit, as the
process that compiled it, and must not load numba's compiler registries (what loading saves at
every start-up); a kernel that allocates arrays (numba's runtime) and one calling another kernel
load as well as a scalar one. Each side runs in a fresh interpreter over a private cache directory.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

KERNELS = '''
import numpy as np
from scan_nodes.core._jit import jit

@jit
def scaled(x, k):
    return x * k + 0.1

@jit
def table(n, x):
    out = np.empty(n)  # allocated by numba's runtime (NRT), returned to Python
    for i in range(n):
        out[i] = scaled(x, float(i)) / 3.0
    return out
'''

PROBE = '''
import json, sys
sys.path.insert(0, sys.argv[1])
import kernels
values = [kernels.scaled(0.7, 3.0).hex()] + [v.hex() for v in kernels.table(5, 0.3)]
stats = {name: [getattr(kernels, name).stats.cache_hits.total(), getattr(kernels, name).stats.cache_misses.total()]
         for name in ("scaled", "table")}
# Modules only numba's full target refresh imports (linear algebra, typed containers, polynomials).
registries = ("numba.np.linalg", "numba.typed.listobject", "numba.np.polynomial.polynomial_core")
print(json.dumps({"values": values, "stats": stats, "registries_loaded": [m for m in registries if m in sys.modules]}))
'''


def _probe(module_dir: Path, cache_dir: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    run = subprocess.run([sys.executable, "-c", PROBE, str(module_dir)], capture_output=True, text=True, env=env,
                         timeout=600)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_a_kernel_compiled_cold_loads_warm_with_the_same_values(tmp_path: Path) -> None:
    (tmp_path / "kernels.py").write_text(KERNELS)
    cache = tmp_path / "cache"
    cold = _probe(tmp_path, cache)
    assert cold["stats"] == {"scaled": [0, 1], "table": [0, 1]}, cold  # compiled: nothing was cached
    assert len(cold["registries_loaded"]) == 3  # compiling needs numba's typing and lowering of everything
    assert any(cache.rglob("*.nbc")), "the cold run saved nothing to the cache"
    warm = _probe(tmp_path, cache)
    assert warm["stats"] == {"scaled": [1, 0], "table": [1, 0]}, warm  # loaded, not compiled
    assert warm["values"] == cold["values"]  # bit for bit (float.hex)
    assert warm["registries_loaded"] == []  # the lean load: no compiler registries


def test_the_values_are_those_of_the_python_functions(tmp_path: Path) -> None:
    # The compiled kernels compute what their Python source says (to the last bit here: the same
    # IEEE operations in the same order), so the probe above compares real results.
    (tmp_path / "kernels.py").write_text(KERNELS)
    found = _probe(tmp_path, tmp_path / "cache")
    expected = [(0.7 * 3.0 + 0.1).hex()] + [((0.3 * i + 0.1) / 3.0).hex() for i in range(5)]
    assert found["values"] == expected


COVERAGE_PROBE = '''
import json, sys
if sys.argv[1] == "measuring":
    import coverage  # what a coverage measurement has imported before the program's modules
import scan_nodes.core._jit
from numba.misc import coverage_support
blocked_after = sys.modules.get("coverage", "absent") is None
import coverage  # importable again afterwards
print(json.dumps({"numba_reports_coverage": coverage_support.coverage_available, "blocked_after": blocked_after}))
'''


def test_numba_loads_coverage_only_when_a_measurement_may_be_running() -> None:
    found = {}
    for case in ("plain", "measuring"):
        run = subprocess.run([sys.executable, "-c", COVERAGE_PROBE, case], capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        found[case] = json.loads(run.stdout.strip().splitlines()[-1])
    assert found["plain"] == {"numba_reports_coverage": False, "blocked_after": False}
    assert found["measuring"] == {"numba_reports_coverage": True, "blocked_after": False}
