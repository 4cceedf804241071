# chargedem: one Makefile. Every target does its own set-up on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.deps-stamp
DEMO_OUT ?= demo-output

.PHONY: all build demo test test-rust test-python validate bench doc clean

all: build

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "maturin>=1.5,<2" numpy scipy matplotlib "pydantic>=2.5" tomli-w "dask[distributed]" gsd h5py typer rich pytest pytest-timeout
	touch $(STAMP)

# Build the Rust extension in release mode and install the package (editable) into the venv.
build: $(STAMP)
	$(VENV)/bin/maturin develop --release --quiet

demo: build
	$(PY) -m chargedem demo --out $(DEMO_OUT)

test: build test-rust test-python

# The Rust tests build in the test-opt profile (Cargo.toml: release without LTO, same bits).
test-rust:
	cargo test --profile test-opt --workspace --exclude chargedem-py

test-python: build
	$(PY) -m pytest

validate: build
	cargo test --release --workspace --exclude chargedem-py -- --ignored
	$(PY) -m pytest -m validation
	$(PY) -m chargedem validate

# The reference system's steps per second with its stage split, then the criterion benches of
# the kernels (their own workspace in benches/, so that the tests never build criterion).
bench: build
	$(PY) -m chargedem bench
	CARGO_TARGET_DIR=$(CURDIR)/target cargo bench --manifest-path benches/Cargo.toml

# The API docs of both crates (target/doc), refusing any rustdoc warning: a unit in brackets
# that rustdoc would read as a link is written \[m\] in the sources.
doc:
	RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace

clean:
	cargo clean
	rm -rf $(VENV) $(DEMO_OUT)
