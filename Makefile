# The two commands of the README: `make demo` (set up + main job) and `make test` (set up + tests).
.PHONY: setup demo test test-fast lint bench results
# pytest-xdist: one test file per process, 2 cores, the long files first (tests/conftest.py); the 15 slowest listed
PYTEST = .venv/bin/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=15
setup:
	@bash scripts/setup.sh
demo: setup
	.venv/bin/camarray demo
test: setup
	.venv/bin/ruff check common scenes simulator sensors pipeline evaluation camarray tests
	.venv/bin/lint-imports
	$(PYTEST)
test-fast: setup  # the suite without the tests marked slow (the end-to-end runs): for a quick check while working
	$(PYTEST) -m "not slow"
bench: setup
	.venv/bin/camarray bench render
