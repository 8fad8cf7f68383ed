# The two commands a new user needs: `make demo` (the main job on the built-in demo) and `make test`.
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test test-latest lint lock setup bench clean

$(STAMP): pyproject.toml uv.lock scripts/setup.sh
	bash scripts/setup.sh

setup: $(STAMP)

# The demo keeps a report made from the same runs, labels and configs, which a change of the report
# code does not alter: the report is drawn again when that code is newer. Then the README's figure
# and the numbers it is drawn from go to docs/ (tests/report/test_readme_figure.py checks them).
DEMO := reports/demo
demo: $(STAMP)
	@if [ -f $(DEMO)/report.html ] && [ -n "$$(find workbench/report -name '*.py' -newer $(DEMO)/report.html)" ]; \
		then rm $(DEMO)/report.html; fi
	$(VENV)/bin/workbench demo --out $(DEMO)
	cp $(DEMO)/figures/force_by_terrain_rock.png docs/demo-force-by-terrain-rock.png
	cp $(DEMO)/data/force__force_by_terrain_rock.csv docs/demo-force-by-terrain-rock.csv
	cp $(DEMO)/data/force__run_f_max.csv docs/demo-force-runs.csv

lint: $(STAMP)
	$(VENV)/bin/ruff check workbench tests bench scripts
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

# Two pytest workers (this machine class has 2 cores); a test file stays in one worker, so its
# module fixtures are made once.
test: lint
	$(VENV)/bin/pytest -n 2 --dist loadfile

# The newest releases pyproject.toml allows, in a throwaway venv (not CI: needs the registry's newest state).
test-latest: $(STAMP)
	bash scripts/test_latest.sh

# Bring uv.lock in line with pyproject.toml (keeping the other pins), then install it; with
# UPGRADE=1 every package moves to the newest release its range allows. Commit a relock on its own,
# after `make test` passed on it.
lock: $(STAMP)
	$(VENV)/bin/uv lock --python 3.11 $(if $(UPGRADE),--upgrade,)
	bash scripts/setup.sh

bench: $(STAMP)
	for b in bench/bench_*.py; do $(VENV)/bin/python $$b || exit 1; done

clean:
	rm -rf $(VENV) workbench-store .pytest_cache .mypy_cache .ruff_cache
