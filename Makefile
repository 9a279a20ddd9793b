# rpf: staged pipeline. `make` runs the small default configuration end to
# end; every stage is incremental (content-addressed) and says what it skipped.

CARGO ?= cargo
RPF := target/release/rpf
SCENES := datasets/scenes
# Houses per split for the default run.
TRAIN_HOUSES ?= 8
VAL_HOUSES ?= 2
TEST_HOUSES ?= 4

.PHONY: all build scenes test lint fmt bench clean-data

all: scenes

build:
	$(CARGO) build --release --locked -p rpf

$(RPF): build

scenes: build
	$(RPF) scenes generate --split train --count $(TRAIN_HOUSES) --out $(SCENES)
	$(RPF) scenes generate --split val --count $(VAL_HOUSES) --out $(SCENES)
	$(RPF) scenes generate --split test --count $(TEST_HOUSES) --out $(SCENES)

test:
	$(CARGO) test --workspace --release --locked

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --release --locked -- -D warnings

fmt:
	$(CARGO) fmt --all

bench: build
	$(RPF) bench generate
	$(RPF) bench render

clean-data:
	rm -rf datasets/scenes
