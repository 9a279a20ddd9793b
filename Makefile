# rpf: staged pipeline. `make` runs the small default configuration end to
# end; every stage is incremental (content-addressed) and says what it skipped.

CARGO ?= cargo
# The binary, wherever cargo puts it (CARGO_TARGET_DIR is honoured).
RPF := $(or $(CARGO_TARGET_DIR),target)/release/rpf
SCENES := datasets/scenes
# Houses per split for the default run.
TRAIN_HOUSES ?= 8
VAL_HOUSES ?= 2
TEST_HOUSES ?= 10

.PHONY: all build scenes datagen train train-variants train-long data-houses32 train-houses32 train-pointer train-dagger train-dagger2 dagger dagger-feedback dagger-localize train-feedback-long train-frozen dagger-frozen train-frozen-fresh dagger-wide python test-python eval eval-baselines eval-rpf report trajectories \
	paper paper-data paper-train test lint fmt bench clean-data

all: scenes datagen train eval report trajectories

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

# The learned comparison variants of the paper's table (same config, same
# data, another network); `make eval` includes every run that has a model.
VARIANTS ?= no-visual-memory
train-variants: datagen
	@for v in $(VARIANTS); do \
	  echo "train: variant $$v -> runs/$$v"; \
	  $(RPF) train --config configs/train/default.toml --variant $$v --out runs/$$v --resume || exit 1; \
	done

# The reproduction run (configs/train/long.toml): continues the `make train`
# model for 1,000 more steps.
train-long: train
	$(RPF) train --config configs/train/long.toml --out runs/long --resume

# Four times the training houses (32), and the validation data.
data-houses32: scenes
	$(RPF) datagen --config configs/datagen/houses32.toml
	$(RPF) datagen --config configs/datagen/default-val.toml

# The default network on the 32 houses, from scratch.
train-houses32: data-houses32
	$(RPF) train --config configs/train/houses32.toml --out runs/houses32 --resume

# The same data and network with the auxiliary pointer loss
# (configs/train/houses32-pointer.toml), and RPF without visual memory
# trained the same way for the comparison.
train-pointer: data-houses32
	$(RPF) train --config configs/train/houses32-pointer.toml --out runs/pointer --resume
	$(RPF) train --config configs/train/houses32-pointer.toml --variant no-visual-memory --set steps=$(NVM_POINTER_STEPS) --out runs/pointer-no-visual-memory --resume
NVM_POINTER_STEPS ?= 600

# One DAgger round: roll-outs of the runs/houses32 model mixed with the
# expert (beta 0.5) on new references in the 32 training houses, then the
# runs/pointer model continued on them.
DAGGER_POLICY ?= runs/houses32/model
train-dagger: train-houses32 train-pointer
	$(RPF) datagen --config configs/datagen/houses32-dagger1.toml --policy-checkpoint $(DAGGER_POLICY) --beta 0.5
	$(RPF) train --config configs/train/pointer-dagger1.toml --out runs/pointer-dagger1 --resume

# The second round: roll-outs of the first round's final weights (its
# checkpoint; its model/ is its lowest validation loss, step 100), beta 0.3,
# then those weights continued on them, keeping the final ones.
train-dagger2: train-dagger
	$(RPF) datagen --config configs/datagen/houses32-dagger2.toml --policy-checkpoint runs/pointer-dagger1/checkpoint/model --beta 0.3
	$(RPF) train --config configs/train/pointer-dagger2.toml --out runs/pointer-dagger2 --resume

# DAgger as one stage (configs/dagger/default.toml): runs/default is round 0;
# each round rolls out the previous round's model mixed with the expert,
# labels every visited pose and continues the model on the data of all
# rounds so far. Resumable: run it again after an interruption.
dagger: train
	$(RPF) dagger --config configs/dagger/default.toml --out runs/dagger

# DAgger from scratch on the 32 training houses with the controller's
# feedback, the pointer clamp and loss, and stay labels within 0.4 m
# (configs/dagger/houses32-feedback.toml): round 0 trains 1,000 steps, then
# twelve rounds; about 75 min on 2 cores. results/runs/feedback holds its records.
dagger-feedback: scenes
	$(RPF) datagen --config configs/datagen/houses32-stay.toml
	$(RPF) datagen --config configs/datagen/default-val.toml
	$(RPF) dagger --config configs/dagger/houses32-feedback.toml --out runs/feedback

# After dagger-feedback: round 23 (its best validation round) trained 3,000
# more steps on all rounds' data, then its controller 15,000 steps with phi
# frozen on cached features, then DAgger rounds with phi frozen.
train-feedback-long: dagger-feedback
	$(RPF) train --config configs/train/feedback-long.toml --out runs/feedback-long --resume

train-frozen: train-feedback-long
	$(RPF) train --config configs/train/feedback-frozen.toml --out runs/feedback-frozen --resume

dagger-frozen: train-frozen
	$(RPF) dagger --config configs/dagger/houses32-frozen.toml --out runs/frozen
	$(RPF) train --config configs/train/frozen-long.toml --out runs/frozen-long --resume

# The visual memory's share on equal terms: fresh RPF and no-visual-memory
# controllers on the long run's frozen phi, same data, same steps.
train-frozen-fresh: train-feedback-long
	$(RPF) train --config configs/train/frozen-fresh-rpf.toml --out runs/frozen-fresh-rpf --resume
	$(RPF) train --config configs/train/frozen-fresh-nvm.toml --out runs/frozen-fresh-nvm --resume

# A wider controller (GRU 256) and its twin without visual memory, trained
# the same way and as long on the long run's frozen phi: 15,000 steps on
# the data of every frozen-phi round (round 0 of each DAgger run), then
# DAgger rounds of their own on the same new references (three homing
# episodes in four), then 6,000 more steps on all their data.
dagger-wide: dagger-frozen
	$(RPF) dagger --config configs/dagger/houses32-wide-rpf.toml --out runs/wide-rpf-dagger
	$(RPF) train --config configs/train/wide-long-rpf.toml --out runs/wide-long-rpf --resume
	$(RPF) dagger --config configs/dagger/houses32-wide-nvm.toml --out runs/wide-nvm-dagger
	$(RPF) train --config configs/train/wide-long-nvm.toml --out runs/wide-long-nvm --resume

dagger-localize: scenes
	$(RPF) datagen --config configs/datagen/houses32-stay.toml
	$(RPF) datagen --config configs/datagen/default-val.toml
	$(RPF) dagger --config configs/dagger/houses32-localize.toml --out runs/localize

# Evaluation on the committed frozen manifests (test houses are regenerated
# from their seeds where missing and checked by content hash). Each
# (manifest, policy, weights) is run once: existing results are skipped.
SUITES ?= base-follow base-home noise-follow noise-home obstacle-follow length-follow world-change
BASELINES ?= open-loop servoing reconstruct expert
# (runs/pointer-dagger1/checkpoint: the DAgger round's final weights; its
# model/ is its lowest validation loss, step 100.)
RUNS ?= runs/default $(addprefix runs/,$(VARIANTS)) runs/long runs/houses32 runs/pointer runs/pointer-no-visual-memory runs/pointer-dagger1/checkpoint runs/pointer-dagger2
RESULTS ?= results

eval: eval-baselines eval-rpf

eval-baselines: build
	@for s in $(SUITES); do for p in $(BASELINES); do \
	  case "$$p:$$s" in servoing:*home*) echo "eval: servoing does not home: skipped on $$s"; continue;; esac; \
	  $(RPF) eval run --manifest manifests/eval/$$s.json --policy $$p --out $(RESULTS) || exit 1; \
	done; done

eval-rpf: build
	@for r in $(RUNS); do \
	  if [ ! -f $$r/model/model.json ]; then echo "eval: $$r has no trained model: skipped"; continue; fi; \
	  for s in $(SUITES); do \
	    $(RPF) eval run --manifest manifests/eval/$$s.json --policy rpf --checkpoint $$r/model --out $(RESULTS) || exit 1; \
	  done; \
	done

# Tables and sweep plots from whatever results exist.
report: build
	$(RPF) eval report --results $(RESULTS) --out $(RESULTS)/report

# Figure 4-style pictures: noisy roll-outs of each policy on a few frozen
# episodes (remade only when the model changes).
TRAJ_EPISODES ?= base-follow:3 base-follow:17 base-home:3 base-home:17
TRAJ_PNGS := $(foreach e,$(TRAJ_EPISODES),$(RESULTS)/trajectories/$(subst :,-,$(e)).png)
trajectories: $(TRAJ_PNGS)

TRAJ_RUN ?= runs/default
$(TRAJ_RUN)/model/model.json:
	@echo "$(TRAJ_RUN) has no trained model yet: train it first (make train)"; exit 1

$(RESULTS)/trajectories/%.png: $(TRAJ_RUN)/model/model.json | build
	@mkdir -p $(dir $@)
	@suite=$$(echo $* | sed 's/-[0-9]*$$//'); episode=$$(echo $* | sed 's/.*-//'); \
	case $$suite in *home*) policies=open-loop,reconstruct,rpf;; *) policies=open-loop,servoing,reconstruct,rpf;; esac; \
	echo "trajectories: $$suite episode $$episode ($$policies)"; \
	$(RPF) eval trajectories --manifest manifests/eval/$$suite.json --episode $$episode \
	  --policies $$policies --checkpoint $(TRAJ_RUN)/model --rollouts 5 --out $@

# Full-scale data (see configs/datagen/paper*.toml).
paper-data: build
	$(RPF) datagen --config configs/datagen/paper.toml
	$(RPF) datagen --config configs/datagen/paper-val.toml

paper-train: paper-data
	$(RPF) train --config configs/train/paper.toml --out runs/paper --resume

# The full-scale configuration end to end (days on a CPU; see README).
paper: paper-train
	$(MAKE) eval report RUNS=runs/paper

# The README's test command (what CI runs): formatting, clippy with
# warnings as errors, then every test.
test: lint
	$(CARGO) test --workspace --release --locked
	$(MAKE) test-python

# The Python package (python/): a virtual environment with maturin,
# numpy, gymnasium and pytest from PyPI, the extension built into it
# (sharing the workspace's target directory), then its tests, which compare
# with the rpf binary that `cargo test` built.
PY_VENV := $(abspath $(or $(CARGO_TARGET_DIR),target))/py-venv
python:
	test -x $(PY_VENV)/bin/python || python3 -m venv $(PY_VENV)
	$(PY_VENV)/bin/pip install -q "maturin>=1.8,<2" "numpy>=1.21" "gymnasium>=1.0" "pytest>=8"
	cd python && VIRTUAL_ENV=$(PY_VENV) PATH="$(PY_VENV)/bin:$$PATH" \
		CARGO_TARGET_DIR=$(abspath $(or $(CARGO_TARGET_DIR),target)) maturin develop --release --locked

test-python: python
	$(CARGO) fmt --manifest-path python/Cargo.toml -- --check
	CARGO_TARGET_DIR=$(abspath $(or $(CARGO_TARGET_DIR),target)) \
		$(CARGO) clippy --manifest-path python/Cargo.toml --release --locked -- -D warnings
	RPF_BIN=$(abspath $(RPF)) $(PY_VENV)/bin/python -m pytest -q python/tests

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
