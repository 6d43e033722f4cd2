# flexsim: every target does its own set-up on a fresh machine (a Rust toolchain is assumed).
CARGO ?= cargo
FLEXSIM := target/release/flexsim

.PHONY: all build test demo clean

all: build

build:
	$(CARGO) build --release --locked

# Every test: unit tests, the paper's Tables 10-12, the command line end to end.
test:
	$(CARGO) test --release --locked

# The main job for now: conf1 trimmed and its poles, each beside the paper's table.
demo: build
	$(FLEXSIM) trim --conf conf1
	$(FLEXSIM) modes --conf conf1

clean:
	$(CARGO) clean
