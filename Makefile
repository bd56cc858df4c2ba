# The two commands of the README: `make demo` (set up + main job) and `make test` (set up + tests).
.PHONY: setup demo test test-fast lint bench results
# pytest-xdist: one test file per process, 2 cores, the long files first (tests/conftest.py); the 15 slowest listed
# the suite's temporary files peak at 1.2 GB (measured: README, Tests) and Dr.Jit's kernel cache (~/.drjit) 0.3 GB
DISK_NEEDED_MB = 2000
PYTEST = .venv/bin/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=15
setup:
	@bash scripts/setup.sh
demo: setup
	.venv/bin/camarray demo
test: setup
	.venv/bin/ruff check common scenes simulator sensors pipeline evaluation camarray tests
	.venv/bin/lint-imports
	@free=$$(df -Pm "$${TMPDIR:-/tmp}" 2>/dev/null | awk 'NR==2 {print $$4}'); [ -z "$$free" ] || [ "$$free" -ge $(DISK_NEEDED_MB) ] || \
	  echo "camarray test: warning: only $$free MB free under $${TMPDIR:-/tmp}; the suite needs about $(DISK_NEEDED_MB) MB (free some, or set TMPDIR)" >&2
	$(PYTEST)
test-fast: setup  # the suite without the tests marked slow (the end-to-end runs): for a quick check while working
	$(PYTEST) -m "not slow"
bench: setup
	.venv/bin/camarray bench render
