# rpf: staged pipeline. `make` runs the main job: a short preset of the
# training recipe, the base suites with the baselines and its model, and
# their report, all under runs/quick/ (committed results are never
# rewritten). Every stage is incremental (content-addressed) and says
# what it skipped. The history of experiments is in experiments.mk.

CARGO ?= cargo
# The binary, wherever cargo puts it (CARGO_TARGET_DIR is honoured).
RPF := $(or $(CARGO_TARGET_DIR),target)/release/rpf
SCENES := datasets/scenes
# Houses per split of `make scenes`.
TRAIN_HOUSES ?= 8
VAL_HOUSES ?= 2
TEST_HOUSES ?= 10

.PHONY: all build quick quick-eval reproduce scenes furniture python python-torch torch-example test-python eval eval-baselines eval-rpf report trajectories trajectories-homes \
	paper paper-data paper-train test lint fmt bench bench-python

all: quick

# The commit goes into every run's record (rpf-train's code version).
build:
	RPF_GIT_DESCRIBE="$$(git describe --always --dirty 2>/dev/null)" $(CARGO) build --release --locked -p rpf

$(RPF): build

# The main job: configs/recipe/quick.toml into runs/quick (its expert data,
# the feature cache of the committed perception weights, a fresh
# controller, three frozen-phi DAgger rounds), then
# the base suites with the baselines and its model into runs/quick/results,
# with the report (runs/quick/results/report) and trajectory pictures
# (runs/quick/results/trajectories) beside them.
QUICK ?= runs/quick
BASE_SUITES := base-follow base-home
quick: build
	$(RPF) recipe --config configs/recipe/quick.toml --out $(QUICK)
	$(MAKE) quick-eval

quick-eval: build
	$(MAKE) eval SUITES="$(BASE_SUITES)" RUNS=$(QUICK) RESULTS=$(QUICK)/results
	$(MAKE) report trajectories RESULTS=$(QUICK)/results TRAJ_RUN=$(QUICK) REPORT_MODELS=quick=$(QUICK)/model

# The reported policy from nothing (configs/recipe/rpf.toml: 1 h 47 min on
# 2 cores, measured in one go) and its twin without visual memory, then every suite with both
# and the baselines, the report and the trajectory pictures in results/.
reproduce: build
	$(RPF) recipe --config configs/recipe/rpf.toml --out runs/rpf
	$(RPF) recipe --config configs/recipe/rpf.toml --variant no-visual-memory --out runs/rpf-nvm
	$(MAKE) eval RUNS="runs/rpf runs/rpf-nvm"
	$(MAKE) report trajectories TRAJ_RUN=runs/rpf \
		REPORT_MODELS="$(REPORT_MODELS) reproduced=runs/rpf/model reproduced-nvm=runs/rpf-nvm/model"

scenes: build
	$(RPF) scenes generate --split train --count $(TRAIN_HOUSES) --out $(SCENES)
	$(RPF) scenes generate --split val --count $(VAL_HOUSES) --out $(SCENES)
	$(RPF) scenes generate --split test --count $(TEST_HOUSES) --out $(SCENES)

# The real furniture models of the `furnished` house style (optional):
# Debian's sweethome3d-furniture package, checked by sha256 and unpacked
# into datasets/furniture (about 380 MB), then the catalog listed.
furniture: build
	tools/install-furniture.sh datasets/furniture
	$(RPF) scenes furniture --catalog datasets/furniture

# Evaluation on the committed frozen manifests (test houses are regenerated
# from their seeds where missing and checked by content hash). Each
# (manifest, policy, weights) is run once: existing results are skipped.
SUITES ?= base-follow base-home noise-follow noise-home obstacle-follow length-follow world-change open-follow open-home flat-follow flat-home
BASELINES ?= open-loop servoing reconstruct expert
# The runs whose model/ is evaluated: by default the committed models of
# the reported policy (the recipe's, from nothing) and its twin without
# visual memory by the same recipe, the experiments' chain's and its twin.
RUNS ?= results/runs/rpf-recipe results/runs/rpf-recipe-nvm results/runs/wide-long-rpf results/runs/wide-long-nvm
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
# The trained models the report shows, as LABEL=DIR (each its column,
# beside the baselines and the expert); empty: every result, checkpoints
# told apart by their weights' hash.
REPORT_MODELS ?= recipe=results/runs/rpf-recipe/model \
	recipe-nvm=results/runs/rpf-recipe-nvm/model \
	wide-long-rpf=results/runs/wide-long-rpf/model \
	wide-long-nvm=results/runs/wide-long-nvm/model \
	recipe-16-rounds=results/runs/rpf/model \
	lengths=results/runs/rpf-lengths/model \
	homes-furnished=results/runs/homes-furnished/dagger-round-1/model \
	homes-soup=results/runs/homes-soup/model \
	homes-varied=results/runs/homes-varied/model \
	homes-varied-more=results/runs/homes-varied-more/model \
	homes-wider-soup=results/runs/homes-wider-soup/model \
	homes-wider-more-soup=results/runs/homes-wider-more-soup/model \
	homes-lengths=results/runs/homes-lengths/model \
	homes-nvm-wider-soup=results/runs/homes-nvm-wider-soup/model
report: build
	$(RPF) eval report --results $(RESULTS) --out $(RESULTS)/report $(foreach m,$(REPORT_MODELS),--model $(m))

# Figure 4-style pictures: noisy roll-outs of each policy on a few frozen
# episodes (remade only when the model changes).
TRAJ_EPISODES ?= base-follow:3 base-follow:17 base-home:3 base-home:17
TRAJ_PNGS := $(foreach e,$(TRAJ_EPISODES),$(RESULTS)/trajectories/$(subst :,-,$(e)).png)
trajectories: $(TRAJ_PNGS)

TRAJ_RUN ?= results/runs/rpf-recipe
$(TRAJ_RUN)/model/model.json:
	@echo "$(TRAJ_RUN) has no trained model yet: train it first (make quick or make reproduce)"; exit 1

# The picture $@ of `SUITE-EPISODE` ($*) with the model of run $(1).
define TRAJ_PICTURE
	@mkdir -p $(dir $@)
	@suite=$$(echo $* | sed 's/-[0-9]*$$//'); episode=$$(echo $* | sed 's/.*-//'); \
	case $$suite in *home*) policies=open-loop,reconstruct,rpf;; *) policies=open-loop,servoing,reconstruct,rpf;; esac; \
	echo "trajectories: $$suite episode $$episode ($$policies, $(1))"; \
	$(RPF) eval trajectories --manifest manifests/eval/$$suite.json --episode $$episode \
	  --policies $$policies --checkpoint $(1)/model --rollouts 5 --out $@
endef

$(RESULTS)/trajectories/%.png: $(TRAJ_RUN)/model/model.json | build
	$(call TRAJ_PICTURE,$(TRAJ_RUN))

# The same pictures in the held-out house style (`open`) with the homes
# model (trained on textured, painted and furnished houses).
HOMES_TRAJ_EPISODES ?= open-follow:3 open-follow:17 open-home:3 open-home:17
HOMES_TRAJ_RUN ?= results/runs/homes-wider-more-soup
trajectories-homes: $(foreach e,$(HOMES_TRAJ_EPISODES),$(RESULTS)/trajectories/homes/$(subst :,-,$(e)).png)

$(RESULTS)/trajectories/homes/%.png: $(HOMES_TRAJ_RUN)/model/model.json | build
	$(call TRAJ_PICTURE,$(HOMES_TRAJ_RUN))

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
	$(PY_VENV)/bin/pip install -q "maturin>=1.8,<2" "numpy>=1.21" "gymnasium>=1.1" "pytest>=8"
	cd python && VIRTUAL_ENV=$(PY_VENV) PATH="$(PY_VENV)/bin:$$PATH" \
		CARGO_TARGET_DIR=$(abspath $(or $(CARGO_TARGET_DIR),target)) maturin develop --release --locked

# PyTorch into the package's environment, for python/examples/ (not
# needed by anything else; `make test` runs the example's test where it is
# installed).
python-torch: python
	$(PY_VENV)/bin/pip install -q "torch>=2.2"

# The PyTorch example on the default dataset: behaviour cloning of a small
# network, two DAgger rounds of its own roll-outs in rpf.VectorEnv, then
# base-follow through rpf.evaluate, into runs/bc-torch/results.
torch-example: python-torch build
	$(RPF) datagen --config configs/datagen/default.toml
	$(PY_VENV)/bin/python python/examples/bc_torch.py --manifest manifests/datasets/default.json \
		--suite manifests/eval/base-follow.json --out runs/bc-torch/results

test-python: python
	$(CARGO) fmt --manifest-path python/Cargo.toml -- --check
	CARGO_TARGET_DIR=$(abspath $(or $(CARGO_TARGET_DIR),target)) \
		$(CARGO) clippy --manifest-path python/Cargo.toml --release --locked -- -D warnings
	RPF_BIN=$(abspath $(RPF)) $(PY_VENV)/bin/python -m pytest -q python/tests

include experiments.mk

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

# Frames per second through Python beside the bare renderer (and
# MiniWorld's env step, where the `miniworld` package installs: it needs
# OpenGL through EGL; without it that row says why it was left out).
bench-python: python
	$(PY_VENV)/bin/pip install -q "miniworld>=2.1" || echo "bench-python: miniworld did not install; measured without it"
	$(PY_VENV)/bin/python python/bench_vector.py --steps 1500
