"""The install-time warm-up (testing/precompile.py, run by ``make venv``) reaches every compiled
function, so no later process compiles one: each ``numba.njit`` entry point of the package (one that
Python calls; the others are compiled into it) has a signature after :func:`precompile` alone, in a
process that had none."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_PROBE = r"""
import importlib, inspect, json, pathlib, re
import numba
import tire_start_ros
root = pathlib.Path(tire_start_ros.__file__).parent
names = [".".join(("tire_start_ros", *f.relative_to(root).with_suffix("").parts))
         for f in sorted(root.rglob("*.py")) if "@numba.njit" in f.read_text()]
mods = [importlib.import_module(n) for n in names]
jitted = {f"{m.__name__}.{k}": v for m in mods for k, v in vars(m).items()
          if isinstance(v, numba.core.registry.CPUDispatcher) and v.__module__ == m.__name__}
# Entry points: the compiled functions no other compiled function calls (the callees are compiled
# into their callers; loaded from the cache, a callee's own dispatcher stays empty).
src = {k: inspect.getsource(v.py_func) for k, v in jitted.items()}
entries = {k: v for k, v in jitted.items() if not any(
    re.search(rf"\b{k.rsplit('.', 1)[1]}\(", s.split(":", 1)[1]) for o, s in src.items() if o != k)}
before = sorted(k for k, v in jitted.items() if v.signatures)
from tire_start_ros.testing.precompile import precompile
done = precompile()
print(json.dumps({"done": done, "before": before, "entries": sorted(entries), "modules": names,
                  "missing": sorted(k for k, v in entries.items() if not v.signatures)}))
"""


def test_the_warm_up_reaches_every_compiled_function():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-c", _PROBE], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(doc["done"]) == 11, doc["done"]  # every effect of the library, none unavailable
    assert len(doc["modules"]) == 3, doc["modules"]  # the loop, the modal filters, the truth's RK4
    assert {"run", "modal_filter", "segmented_modal_filter", "_rk4_loop"} <= {
        e.rsplit(".", 1)[1] for e in doc["entries"]}, doc["entries"]
    assert doc["before"] == [], doc["before"]  # nothing compiled by the imports alone
    assert doc["missing"] == [], f"compiled by no effect of the warm-up: {doc['missing']}"
