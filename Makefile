# The two commands a new user needs: `make demo` and `make test`. Both create .venv when it is missing.
PY_SYS ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Each test session gets its own DDS domain so parallel runs never cross (see tests/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: venv ros2cli demo test test-sweep bench lint clean

venv: $(STAMP)

DEPS_STAMP := $(VENV)/.deps
SOURCES := $(shell find tire_start_ros msg_config launch -name '*.py' -o -name '*.yaml' -o -name '*.json' 2>/dev/null)

# Dependencies once; the package itself again whenever a source changes. The install is a real
# (non-editable) one, because only that lays out share/ and lib/ for `ros2 run` (contract §6).
$(DEPS_STAMP): pyproject.toml
	test -x $(PY) || $(PY_SYS) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet '.[ros,dev,fleet]'
	touch $(DEPS_STAMP)

# The numba loops are compiled here, once for the source tree (what pytest imports) and once for
# the installed copy (what the commands import), not by the first processes to need them
# (tire_start_ros/testing/precompile.py; a fresh clone's test workers each compiled them).
$(STAMP): $(DEPS_STAMP) $(SOURCES) $(wildcard scripts/*) setup.cfg setup.py package.xml resource/tire_start_ros
	$(PY) -m pip install --quiet --no-deps --force-reinstall .
	rm -rf build
	OPENBLAS_NUM_THREADS=1 $(PY) -m tire_start_ros.testing.precompile
	cd / && OPENBLAS_NUM_THREADS=1 $(abspath $(PY)) -m tire_start_ros.testing.precompile
	touch $(STAMP)

# The main job: the node's model over the bundled cold-start drive (-30 degC), then the paper, then
# the analysis of the bundled measured bag (its verdict in words and the path of its HTML report).
demo: $(STAMP)
	rm -rf demo_out
	$(VENV)/bin/tire-start replay bags/cold_start_drive --params normal \
	    --out demo_out/cold_start_outputs --plot demo_out/cold_start.png
	$(VENV)/bin/tire-start reproduce --out demo_out/reproduce
	$(VENV)/bin/tire-start diagnose bags/measured_demo --params normal --report demo_out/diagnose \
	    --predictions demo_out/diagnose/predictions.csv

# The real `ros2` command line for tests/test_ros2cli.py, installed from ../shared/tools/ros2cli when
# that is there (it has no wheels). It is set-up, like the venv, so it runs before pytest, not inside
# a test worker (issue 15: in a clean clone it held the first worker for 44 s). Without ../shared it
# prints why, and those tests skip with that message. Not part of `make demo`, which needs only PyPI.
ros2cli: $(STAMP)
	@PYTHONPATH=tests $(PY) -c "from node_helpers import ensure_ros2cli as e; p, how = e(); print('ros2 CLI:', how)"

# Three pytest-xdist workers on the two cores, each with its own DDS domain: the ROS tests spend much
# of their time waiting for discovery and other processes, and a third worker fills that time
# (measured side by side: 3:56 against 4:08 with two; README, Development). The modules whose
# fixtures must be built once (tests/conftest.py, ONE_WORKER_MODULES) stay on one worker
# (--dist loadgroup). BLAS on one thread, as the CLI and the node run it (cli/main.py): with
# several workers its second thread only competes with them (-n 2: 4:08 against 4:26).
# The 15 slowest tests are listed at the end (issue 15: the developer loop; keep an eye on them).
# PYTHONDONTWRITEBYTECODE (set on this machine) is cleared for pytest: with it, each worker rewrote
# the asserts of every test module on every run (collection 9 s of CPU a worker instead of 4.4 s).
test: $(STAMP) ros2cli
	$(VENV)/bin/ruff check tire_start_ros tests bench
	OPENBLAS_NUM_THREADS=1 PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -m "not slow" -n 3 --dist loadgroup \
	    --durations=15

test-sweep: $(STAMP)
	$(PY) -m pytest -q -m slow

bench: $(STAMP)
	$(PY) -m bench.run

lint: $(STAMP)
	$(VENV)/bin/ruff check tire_start_ros tests bench

clean:
	rm -rf $(VENV) demo_out build *.egg-info
