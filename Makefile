# Set-up and entry points. Every target creates .venv and installs the package when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-matrix lint chromium bench sweep kinova gaits clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## demo: the main job — cart-pole with wall, default solver; writes results/cart-pole-wall/
demo: $(STAMP)
	$(BIN)/hydroilqr solve cart-pole-wall --verbose --output results/cart-pole-wall

## test: lint and the whole test suite (with headless Chromium for the browser test)
test: $(STAMP) chromium
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

## chromium: Debian's chromium for the browser test, apt-installed when missing and apt is
## usable (as root); otherwise that one test skips
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
		if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
			(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
				chromium >/dev/null) || echo "chromium: apt install failed; the browser test skips"; \
		else echo "chromium: missing and apt unusable here; the browser test skips"; fi; }

## test-matrix: the suite under every supported Python found: this venv's, then each other
## version from SUPPORTED_PYTHONS on PATH or under pyenv (e.g. 3.12 and 3.13, where pip brings a
## newer Drake), each in its own venv (.venv-3.12, ...); an absent interpreter is skipped
SUPPORTED_PYTHONS ?= 3.11 3.12 3.13 3.14
# pyenv's own answer, else $PYENV_ROOT, else its default place
PYENV_ROOT ?= $(shell pyenv root 2>/dev/null || echo $${HOME}/.pyenv)
test-matrix: $(STAMP)
	$(BIN)/ruff check .
	@set -e; own=$$($(BIN)/python -c 'import sys; print("%d.%d" % sys.version_info[:2])'); \
	for v in $(SUPPORTED_PYTHONS); do \
		if [ "$$v" = "$$own" ]; then venv=$(VENV); \
		else \
			py=$$(ls $(PYENV_ROOT)/versions/$$v*/bin/python$$v 2>/dev/null | tail -n 1); \
			py=$${py:-$$(command -v python$$v || true)}; \
			if [ -z "$$py" ] || ! $$py -c '' 2>/dev/null; then \
				echo "test-matrix: skipping Python $$v (no interpreter found)"; continue; fi; \
			venv=.venv-$$v; \
			if [ ! -f $$venv/.installed ] || [ pyproject.toml -nt $$venv/.installed ]; then \
				echo "test-matrix: creating $$venv from $$py"; \
				test -x $$venv/bin/python || $$py -m venv $$venv; \
				$$venv/bin/python -m pip install --quiet --upgrade pip; \
				$$venv/bin/python -m pip install --quiet -e '.[dev]'; \
				touch $$venv/.installed; \
			fi; \
		fi; \
		echo "test-matrix: Python $$v, Drake $$($$venv/bin/python -c \
			'from importlib.metadata import version; print(version("drake"))')"; \
		$$venv/bin/python -m pytest -q; \
	done

lint: $(STAMP)
	$(BIN)/ruff check .

## bench: every example, default solver vs the paper's algorithm, JSON lines on stdout
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_cart_pole.py
	$(BIN)/python benchmarks/bench_all.py --output results/benchmark

## sweep: the modulus sweep (paper Fig. 8, extended until tunnelling shows); results/sweep-modulus/
sweep: $(STAMP)
	$(BIN)/hydroilqr sweep-modulus --jobs 2 --count 17 --min 1e1 --max 1e9 \
		--output results/sweep-modulus

## kinova: the three ball scenarios with and without torque limits, plus playback; then the
## same with torque priced from gravity compensation (warm-started from the paper-cost plans),
## and with that and the terminal ball-position weight raised to 1000 (the ball at the target;
## their playback adds shrinking-horizon MPC in the loop;
## unlimited lift warm-starts from the limited plan: from gravity compensation it stalls unlifted);
## last, those plans refined at dt = 5 ms (closer to the 1 ms playback)
kinova: $(STAMP)
	for s in forward left lift; do \
		$(BIN)/hydroilqr solve kinova-ball --scenario $$s --workers 2 -o results/kinova-$$s && \
		$(BIN)/hydroilqr playback results/kinova-$$s --standard && \
		$(BIN)/hydroilqr view results/kinova-$$s --snapshots 0,20,40 && \
		$(BIN)/hydroilqr solve kinova-ball --scenario $$s --no-torque-limits --workers 2 \
			-o results/kinova-$$s-unlimited || exit 1; \
	done
	for s in forward left; do \
		$(BIN)/hydroilqr solve kinova-ball --scenario $$s --control-reference gravity \
			--init results/kinova-$$s -o results/kinova-$$s-grav && \
		$(BIN)/hydroilqr playback results/kinova-$$s-grav --standard || exit 1; \
	done
	$(BIN)/hydroilqr solve kinova-ball --scenario lift --control-reference gravity \
		-o results/kinova-lift-grav
	$(BIN)/hydroilqr playback results/kinova-lift-grav --standard
	for s in forward left lift; do \
		for limits in "" "-unlimited"; do \
			init=$$(case $$s$$limits in lift) ;; lift-unlimited) echo "--init results/kinova-lift-target";; \
				*) echo "--init results/kinova-$$s$$limits";; esac); \
			flag=$$([ -z "$$limits" ] || echo --no-torque-limits); \
			$(BIN)/hydroilqr solve kinova-ball --scenario $$s $$flag --control-reference gravity \
				--target-weight 1000 $$init --workers 2 -o results/kinova-$$s$$limits-target && \
			$(BIN)/hydroilqr playback results/kinova-$$s$$limits-target --standard --mpc \
				--workers 2 || exit 1; \
		done; \
	done
	for s in forward left lift; do \
		$(BIN)/hydroilqr solve kinova-ball --scenario $$s --control-reference gravity \
			--target-weight 1000 --time-step 0.005 --init results/kinova-$$s-target --workers 2 \
			-o results/kinova-$$s-target-5ms && \
		$(BIN)/hydroilqr playback results/kinova-$$s-target-5ms --standard --mpc --workers 2 \
			|| exit 1; \
	done
	$(BIN)/hydroilqr figure iteration-times results/kinova-forward results/kinova-left \
		results/kinova-lift results/kinova-forward-target results/kinova-left-target \
		results/kinova-lift-target -o results/kinova-iteration-times.png

## gaits: Mini Cheetah receding horizon at 0.5 and 1.0 m/s (about 2 s of gait each), and 1.0 m/s
## with the controller in the loop against the scene simulated at 1 ms
gaits: $(STAMP)
	for v in 0.5 1.0; do \
		$(BIN)/hydroilqr mpc mini-cheetah --v-des $$v --workers 2 -o results/mini-cheetah-v$$v && \
		$(BIN)/hydroilqr view results/mini-cheetah-v$$v --filmstrip 6 || exit 1; \
	done
	$(BIN)/hydroilqr figure base-velocity results/mini-cheetah-v0.5 results/mini-cheetah-v1.0 \
		-o results/base-velocity.png
	$(BIN)/hydroilqr mpc mini-cheetah --v-des 1.0 --workers 2 --execute-time-step 0.001 \
		-o results/mini-cheetah-v1.0-loop1ms

clean:
	rm -rf $(VENV) .venv-3.* results build src/*.egg-info .pytest_cache .ruff_cache
