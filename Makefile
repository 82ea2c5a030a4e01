# The two set-up commands of the README, plus helpers.
PY ?= python3
# numba's compiled kernels, kept between runs and shared by fresh clones of the same sources
# on this machine (flexrun keys them by the path inside the package: flexrun/models/_compile.py)
export NUMBA_CACHE_DIR ?= $(HOME)/.cache/flexrun/numba
# test processes: pytest-xdist workers (one per core; JOBS=0 runs the suite in one process)
JOBS ?= 2
# what `make test` does first (CI installs once, then lints, then runs `make test TEST_DEPS=`)
TEST_DEPS ?= install

.PHONY: install demo test bench lint regen-baselines

install:
	$(PY) -m pip install --quiet -e ".[dev]"

# Main job: install, simulate the paper's cases (bang-bang Models I-IV, and the Model IV
# tracking case under three controllers, two payload-mismatch sweeps), write three reports
# (the paper's Figs 4-11 in order; the three controllers compared; the robustness page) and
# one animation; then the physics beyond the paper (Model I under the linear, second and
# exact kinematics, the vertical arm under pd and composite control) and its report, with
# the kinematics page (results/physics_report.pdf). Runs already
# in the store are reported as cached (their run id hashes the config and model version);
# the reports and the animation are always redrawn.
demo: install
	$(PY) -m flexrun simulate experiments/paper/model1_bangbang.toml --store results/paper
	$(PY) -m flexrun simulate experiments/paper/model2_bangbang.toml --store results/paper
	$(PY) -m flexrun simulate experiments/paper/model3_bangbang.toml --store results/paper
	$(PY) -m flexrun simulate experiments/paper/model4_bangbang.toml --store results/paper
	$(PY) -m flexrun simulate experiments/paper/model4_computed_torque.toml --store results/control
	$(PY) -m flexrun simulate experiments/paper/model4_composite.toml --store results/control
	$(PY) -m flexrun simulate experiments/paper/model4_lqr_tracking.toml --store results/control
	$(PY) -m flexrun report results/paper results/control -o results/paper_report.pdf
	$(PY) -m flexrun report results/control -o results/control_report.pdf
	$(PY) -m flexrun animate results/control/*.h5 -o results/control_arm.gif --until 4 --fps 15
	$(PY) -m flexrun sweep experiments/robustness/payload_mismatch_computed_torque.toml --store results/robustness
	$(PY) -m flexrun sweep experiments/robustness/payload_mismatch_composite.toml --store results/robustness
	$(PY) -m flexrun report results/robustness -o results/robustness_report.pdf
	$(PY) -m flexrun simulate experiments/physics/model1_linear.toml --store results/physics
	$(PY) -m flexrun simulate experiments/physics/model1_second.toml --store results/physics
	$(PY) -m flexrun simulate experiments/physics/model1_exact.toml --store results/physics
	$(PY) -m flexrun simulate experiments/physics/vertical_arm_pd.toml --store results/physics
	$(PY) -m flexrun simulate experiments/physics/vertical_arm_composite.toml --store results/physics
	$(PY) -m flexrun report results/physics -o results/physics_report.pdf

# worksteal: a worker that runs out of tests takes queued ones from the other (the suite's
# tests range from milliseconds to a minute); tests/conftest.py puts the longest modules first.
# PYTHONDONTWRITEBYTECODE emptied: the suite's many flexrun subprocesses (and the second
# pytest worker) reuse the bytecode the first compiled instead of compiling flexrun again
test: $(TEST_DEPS)
	PYTHONDONTWRITEBYTECODE= MPLBACKEND=Agg $(PY) -m pytest -q -n $(JOBS) $(if $(filter 0,$(JOBS)),,--dist worksteal)

bench:
	$(PY) benchmarks/run.py

lint:
	$(PY) -m ruff check flexrun tests benchmarks

# Rewrite the golden results of tests/baselines/ and print what changed:
#   make regen-baselines                 (all cases)
#   make regen-baselines CASES="model1_bangbang model4_*"
regen-baselines:
	MPLBACKEND=Agg $(PY) -m pytest -q tests/baselines/test_regression.py --regen-baselines \
		$(foreach c,$(CASES),--baseline-case '$(c)')
