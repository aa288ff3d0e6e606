# Set-up and entry points. Every target that runs code depends on `venv`, so `make demo` and
# `make test` work on a fresh clone.
PYTHON ?= python3.11
VENV := $(CURDIR)/.venv
STAMP := $(VENV)/.installed
# ament_index_python (and rclpy's middleware lookup) find the ROS wheels through the venv prefix.
RUN := env AMENT_PREFIX_PATH=$(VENV) $(VENV)/bin/python

.PHONY: venv test demo bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: venv
	$(RUN) -m pytest -q tests

demo: venv
	$(RUN) -m bomp_ros.demo --out out

bench: venv
	$(VENV)/bin/bomp bench --cases paper

clean:
	rm -rf $(VENV) out build install log
