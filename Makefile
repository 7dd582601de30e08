# Two commands do all set-up on a fresh machine and are fast when already set up:
#   make demo   -- the main job on the embedded demo data
#   make test   -- the CPU test suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= data/demo

export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
export MPLBACKEND := Agg

.PHONY: demo test install clean-demo

install: $(STAMP)

# Re-install only when the requirements or setup.py change.
$(STAMP): setup.py requirements/runtime.txt requirements/tests.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip wheel setuptools
	$(PY) -m pip install -q -r requirements/runtime.txt -r requirements/tests.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

# The demo (about 6.5 minutes on 2 CPU cores after set-up): data -> infos -> semantic cache (tiny
# random-init teacher) -> stage 1 (baseline) -> stage 2 (TGRIP, loads stage 1) -> IoU / VPQ of
# both on the held-out scene -> pictures of the stage-2 checkpoint (work_dirs/demo_tgrip/
# pictures). See configs/demo/demo_{baseline,tgrip}.py for what it shows and what it cannot.
# Re-runs: data, infos and the cache are kept; training runs with --resume, so a finished stage
# is not trained again (an interrupted one continues); `make clean-demo` starts afresh.
# The demo configs read data/demo (DEMO is only for the data steps).
DEMO_CFG := configs/demo
demo: $(STAMP)
	$(PY) tools/make_demo_data.py --out $(DEMO) --skip-existing
	test -f $(DEMO)/tgrip_infos_val.pkl || \
	    $(PY) tools/create_data.py --data-root $(DEMO) --version v1.0-mini
	$(PY) tools/create_semantic_gt.py $(DEMO_CFG)/demo_tgrip.py --workers 2 --no-progress
	$(PY) tools/train.py $(DEMO_CFG)/demo_baseline.py --resume
	$(PY) tools/train.py $(DEMO_CFG)/demo_tgrip.py --resume
	$(PY) tools/test.py $(DEMO_CFG)/demo_baseline.py work_dirs/demo_baseline/stage1.pth \
	    --table-out work_dirs/demo_baseline/results.txt
	$(PY) tools/test.py $(DEMO_CFG)/demo_tgrip.py \
	    "$$(ls -t work_dirs/demo_tgrip/best_bev_vpq_*.pth | head -n 1)" \
	    --table-out work_dirs/demo_tgrip/results.txt
	$(PY) tools/visualize.py $(DEMO_CFG)/demo_tgrip.py \
	    "$$(ls -t work_dirs/demo_tgrip/best_bev_vpq_*.pth | head -n 1)" \
	    --out-dir work_dirs/demo_tgrip/pictures --num 6 --prompts car truck bus > /dev/null
	@echo; echo "== TGRIP demo on the held-out scene (in %; tiny data, random-init teacher) =="
	@cat work_dirs/demo_baseline/results.txt; echo; cat work_dirs/demo_tgrip/results.txt
	@echo; echo "pictures (cameras, GT | prediction, teacher target | semantic maps):"
	@ls work_dirs/demo_tgrip/pictures/*.png work_dirs/demo_tgrip/pictures/*.gif

test: $(STAMP)
	$(PY) -m pytest tests -q

clean-demo:
	rm -rf $(DEMO) work_dirs/demo*
