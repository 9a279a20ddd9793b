# The history of experiments that led to the recipe (configs/experiments/),
# each still runnable: `make train-default`, `make dagger-feedback`, ... The
# reported policy's own recipe is `make reproduce`; docs/EXPERIMENTS.md says
# what each of these did and what it measured.

.PHONY: datagen-default train-default train-variants train-long data-houses32 train-houses32 train-pointer train-dagger train-dagger2 dagger \
	dagger-feedback dagger-localize train-feedback-long train-frozen dagger-frozen train-frozen-fresh dagger-wide clean-data

# The first default run: 8 training houses, 2,048 expert episodes, the
# default network 500 steps of 8 into runs/default.
datagen-default: scenes
	$(RPF) datagen --config configs/datagen/default.toml
	$(RPF) datagen --config configs/datagen/default-val.toml

train-default: datagen-default
	$(RPF) train --config configs/train/default.toml --out runs/default --resume

# The learned comparison variants of the paper's table (same config, same
# data, another network); `make eval` includes every run that has a model.
VARIANTS ?= no-visual-memory
train-variants: datagen-default
	@for v in $(VARIANTS); do \
	  echo "train: variant $$v -> runs/$$v"; \
	  $(RPF) train --config configs/train/default.toml --variant $$v --out runs/$$v --resume || exit 1; \
	done

# The reproduction run (configs/experiments/train/long.toml): continues the `make train`
# model for 1,000 more steps.
train-long: train-default
	$(RPF) train --config configs/experiments/train/long.toml --out runs/long --resume

# Four times the training houses (32), and the validation data.
data-houses32: scenes
	$(RPF) datagen --config configs/experiments/datagen/houses32.toml
	$(RPF) datagen --config configs/datagen/default-val.toml

# The default network on the 32 houses, from scratch.
train-houses32: data-houses32
	$(RPF) train --config configs/experiments/train/houses32.toml --out runs/houses32 --resume

# The same data and network with the auxiliary pointer loss
# (configs/experiments/train/houses32-pointer.toml), and RPF without visual memory
# trained the same way for the comparison.
train-pointer: data-houses32
	$(RPF) train --config configs/experiments/train/houses32-pointer.toml --out runs/pointer --resume
	$(RPF) train --config configs/experiments/train/houses32-pointer.toml --variant no-visual-memory --set steps=$(NVM_POINTER_STEPS) --out runs/pointer-no-visual-memory --resume
NVM_POINTER_STEPS ?= 600

# One DAgger round: roll-outs of the runs/houses32 model mixed with the
# expert (beta 0.5) on new references in the 32 training houses, then the
# runs/pointer model continued on them.
DAGGER_POLICY ?= runs/houses32/model
train-dagger: train-houses32 train-pointer
	$(RPF) datagen --config configs/experiments/datagen/houses32-dagger1.toml --policy-checkpoint $(DAGGER_POLICY) --beta 0.5
	$(RPF) train --config configs/experiments/train/pointer-dagger1.toml --out runs/pointer-dagger1 --resume

# The second round: roll-outs of the first round's final weights (its
# checkpoint; its model/ is its lowest validation loss, step 100), beta 0.3,
# then those weights continued on them, keeping the final ones.
train-dagger2: train-dagger
	$(RPF) datagen --config configs/experiments/datagen/houses32-dagger2.toml --policy-checkpoint runs/pointer-dagger1/checkpoint/model --beta 0.3
	$(RPF) train --config configs/experiments/train/pointer-dagger2.toml --out runs/pointer-dagger2 --resume

# DAgger as one stage (configs/experiments/dagger/default.toml): runs/default is round 0;
# each round rolls out the previous round's model mixed with the expert,
# labels every visited pose and continues the model on the data of all
# rounds so far. Resumable: run it again after an interruption.
dagger: train-default
	$(RPF) dagger --config configs/experiments/dagger/default.toml --out runs/dagger

# DAgger from scratch on the 32 training houses with the controller's
# feedback, the pointer clamp and loss, and stay labels within 0.4 m
# (configs/experiments/dagger/houses32-feedback.toml): round 0 trains 1,000 steps, then
# twelve rounds; about 75 min on 2 cores. results/runs/feedback holds its records.
dagger-feedback: scenes
	$(RPF) datagen --config configs/datagen/houses32-stay.toml
	$(RPF) datagen --config configs/datagen/default-val.toml
	$(RPF) dagger --config configs/experiments/dagger/houses32-feedback.toml --out runs/feedback

# After dagger-feedback: round 23 (its best validation round) trained 3,000
# more steps on all rounds' data, then its controller 15,000 steps with phi
# frozen on cached features, then DAgger rounds with phi frozen.
train-feedback-long: dagger-feedback
	$(RPF) train --config configs/experiments/train/feedback-long.toml --out runs/feedback-long --resume

train-frozen: train-feedback-long
	$(RPF) train --config configs/experiments/train/feedback-frozen.toml --out runs/feedback-frozen --resume

dagger-frozen: train-frozen
	$(RPF) dagger --config configs/experiments/dagger/houses32-frozen.toml --out runs/frozen
	$(RPF) train --config configs/experiments/train/frozen-long.toml --out runs/frozen-long --resume

# The visual memory's share on equal terms: fresh RPF and no-visual-memory
# controllers on the long run's frozen phi, same data, same steps.
train-frozen-fresh: train-feedback-long
	$(RPF) train --config configs/experiments/train/frozen-fresh-rpf.toml --out runs/frozen-fresh-rpf --resume
	$(RPF) train --config configs/experiments/train/frozen-fresh-nvm.toml --out runs/frozen-fresh-nvm --resume

# A wider controller (GRU 256) and its twin without visual memory, trained
# the same way and as long on the long run's frozen phi: 15,000 steps on
# the data of every frozen-phi round (round 0 of each DAgger run), then
# DAgger rounds of their own on the same new references (three homing
# episodes in four), then 6,000 more steps on all their data.
dagger-wide: dagger-frozen
	$(RPF) dagger --config configs/experiments/dagger/houses32-wide-rpf.toml --out runs/wide-rpf-dagger
	$(RPF) train --config configs/experiments/train/wide-long-rpf.toml --out runs/wide-long-rpf --resume
	$(RPF) dagger --config configs/experiments/dagger/houses32-wide-nvm.toml --out runs/wide-nvm-dagger
	$(RPF) train --config configs/experiments/train/wide-long-nvm.toml --out runs/wide-long-nvm --resume

dagger-localize: scenes
	$(RPF) datagen --config configs/datagen/houses32-stay.toml
	$(RPF) datagen --config configs/datagen/default-val.toml
	$(RPF) dagger --config configs/experiments/dagger/houses32-localize.toml --out runs/localize

clean-data:
	rm -rf datasets/scenes datasets/default datasets/default-val
