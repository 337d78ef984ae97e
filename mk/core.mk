# Core geometry: solver benchmark.
.PHONY: bench-solver

bench-solver: $(STAMP)  ## benchmark the 5-point solver, RANSAC and refinement (prints the figures)
	$(PY) scripts/bench_solver.py
