# rpf: staged pipeline. `make` runs the small default configuration end to
# end; every stage is incremental (content-addressed) and says what it skipped.

CARGO ?= cargo
RPF := target/release/rpf
SCENES := datasets/scenes
# Houses per split for the default run.
TRAIN_HOUSES ?= 8
VAL_HOUSES ?= 2
TEST_HOUSES ?= 4

.PHONY: all build scenes datagen train paper-data paper-train test lint fmt bench clean-data

all: scenes datagen train

# The commit goes into every run's record (rpf-train's code version).
build:
	RPF_GIT_DESCRIBE="$$(git describe --always --dirty 2>/dev/null)" $(CARGO) build --release --locked -p rpf

$(RPF): build

scenes: build
	$(RPF) scenes generate --split train --count $(TRAIN_HOUSES) --out $(SCENES)
	$(RPF) scenes generate --split val --count $(VAL_HOUSES) --out $(SCENES)
	$(RPF) scenes generate --split test --count $(TEST_HOUSES) --out $(SCENES)

# Training and validation data (generates missing houses of the config's split).
datagen: scenes
	$(RPF) datagen --config configs/datagen/default.toml
	$(RPF) datagen --config configs/datagen/default-val.toml

# Training (resumes an interrupted run; a finished one is left as it is).
train: datagen
	$(RPF) train --config configs/train/default.toml --out runs/default --resume

# Full-scale data (see configs/datagen/paper*.toml).
paper-data: build
	$(RPF) datagen --config configs/datagen/paper.toml
	$(RPF) datagen --config configs/datagen/paper-val.toml

paper-train: paper-data
	$(RPF) train --config configs/train/paper.toml --out runs/paper --resume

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
	$(RPF) bench expert
	$(RPF) bench datagen

clean-data:
	rm -rf datasets/scenes datasets/default datasets/default-val
