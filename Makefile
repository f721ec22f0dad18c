# The commands the README names. `make demo` and `make test` set up what is missing first.
PY := .venv/bin/python
OUT ?= demo-out

.PHONY: setup test test-engine test-freecad test-gui demo bench lint clean

setup:
	@bash tools/setup.sh

test: setup
	$(MAKE) --no-print-directory test-engine test-freecad test-gui

test-engine:
	$(PY) -m pytest tests/engine -q -p no:cacheprovider

test-freecad:
	bash tests/freecad/run.sh

test-gui:
	bash tests/gui/run.sh

demo: setup
	$(PY) -m freecad_pcs demo --out $(OUT)

bench: setup
	$(PY) benchmarks/bench_sections.py
	$(PY) benchmarks/bench_analyze.py

lint: setup
	@$(PY) -m ruff --version >/dev/null 2>&1 || $(PY) -m pip install -q ruff
	$(PY) -m ruff check freecad_pcs tests benchmarks InitGui.py Init.py

clean:
	rm -rf out demo-out .pytest_cache
