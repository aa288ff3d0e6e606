# Set-up and entry points. Every target that runs code depends on `venv`, so `make demo` and
# `make test` work on a fresh clone.
PYTHON ?= python3.11
VENV := $(CURDIR)/.venv
STAMP := $(VENV)/.installed
PKG_STAMP := $(VENV)/.package
SOURCES := setup.py setup.cfg package.xml $(shell find bomp_core bomp_ros sim config launch -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.pgm' \) 2>/dev/null)
# ament_index_python (and rclpy's middleware lookup) find the ROS wheels through the venv prefix.
RUN := env AMENT_PREFIX_PATH=$(VENV) $(VENV)/bin/python

.PHONY: venv test test-fast demo demo-map bench clean

venv: $(PKG_STAMP)

$(STAMP): requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $(STAMP)

# A regular (non-editable) install, so that console scripts land in .venv/bin and the ament
# index marker in .venv/share; it is redone whenever a source file changes.
$(PKG_STAMP): $(STAMP) $(SOURCES)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	rm -rf build bomp_ros.egg-info
	touch $(PKG_STAMP)

# The whole suite (what .ci/run calls); test-fast only the unit tests (markers: tests/conftest.py).
# The tests without DDS on two pytest-xdist workers, a test module to each; then the DDS tests
# (`ros`, the simulator episodes among them) in one process: the other worker's load delays a
# robot that drives at its real speed (docs/decisions.md, "The suite on two workers").
test: venv
	$(RUN) -m pytest -q -n 2 --dist loadfile -m "not ros" tests
	$(RUN) -m pytest -q -m ros tests

test-fast: venv
	$(RUN) -m pytest -q -n 2 --dist loadfile -m unit --durations=5 tests

demo: venv
	$(RUN) -m sim.demo --out out

# Plan across the sample SLAM-style map (bomp_core/maps/room.yaml) and draw it.
demo-map: venv
	mkdir -p out
	$(VENV)/bin/bomp plan bomp_core/scenarios/tb3_room.yaml -o out/room.json --verbose
	$(VENV)/bin/bomp plot out/room.json --scenario bomp_core/scenarios/tb3_room.yaml -o out/room.png

bench: venv
	$(VENV)/bin/bomp bench --cases paper

clean:
	rm -rf $(VENV) out build install log
