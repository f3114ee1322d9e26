# armvision: two commands on a fresh machine.
#   make run    creates .venv, installs armvision, runs the whole coursework into results/
#   make test   the same environment, then lint, types and the test suite (what CI runs);
#               it also sets up Debian's ROS 1 and .venv-ros and runs the ROS tests there.
#               .venv gets the optional extras too (cluster: Ray, for armvision sweep;
#               rerun: the Rerun SDK, for --rerun), so their tests run for real;
#               .venv-ros gets the rerun extra (the estimator node's --rerun), not Ray

VENV    ?= .venv
PYTHON  ?= python3
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
EXTRAS_STAMP := $(VENV)/.extras-installed
OUT     ?= results
# Debian packages for offscreen OpenGL (MUJOCO_GL=egl with Mesa's llvmpipe), and for the
# tests only, headless Chromium (the report is opened in it).
GL_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri
TEST_PKGS := chromium
# The ROS bridge (docs/ros.md): rospy imports only under Debian's own Python, so its
# venv is made from /usr/bin/python3 with the system's site-packages (rospy, messages).
ROS_VENV   ?= .venv-ros
ROS_PY     := $(ROS_VENV)/bin/python
ROS_STAMP  := $(ROS_VENV)/.installed
SYS_PYTHON := /usr/bin/python3
ROS_PKGS   := ros-core python3-rospy python3-std-msgs python3-sensor-msgs \
              python3-geometry-msgs python3-message-filters python3-rosbag python3-rostopic \
              python3-venv
ROS_CHECK  := import rospy, message_filters, rosbag, sensor_msgs.msg, geometry_msgs.msg

export MUJOCO_GL ?= egl

.PHONY: run test test-fast setup system-deps test-deps ros-setup ros-deps ros-test clean

run: $(STAMP)
	$(VENV)/bin/armvision run --out $(OUT)

test: $(STAMP) $(EXTRAS_STAMP) test-deps $(ROS_STAMP)
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m ruff format --check src tests benchmarks examples
	$(PY) -m mypy
	ARMVISION_REQUIRE_CHROMIUM=1 ARMVISION_REQUIRE_RAY=1 ARMVISION_REQUIRE_RERUN=1 $(PY) -m pytest -q
	ARMVISION_REQUIRE_RERUN=1 $(ROS_PY) -m pytest -q tests/ros

# The fast tier, for the daily loop: everything not marked slow (no whole task runs, no
# live ROS system), docstring examples included.
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# The ROS tests alone (they start their own roscore on loopback).
ros-test: $(ROS_STAMP)
	$(ROS_PY) -m pytest -q tests/ros

setup: $(STAMP)

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# The optional extras (Ray for armvision sweep, the Rerun SDK for --rerun) for their
# tests; `make run` needs neither.
$(EXTRAS_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,cluster,rerun]'
	touch $@

# Installs the GL libraries with apt-get when they are missing (needs root or sudo).
system-deps:
	@if ! ldconfig -p | grep -q 'libEGL_mesa.so.0'; then \
		echo "installing $(GL_PKGS) for offscreen rendering"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq $(GL_PKGS); \
	fi

test-deps:
	@if ! command -v chromium >/dev/null; then \
		echo "installing $(TEST_PKGS) for the report tests"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq $(TEST_PKGS); \
	fi

ros-setup: $(ROS_STAMP)

$(ROS_STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps ros-deps
	$(SYS_PYTHON) -m venv --system-site-packages $(ROS_VENV)
	$(ROS_PY) -m pip install --quiet --upgrade pip
	$(ROS_PY) -m pip install --quiet -e '.[dev,rerun]'
	touch $@

# Installs Debian's ROS 1 packages with apt-get when rospy or roscore is missing.
ros-deps:
	@if ! { [ -x $(SYS_PYTHON) ] && $(SYS_PYTHON) -c '$(ROS_CHECK)' 2>/dev/null \
		&& command -v roscore >/dev/null && $(SYS_PYTHON) -c 'import venv, ensurepip'; }; then \
		echo "installing Debian's ROS 1 packages: $(ROS_PKGS)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq $(ROS_PKGS); \
	fi

clean:
	rm -rf $(VENV) $(ROS_VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
