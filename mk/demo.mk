# The main job on the shipped sample data (interim: fit + reproduce on sample_data/core/).
OUT := out

demo: $(OUT)/wave.h5 $(OUT)/wave-trajectory.csv
	$(GCLI) info $(OUT)/wave.h5

$(OUT)/wave.h5: $(STAMP) $(wildcard sample_data/core/wave-*.csv)
	mkdir -p $(OUT)
	$(GCLI) fit sample_data/core/wave-1.csv -o $@ --seed 1
	$(GCLI) update $@ sample_data/core/wave-2.csv --method direct
	$(GCLI) update $@ sample_data/core/wave-3.csv --method generative --seed 1

$(OUT)/wave-trajectory.csv: $(OUT)/wave.h5
	$(GCLI) reproduce $< -o $@
