# The two commands of the README. Each installs what is missing first
# (Debian 12 packages via scripts/setup-debian.sh; idempotent and quiet).
CARGO ?= cargo
SCENE ?= builtin:cornell
OUT ?= out

.PHONY: setup render test test-mitsuba build

setup:
	@bash scripts/setup-debian.sh

build: setup
	@$(CARGO) build --release --quiet

# Render the built-in Cornell box to out/cornell.png and out/cornell.exr.
render: build
	@mkdir -p $(OUT)
	@./target/release/hemi render $(SCENE) --spp 256 -o $(OUT)/cornell.png -o $(OUT)/cornell.exr

# Every test: unit, integration, statistical and CLI tests (optimised test profile).
test: setup
	@$(CARGO) test --profile test --quiet

# hemi against Mitsuba 3 (tests/mitsuba_peer.rs): installs Mitsuba into
# .venv-mitsuba first; a few minutes on 2 cores. `make test` skips it, saying so.
test-mitsuba: setup
	@bash scripts/setup-mitsuba.sh >/dev/null
	@HEMI_MITSUBA_TEST=1 $(CARGO) test --profile test --quiet --test mitsuba_peer -- --test-threads 1
