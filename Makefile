# flexsim: every target does its own set-up on a fresh machine (a Rust toolchain and python3 are
# assumed; `venv` installs JSBSim from PyPI).
CARGO ?= cargo
PYTHON ?= python3
FLEXSIM := target/release/flexsim
VENV := .venv

.PHONY: all build venv lint test test-flightgear demo control-demo campaign-demo gen-aircraft fuzz clean

all: build

build:
	$(CARGO) build --release --locked

# The project's Python with the pinned jsbsim, pytest and maturin, and the bridge installed in it as
# an editable package with its Rust core compiled in place (bridge/flexbridge/_core.abi3.so, what
# `pip install ./bridge` builds into a wheel); the pins redone when they change, the core when the
# Rust does.
CORE := bridge/flexbridge/_core.abi3.so
venv: $(VENV)/.installed $(CORE)
$(VENV)/.installed: bridge/requirements.txt
	$(PYTHON) -m venv $(VENV) && $(VENV)/bin/pip install -r bridge/requirements.txt
	touch $@
$(CORE): $(VENV)/.installed bridge/pyproject.toml bridge/Cargo.toml Cargo.toml Cargo.lock $(shell find src bridge/src -name '*.rs')
	PATH="$(abspath $(VENV))/bin:$$PATH" $(VENV)/bin/pip install --no-build-isolation --no-deps -e ./bridge
	touch $@

# The code's habits: rustfmt's layout (rustfmt.toml) and no clippy warning, tests included.
lint:
	$(CARGO) fmt --check
	$(CARGO) clippy --release --all-targets --locked --workspace -- -D warnings

# Every test (after lint): unit tests, the paper's Tables 10-12, the command line end to end, the committed
# JSBSim aircraft not stale; then the aircraft in the real JSBSim against the reference model.
test: venv build lint
	$(CARGO) test --release --locked
	$(VENV)/bin/pytest -q bridge/tests

# FlightGear flies it (docs/flightgear.md): installs FlightGear if it is missing (Debian's, with apt:
# about 1.3 GB, a few minutes), then two headless 60 s flights of conf3 through `flexsim flightgear`,
# checked against the listener's record and FlightGear's property server, and a screenshot in
# runs/flightgear/. Not part of `make test` (the install); FLEXSIM_FG_CONF=conf1 flies another.
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
FG_PACKAGES := flightgear xvfb libgl1-mesa-dri
test-flightgear: venv build
	@if ! command -v fgfs >/dev/null && ! test -x /usr/games/fgfs || ! command -v xvfb-run >/dev/null; then \
		echo "installing FlightGear: apt-get install $(FG_PACKAGES)"; \
		$(SUDO) apt-get update && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y $(FG_PACKAGES); \
	fi
	$(VENV)/bin/pytest -q tests/flightgear

# The campaigns (docs/campaigns.md): the 120 CS-25 gust cases, rigid vs flexible, and the turbulence
# Monte Carlo beside the linear model; rows, summaries and figures land in runs/campaign-*/ (run again,
# it flies only what is missing).
campaign-demo: venv build
	$(FLEXSIM) campaign campaigns/cs25-gusts.toml --resume
	$(FLEXSIM) campaign campaigns/turbulence-mc.toml --resume

# Rewrites aircraft/confN/ and the real-time aircraft/confN-rt/ (aircraft, Engines/, cruise.xml) and
# scripts/ from the data files.
gen-aircraft: build
	$(FLEXSIM) gen-aircraft

# The main job: conf3's and conf1's elevator doublets flown rigid, quasi-static and dynamic through
# JSBSim; for each, the figure, the three CSVs and the summary land in runs/ (the README's first
# figure is conf3's, docs/figures/conf3_elevator_doublet.png).
demo: venv build
	$(FLEXSIM) compare scripts/conf3_elevator_doublet.xml --out runs
	$(FLEXSIM) compare scripts/conf1_elevator_doublet.xml --out runs

# The control studies (docs/control.md): conf1's flutter suppressed and conf3's gust loads alleviated,
# each law designed on the linear model, analysed, and flown through JSBSim open and closed loop; the
# laws, pole maps, figures, CSVs and summaries land in runs/control/.
control-demo: venv build
	$(FLEXSIM) control design --conf conf1 --damping flutter --objective flutter-suppression --out runs/control/conf1-flutter.json
	$(FLEXSIM) modes --conf conf1 --damping flutter --control runs/control/conf1-flutter.json
	$(FLEXSIM) compare scripts/conf1_elevator_doublet.xml --damping flutter --control runs/control/conf1-flutter.json --out runs/control
	$(FLEXSIM) control design --conf conf3 --objective gust-alleviation --out runs/control/conf3-gust.json
	$(FLEXSIM) compare scripts/conf3_turbulence.xml --control runs/control/conf3-gust.json --out runs/control

# Coverage-guided fuzzing of one target in fuzz/ (decode, sessions) for FUZZ_SECONDS, on the stable
# toolchain: libFuzzer with SanitizerCoverage instrumentation (the flags cargo-fuzz passes, less the
# nightly-only AddressSanitizer; the code is safe Rust). With nightly and cargo-fuzz installed,
# `cd fuzz && cargo +nightly fuzz run decode -- -max_total_time=600` does the same with ASan.
FUZZ_TARGET ?= decode
FUZZ_SECONDS ?= 600
FUZZ_TRIPLE ?= x86_64-unknown-linux-gnu
FUZZ_FLAGS := -Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
	-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
	-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks
fuzz:
	cd fuzz && RUSTFLAGS="$(FUZZ_FLAGS)" $(CARGO) build --release --locked --target $(FUZZ_TRIPLE) --target-dir target/sancov
	mkdir -p fuzz/corpus/$(FUZZ_TARGET) fuzz/artifacts/$(FUZZ_TARGET)
	cp tests/fixtures/wire/*.bin fuzz/corpus/$(FUZZ_TARGET)/
	fuzz/target/sancov/$(FUZZ_TRIPLE)/release/$(FUZZ_TARGET) fuzz/corpus/$(FUZZ_TARGET) \
		-artifact_prefix=fuzz/artifacts/$(FUZZ_TARGET)/ -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1

clean:
	$(CARGO) clean
