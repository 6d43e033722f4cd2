# flexsim: every target does its own set-up on a fresh machine (a Rust toolchain and python3 are
# assumed; `venv` installs JSBSim from PyPI).
CARGO ?= cargo
PYTHON ?= python3
FLEXSIM := target/release/flexsim
VENV := .venv

.PHONY: all build venv test demo gen-aircraft clean

all: build

build:
	$(CARGO) build --release --locked

# The project's Python with the pinned jsbsim and pytest; redone only when the pins change.
venv: $(VENV)/.installed
$(VENV)/.installed: bridge/requirements.txt
	$(PYTHON) -m venv $(VENV) && $(VENV)/bin/pip install -r bridge/requirements.txt
	touch $@

# Every test: unit tests, the paper's Tables 10-12, the command line end to end, the committed
# JSBSim aircraft not stale; then the aircraft in the real JSBSim against the reference model.
test: venv build
	$(CARGO) test --release --locked
	$(VENV)/bin/pytest -q bridge/tests

# Rewrites aircraft/confN/ and the real-time aircraft/confN-rt/ (aircraft, Engines/, cruise.xml) and
# scripts/ from the data files.
gen-aircraft: build
	$(FLEXSIM) gen-aircraft

# The main job: conf1's elevator doublet flown rigid, quasi-static and dynamic through JSBSim;
# the figure, the three CSVs and the summary land in runs/.
demo: venv build
	$(FLEXSIM) compare scripts/conf1_elevator_doublet.xml --out runs

clean:
	$(CARGO) clean
