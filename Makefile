# fourcnet: the two commands. `make demo` runs a default trial; `make test` runs the checks.
# Both create .venv on first use. The CPU build of PyTorch is installed first, so the
# package's torch range is already satisfied and pip never pulls a CUDA build.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.fourcnet-installed
TORCH ?= torch==2.13.0

.PHONY: demo test install lint clean screenshots

demo: $(STAMP)
	$(VENV)/bin/fourcnet run

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(VENV)/bin/pytest

install: $(STAMP)

# Web-viewer screenshots docs/figures/viewer_{default,hilly4}.png, each checked to show the
# viewer with its maps (headless Chromium from Debian's packages, installed when missing).
screenshots: $(STAMP)
	@command -v chromium >/dev/null 2>&1 || test -x /usr/bin/chromium || { S=$$([ "$$(id -u)" = 0 ] || echo sudo); $$S apt-get update && $$S apt-get install -y chromium; }
	$(PY) tools/screenshots.py

PLUGIN := examples/plugin

$(STAMP): pyproject.toml setup.py Makefile requirements-nodeps.txt $(PLUGIN)/pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip "setuptools>=77"
	$(PY) -m pip install --quiet '$(TORCH)'
	$(PY) -m pip install --quiet -e '.[dev]'
	# These two depend on torch/torchvision: --no-deps keeps the CPU torch and skips
	# torchvision (neither package is imported directly; see predictor/perceptual.py).
	$(PY) -m pip install --quiet --no-deps -r requirements-nodeps.txt
	# The example plugin package: the tests run its predictor and planner through the
	# entry points, as any pip-installed plugin.
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e $(PLUGIN)
	touch $@

clean:
	rm -rf $(VENV) runs/out

# Reproduce the shipped small-preset weights (about 8 hours on 2 cores; see docs/training.md).
.PHONY: weights
weights: $(STAMP)
	$(VENV)/bin/fourcnet data generate --preset small --out data/small
	$(VENV)/bin/fourcnet train cmtp --minutes 6 --promote
	# unet-reg trains for an hour. The shipped obstacle head and map networks (below) were
	# trained from the 12-minute unet-reg (assets/weights/unet_reg_small.* at commit 2982f5b):
	# a head trained from the hour's overfits (docs/training.md).
	$(VENV)/bin/fourcnet train reg --minutes 60 --steps 1000000 --promote
	$(VENV)/bin/fourcnet train mpn --variant 4cnet --minutes 120 --steps 1000000 --promote
	$(VENV)/bin/fourcnet train obstacle --minutes 15 --promote
	$(VENV)/bin/fourcnet data from-trials runs/trial_data.toml --out data/trials
	$(VENV)/bin/fourcnet train map --data data/small --mix data/trials --mix-repeat 3 --minutes 50 --promote
	$(VENV)/bin/fourcnet data predicted --map-stem map_net --data data/small --out data/small-pm-map
	$(VENV)/bin/fourcnet train cn --pm-data data/small-pm-map --minutes 12 --promote
	$(VENV)/bin/fourcnet data generate --family garden --count 4000 --seed 1 --out data/garden
	$(VENV)/bin/fourcnet train map --finetune --data data/small --mix data/garden --mix-repeat 2 --lr 1e-4 --minutes 50 --precision fp32 --promote
	$(VENV)/bin/fourcnet train map --finetune --finetune-from map_net_ft --edge-weight 0.1 --data data/small --mix data/garden --mix-repeat 2 --lr 1e-4 --minutes 50 --precision fp32 --promote
	$(VENV)/bin/fourcnet train mpn --variant paper --minutes 120 --steps 1000000 --promote
	$(VENV)/bin/fourcnet train aem --minutes 60 --steps 1000000 --promote
	$(VENV)/bin/fourcnet train taem --minutes 60 --steps 1000000 --promote
