# armvision: two commands on a fresh machine.
#   make run    creates .venv, installs armvision, runs the whole coursework into results/
#   make test   the same environment, then lint, types and the test suite (what CI runs)

VENV    ?= .venv
PYTHON  ?= python3
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
OUT     ?= results
# Debian packages for offscreen OpenGL (MUJOCO_GL=egl with Mesa's llvmpipe), and for the
# tests only, headless Chromium (the report is opened in it).
GL_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri
TEST_PKGS := chromium

export MUJOCO_GL ?= egl

.PHONY: run test setup system-deps test-deps clean

run: $(STAMP)
	$(VENV)/bin/armvision run --out $(OUT)

test: $(STAMP) test-deps
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m ruff format --check src tests benchmarks
	$(PY) -m mypy
	ARMVISION_REQUIRE_CHROMIUM=1 $(PY) -m pytest -q

setup: $(STAMP)

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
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

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
