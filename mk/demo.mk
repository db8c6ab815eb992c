# make demo: the paper's experiment (Calinon & Billard 2007, 3.1-3.3) on sample_data/, into out/.
#
# For each gesture folder sample_data/NN-name/: ingest the six demonstrations (1-3 motion
# sensors, 4-6 kinesthetic), fit model 1 on the first, update it with the next five (direct
# and generative, in two model files), reproduce and render the final models; run the
# evaluation protocol over all gestures (Table 1, Fig. 3 to 6); classify a held-back
# demonstration of each gesture among the ten final models; write out/REPORT.md and
# out/index.html. Every output is a file target, so `make -j2 demo` runs the gestures in
# parallel and a second `make demo` does nothing. Logic lives in the package; recipes only
# call gesturecli. See docs/sample-data.md.

SD   := sample_data
OUT  := out
SEED := 1
# Gesture folders (NN-name); the folder name is also the gesture label in out/.
GESTURE_DIRS ?= $(sort $(patsubst $(SD)/%/,%,$(wildcard $(SD)/[0-9][0-9]-*/)))
SLOTS := 1 2 3 4 5 6

INGEST       = $(GCLI) ingest --quiet --trim-still --gesture $*
# The demonstrator holds the neutral pose for 0.4-0.5 s before each sensor recording, facing the
# world's x axis (docs/sample-data.md): --heading world says so (gesture 08 barely bends the elbows,
# so the default heading estimate from the hinges would refuse it).
INGEST_SENSE = $(INGEST) --calibration-frames 40 --heading world

DEMOS      := $(foreach g,$(GESTURE_DIRS),$(foreach i,$(SLOTS),$(OUT)/$(g)/demo-$(i).h5))
MODELS     := $(foreach m,direct generative,$(foreach g,$(GESTURE_DIRS),$(OUT)/$(g)/$(m).h5))
GIFS       := $(foreach g,$(GESTURE_DIRS),$(OUT)/$(g)/generative.gif)
ANGLES     := $(foreach g,$(GESTURE_DIRS),$(OUT)/$(g)/angles.png)
TRAJS      := $(foreach m,direct generative,$(foreach g,$(GESTURE_DIRS),$(OUT)/$(g)/$(m)-trajectory.csv))
CLASSIFIED := $(foreach m,direct generative,$(foreach g,$(GESTURE_DIRS),$(OUT)/$(g)/classify-$(m).json))
PROTOCOL   := $(OUT)/protocol/results.json $(OUT)/protocol/tables.md $(OUT)/protocol/tables.csv

demo: $(OUT)/REPORT.md

sample-data: $(STAMP)
	$(GCLI) sample-data $(SD) --seed 0

.SECONDEXPANSION:
.DELETE_ON_ERROR:
# Keep the intermediate files (model 1, the held-back demonstrations) so a second run does nothing.
.SECONDARY:

# --- ingest: the real readers on the real formats ------------------------------------------
$(OUT)/%/demo-1.h5: $(SD)/%/1-imu/metadata.yaml $(SD)/%/1-imu/1-imu.mcap $(STAMP)
	@mkdir -p $(@D)
	$(INGEST_SENSE) $(SD)/$*/1-imu -o $@

$(OUT)/%/demo-2.h5: $$(wildcard $(SD)/$$*/2-xsens/MT_*.txt) $(SD)/xsens-sensors.toml $(STAMP)
	@mkdir -p $(@D)
	$(INGEST_SENSE) $(SD)/$*/2-xsens --skeleton $(SD)/xsens-sensors.toml -o $@

$(OUT)/%/demo-3.h5: $(SD)/%/3-imu.bag $(STAMP)
	@mkdir -p $(@D)
	$(INGEST_SENSE) $< -o $@

$(OUT)/%/demo-4.h5: $(SD)/%/4-joints.bag $(STAMP)
	@mkdir -p $(@D)
	$(INGEST) $< -o $@

$(OUT)/%/demo-5.h5: $(SD)/%/5-joints/metadata.yaml $(SD)/%/5-joints/5-joints.mcap $(STAMP)
	@mkdir -p $(@D)
	$(INGEST) $(SD)/$*/5-joints -o $@

$(OUT)/%/demo-6.h5: $(SD)/%/6-joints.bag $(STAMP)
	@mkdir -p $(@D)
	$(INGEST) $< -o $@

# The held-back demonstrations (slot 7, motion sensors) are not committed: the generator writes
# them from the same seed.
$(OUT)/heldback/manifest.json: $(SD)/manifest.json $(STAMP)
	$(GCLI) sample-data $(OUT)/heldback --seed 0 --held-back --quiet

$(OUT)/%/heldback.h5: $(OUT)/heldback/manifest.json
	@mkdir -p $(@D)
	$(INGEST_SENSE) $(OUT)/heldback/$*/7-heldback-imu -o $@

# --- models: fit on demonstration 1, then update with 2..6, one chain per method ------------
$(OUT)/%/model-1.h5: $(OUT)/%/demo-1.h5
	$(GCLI) fit $< -o $@ --seed $(SEED) --gesture $* --quiet

# Every update must be recognised by the model it refines (no --force): the default threshold
# is calibrated on each model (docs/method.md#recognition).
# The chain works on a temporary copy, so an interrupted chain leaves no half-updated model.
define update_chain
cp $< $@.tmp.h5
$(GCLI) update $@.tmp.h5 $(OUT)/$*/demo-2.h5 --method $(1) --seed 2 --quiet
for i in 3 4 5 6; do \
  $(GCLI) update $@.tmp.h5 $(OUT)/$*/demo-$$i.h5 --method $(1) --seed $$i --quiet || exit 1; \
done
rm -f $@.tmp.h5.lock
mv $@.tmp.h5 $@
endef

UPDATE_DEMOS := $(foreach i,2 3 4 5 6,$(OUT)/%/demo-$(i).h5)

$(OUT)/%/direct.h5: $(OUT)/%/model-1.h5 $(UPDATE_DEMOS)
	$(call update_chain,direct)

$(OUT)/%/generative.h5: $(OUT)/%/model-1.h5 $(UPDATE_DEMOS)
	$(call update_chain,generative)

$(OUT)/%-trajectory.csv: $(OUT)/%.h5
	$(GCLI) reproduce $< -o $@ --quiet

# Fig. 7: the final generative model played on the robot beside demonstration 1, with the hand
# paths (generative-hand-paths.png / .csv are written by the same command).
$(OUT)/%/generative.gif: $(OUT)/%/generative.h5 $(OUT)/%/demo-1.h5
	$(GCLI) render $< -o $@ --beside $(OUT)/$*/demo-1.h5 --hand-paths --quiet

# The six demonstrations' joint angles over time, with the final generative model's GMR.
$(OUT)/%/angles.png: $(OUT)/%/generative.h5 $(OUT)/%/demo-1.h5 $(UPDATE_DEMOS)
	$(GCLI) plot $(foreach i,$(SLOTS),$(OUT)/$*/demo-$(i).h5) --model $< -o $@ --quiet

# --- recognition of the held-back demonstrations among the ten final models ----------------
# Exit code 6 (not recognised by any model) is a result for the report, not a failure.
define classify_among
$(GCLI) classify $< $(foreach g,$(GESTURE_DIRS),$(OUT)/$(g)/$(1).h5) --json > $@.tmp || test $$? -eq 6
mv $@.tmp $@
endef

$(OUT)/%/classify-direct.json: $(OUT)/%/heldback.h5 $(filter %/direct.h5,$(MODELS))
	$(call classify_among,direct)

$(OUT)/%/classify-generative.json: $(OUT)/%/heldback.h5 $(filter %/generative.h5,$(MODELS))
	$(call classify_among,generative)

# --- the evaluation protocol over all gestures (Table 1, Fig. 3 to 6) ----------------------
PROTOCOL_ARGS = $(DEMOS) --seed $(SEED) --quiet

$(OUT)/protocol/results.json: $(DEMOS)
	@mkdir -p $(@D)/figures
	$(GCLI) evaluate protocol $(PROTOCOL_ARGS) --format json -o $@ --plot $(@D)/figures

$(OUT)/protocol/tables.md: $(DEMOS)
	@mkdir -p $(@D)
	$(GCLI) evaluate protocol $(PROTOCOL_ARGS) --format markdown -o $@

$(OUT)/protocol/tables.csv: $(DEMOS)
	@mkdir -p $(@D)
	$(GCLI) evaluate protocol $(PROTOCOL_ARGS) --format csv -o $@

# --- the report ----------------------------------------------------------------------------
$(OUT)/REPORT.md: $(PROTOCOL) $(MODELS) $(TRAJS) $(GIFS) $(ANGLES) $(CLASSIFIED) gesturecli/demo_report.py
	$(BIN)/python -m gesturecli.demo_report $(OUT) $(GESTURE_DIRS)
