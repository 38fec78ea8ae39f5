# The two commands of the README: `make demo` and `make test`. Each creates or refreshes .venv from the
# pinned lock by itself (a second run skips the install when nothing changed).

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PACKAGES := $(addprefix ros_ws/src/,hopper_core hopper_experiments hopper_ros hopper_sim raibert_controller q_scheduler hopper_bringup)
PACKAGE_FILES := $(wildcard $(foreach p,$(PACKAGES),$(p)/setup.py $(p)/setup.cfg $(p)/package.xml))
PIP := $(PY) -m pip --disable-pip-version-check --no-input -q

.PHONY: demo test bench reproduce wear headroom learn imitate modes bandit adapt lint urdf lock clean venv

venv: $(STAMP)

$(STAMP): requirements.txt $(PACKAGE_FILES)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "installing pinned requirements into $(VENV)"
	$(PIP) install -r requirements.txt
	$(PIP) install --no-deps --no-build-isolation $(foreach p,$(PACKAGES),-e $(p))
	@touch $(STAMP)

# `make demo`: the demo scenario (two speed steps and a kick) with the shipped learned schedule, so the hop table and
# gains.png show the gains moving with the operating point. `make demo SCHEDULE=` runs the hand-tuned gains
# instead; `make demo SCENARIO=push SCHEDULE=` another scenario; `make demo SCENARIO= SCHEDULE=` the report's test set.
SCENARIO ?= demo
SCHEDULE ?= demo
demo: $(STAMP)
	$(VENV)/bin/hopper demo $(if $(SCENARIO),--scenario $(SCENARIO)) $(if $(SCHEDULE),--schedule $(SCHEDULE))

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q tests

bench: $(STAMP)
	$(PY) bench/bench_core.py && $(PY) bench/bench_graph.py && $(PY) bench/bench_ray.py

# The report's batch experiments with baselines and CIs: results/reproduce/ (summary.json, tables, figures).
reproduce: $(STAMP)
	$(VENV)/bin/hopper reproduce --out results/reproduce

# Adaptation under wear: fixed, frozen batch-learned and online schedules: results/wear/.
wear: $(STAMP)
	$(VENV)/bin/hopper wear --out results/wear

# How much a gain schedule could win per scenario, before any learning: results/scenarios/ (headroom.json, .md).
headroom: $(STAMP)
	$(VENV)/bin/hopper headroom --out results/scenarios

# Learned schedules on the scenarios against the best fixed gains and the oracle: results/scenarios/learning.json.
learn: $(STAMP)
	$(VENV)/bin/hopper learn --out results/scenarios

# The per-bound oracle imitated, 5 training seeds, one leaf and shrink chosen on their validation episodes together
# (issue 13's target 1): its entries of learning.json, the terrain schedule shipped for policy:=schedule. The oracle's episodes are kept in results/cache/learn (most of the cost).
# From an empty cache 41 min for terrain, about 45 min for speed here (5 x 100 oracle episodes, then validation
# and the held-out runs); IMITATE_SCENARIOS=speed,push,terrain,payload,ground for all.
IMITATE_SCENARIOS ?= terrain
imitate: $(STAMP)
	$(VENV)/bin/hopper learn --learner imitation --scenarios $(IMITATE_SCENARIOS) --out results/scenarios \
		--save-schedules ros_ws/src/hopper_bringup/hopper_bringup/schedules

# Gains per told context mode (ground: a slippery patch under the body or ahead, a fast command), searched on each
# of 5 seeds' training episodes: its entries of learning.json and the ground schedule shipped for policy:=schedule.
modes: $(STAMP)
	$(VENV)/bin/hopper learn --learner modes --scenarios ground --out results/scenarios \
		--save-schedules ros_ws/src/hopper_bringup/hopper_bringup/schedules

# Online, for a fast context: a bandit over ground's designed mode tables (the best fixed gains, and k_foot 0.04, 0.02
# or 0 before a patch), one table per episode by Thompson sampling; 5 seeds each learn on 400 training episodes of
# their own in order, paired with the best fixed gains, and ship their greedy table, looked up in every table's one
# run of the 300 held-out episodes (and at 100 and 200 episodes: the learning curve). Its entry of learning.json;
# the runs are kept in results/cache/learn. From an empty cache 9.8 min here on two otherwise idle cores; from the
# cache, seconds.
bandit: $(STAMP)
	$(VENV)/bin/hopper learn --learner table_bandit --scenarios ground --out results/scenarios

# Retuning under wear by GP-UCB over episodes, against the unchanged gains and the best retune: results/adaptation/.
adapt: $(STAMP)
	$(VENV)/bin/hopper adapt --out results/adaptation

lint: $(STAMP)
	$(PY) -m ruff check .

urdf: $(STAMP)
	$(PY) -m hopper_core.robot.model

# Regenerate the full lock from requirements.in in a scratch venv.
lock:
	rm -rf /tmp/hopper-lock-venv && $(PYTHON) -m venv /tmp/hopper-lock-venv
	/tmp/hopper-lock-venv/bin/pip install -q -r requirements.in
	/tmp/hopper-lock-venv/bin/python tools/freeze_lock.py > requirements.txt

clean:
	rm -rf $(VENV) build install log
