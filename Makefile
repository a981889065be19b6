# Two commands: `make demo` and `make test`. Both create .venv with pinned versions first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.contour_net-installed
COLCON := .venv-colcon
COLCON_STAMP := $(COLCON)/.installed

.PHONY: demo test test-quick test-stress bench clean venv

venv: $(STAMP)

$(STAMP): requirements.txt constraints.txt setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	@echo "installing pinned dependencies into $(VENV) (log: $(VENV)/install.log)"
	$(PY) -m pip install --quiet --no-warn-script-location -r requirements.txt -c constraints.txt \
		> $(VENV)/install.log 2>&1 || { cat $(VENV)/install.log; exit 1; }
	$(PY) -m pip install --quiet --no-warn-script-location --no-deps --no-build-isolation -e . \
		>> $(VENV)/install.log 2>&1 || { cat $(VENV)/install.log; exit 1; }
	@# setup.cfg puts executables in lib/contour_net (where `ros2 run` looks); link them into bin.
	for exe in $(VENV)/lib/contour_net/*; do ln -sf "../lib/contour_net/$$(basename $$exe)" $(VENV)/bin/; done
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m contour_net demo

# colcon in a venv of its own, as a ROS user builds the package (test/test_colcon_build.py)
$(COLCON_STAMP): requirements-colcon.txt
	$(PYTHON) -m venv $(COLCON)
	$(COLCON)/bin/python -m pip install --quiet -r requirements-colcon.txt > $(COLCON)/install.log 2>&1 \
		|| { cat $(COLCON)/install.log; exit 1; }
	touch $(COLCON_STAMP)

# two workers (pytest-xdist): the suite mostly waits, so both cores halve its time
test: $(STAMP) $(COLCON_STAMP)
	$(PY) -m pytest -q -n 2 --durations=15

# The inner loop: the core, recognition and one in-process node test, under a minute (the tests
# marked slow, in test/conftest.py's SLOW_MODULES, are left out; `make test` runs everything).
test-quick: $(STAMP)
	$(PY) -m pytest -q -m 'not slow' -p no:cacheprovider

# The suite as CI's loaded machine runs it: two CPU-hogging processes beside it, RUNS times in a
# row (default 1), stopping at the first failure. `make test-stress RUNS=5` is issue 11's check.
RUNS ?= 1
test-stress: $(STAMP) $(COLCON_STAMP)
	@$(PY) -c 'while True: pass' & a=$$!; $(PY) -c 'while True: pass' & b=$$!; \
	trap 'kill $$a $$b 2>/dev/null' EXIT INT TERM; \
	for run in $$(seq 1 $(RUNS)); do \
		echo "test-stress: run $$run of $(RUNS), two busy loops beside it"; \
		$(PY) -m pytest -q -n 2 --durations=15 -p no:cacheprovider || exit 1; \
	done

bench: $(STAMP)
	$(PY) bench/bench_batch_2d.py
	$(PY) bench/bench_world_3d.py
	$(PY) bench/bench_ros_latency.py
	$(PY) bench/bench_lockstep.py
	$(PY) bench/bench_bag.py

clean:
	rm -rf $(VENV) $(COLCON) build *.egg-info
