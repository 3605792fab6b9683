# uav-duel: every target sets the workspace up first (setup/setup.sh is idempotent and fast when nothing changed).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
ENV := source setup/env.sh
PYTEST_ARGS ?=
DEMO_ARGS ?=
SWARM_ARGS ?=
PLAY_ARGS ?=

.PHONY: setup demo test swarm play lint bench clean

setup:
	@bash setup/setup.sh

demo: setup  ## the main job: MAPPO trained across ROS nodes on 256 batched arenas, then bag, report, policy file
	@$(ENV) && python -m uav_duel_learner.demo $(DEMO_ARGS)

test: setup  ## the whole test suite
	@$(ENV) && python -m pytest tests $(PYTEST_ARGS)

swarm: setup  ## fly the shipped red team (MAPPO) against scripted blue, record, print win rate and hits
	@$(ENV) && python -m uav_duel_agents.fly ros2_ws/src/uav_duel_agents/config/fly_shipped.yaml $(SWARM_ARGS)

play: setup  ## fly adv1 yourself (keyboard or Foxglove) beside the shipped team against scripted blue, at half speed
	@$(ENV) && python -m uav_duel_agents.play $(PLAY_ARGS)

lint: setup
	@$(ENV) && ruff check . && ruff format --check .

bench: setup
	@$(ENV) && for b in benchmarks/bench_*.py; do echo "== $$b"; python "$$b"; done

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
