# rsrl — the commands of the README. Every target sets up first if needed (idempotent, seconds
# when nothing changed) and keeps DDS on this machine.
SHELL := /bin/bash
.DEFAULT_GOAL := help

# DDS never leaves the machine in tests, benchmarks, CI and the demo; each target gets a
# domain id of its own so it cannot meet a graph a user has running.
RUN = source env.sh && export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST &&

.PHONY: help setup build demo test test-fast lint bench clean

help:
	@echo "make demo    train an agent over ROS topics, evaluate it at pole lengths 0.2..0.8, print the risk table"
	@echo "make test    run the test suite (sets up first)"
	@echo "make lint    ruff (whole repo) and mypy (the pure cores)"
	@echo "make test-fast  the tests that need no ROS graph (seconds to a minute)"
	@echo "make setup   create .venv, install pinned packages, colcon-build ros_ws/ (idempotent)"
	@echo "make bench   run every benchmark in bench/ and write bench/out/bench.json"
	@echo "make clean   remove ros_ws build outputs (keeps .venv and bags/)"

setup:
	@bash scripts/setup.sh

build: setup

demo: setup
	@$(RUN) export ROS_DOMAIN_ID=$${ROS_DOMAIN_ID_DEMO:-43} && rsrl demo $(ARGS)

# Two pytest-xdist workers, one per core, each with a DDS domain of its own (tests/conftest.py);
# a test file stays on one worker (its module-scoped graphs and Ray cluster are not shared).
# PYTEST_WORKERS=0 runs everything in this process.
PYTEST_WORKERS ?= 2
XDIST = $(if $(filter 0,$(PYTEST_WORKERS)),-p no:xdist,-n $(PYTEST_WORKERS) --dist loadfile)

test: setup
	@$(RUN) python -m pytest tests $(XDIST) $(PYTEST_ARGS)

# mypy checks these pure modules (no rclpy); the rest of the cores is checked by ruff only for now.
MYPY_FILES = src/rsrl_agent_node/rsrl_agent_node/algorithms/reference.py \
	src/rsrl_agent_node/rsrl_agent_node/algorithms/defaults.py src/rsrl_agent_node/rsrl_agent_node/algorithms/rng.py \
	src/rsrl_agent_node/rsrl_agent_node/algorithms/checkpoint.py src/rsrl_agent_node/rsrl_agent_node/stop_rule.py \
	src/rsrl_agent_node/rsrl_agent_node/episode_stats.py src/rsrl_env_node/rsrl_env_node/vector_env.py \
	src/rsrl_env_node/rsrl_env_node/cartpole.py src/rsrl_env_node/rsrl_env_node/acrobot.py \
	src/rsrl_env_node/rsrl_env_node/lockstep.py src/rsrl_eval_node/rsrl_eval_node/stream_keys.py \
	src/rsrl_common/rsrl_common/env_spec.py src/rsrl_common/rsrl_common/dds_domain.py src/rsrl_common/rsrl_common/cdr.py src/rsrl_research/rsrl_research/compare.py \
	src/rsrl_research/rsrl_research/presets.py src/rsrl_research/rsrl_research/figures.py src/rsrl_research/rsrl_research/authors_plot.py src/rsrl_research/rsrl_research/inference.py src/rsrl_research/rsrl_research/survival.py src/rsrl_research/rsrl_research/run_data.py \
	src/rsrl_agent_node/rsrl_agent_node/algorithms/agents.py src/rsrl_agent_node/rsrl_agent_node/algorithms/batched_adam.py \
	src/rsrl_agent_node/rsrl_agent_node/local_loop.py src/rsrl_agent_node/rsrl_agent_node/algorithms/policy.py \
	src/rsrl_agent_node/rsrl_agent_node/protocol.py src/rsrl_agent_node/rsrl_agent_node/algorithms/weights.py \
	src/rsrl_eval_node/rsrl_eval_node/risk_metrics.py src/rsrl_eval_node/rsrl_eval_node/report.py \
	src/rsrl_eval_node/rsrl_eval_node/sweep_plan.py src/rsrl_eval_node/rsrl_eval_node/bag_writer.py \
	src/rsrl_eval_node/rsrl_eval_node/bag_reader.py src/rsrl_research/rsrl_research/claims.py \
	src/rsrl_research/rsrl_research/engine.py src/rsrl_research/rsrl_research/group_spec.py \
	src/rsrl_research/rsrl_research/checkpoints.py src/rsrl_research/rsrl_research/progress.py \
	src/rsrl_research/rsrl_research/sweep.py \
	src/rsrl_research/rsrl_research/ray_sweep.py src/rsrl_agent_node/rsrl_agent_node/env_sync.py \
	src/rsrl_env_node/rsrl_env_node/env_kinds.py src/rsrl_env_node/rsrl_env_node/pendulum.py \
	src/rsrl_env_node/rsrl_env_node/mujoco_tasks.py src/rsrl_bringup/rsrl_bringup/drawing_continuous.py

lint: setup
	@$(RUN) ruff check . && mypy $(MYPY_FILES)

test-fast: setup
	@$(RUN) python -m pytest tests -m "not ros" $(XDIST) $(PYTEST_ARGS)

bench: setup
	@$(RUN) python bench/run_all.py $(ARGS)

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log ros_ws/last_build.log .setup-stamps/build
