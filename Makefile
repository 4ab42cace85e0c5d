# manip_dynamics: every target does its own set-up (scripts/setup.sh is quick when nothing changed).
SHELL := /bin/bash
.DEFAULT_GOAL := test

# Every command that starts ROS keeps DDS discovery on loopback.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: setup build test clean demo run bench soak

## setup: venv with the pinned ROS 2 Jazzy wheels, the venv fixes, colcon build of what changed
setup:
	bash scripts/setup.sh

## build: the same, rebuilding both packages even if their inputs did not change
build:
	bash scripts/setup.sh --rebuild

## test: set up, then run the whole pytest suite and the docstring examples of every module of
## the package (--doctest-modules; from the package folder, where the examples' config/ paths
## lead). The ROS modules are imported too: in-env makes rclpy and the messages importable.
## The tests run in TEST_WORKERS pytest-xdist workers (default 2: most of a test's time is
## waiting on DDS and on node processes). Each run picks its own ROS_DOMAIN_ID (odd, from the
## shell's PID; set ROS_DOMAIN_ID to choose) and worker k uses that + k (tests/conftest.py),
## so parallel runs on one machine do not cross-talk.
TEST_WORKERS ?= 2
test: setup
	cd manip_dynamics && ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( 1 + $$$$ % 50 * 2 ))} \
	  ROS_PYTHON_CHECK_FIELDS=1 ../scripts/in-env python -m pytest -q --doctest-modules \
	  -n $(TEST_WORKERS) tests manip_dynamics msg_adapters

## clean: remove colcon's build/, install/ and log/ (the venv stays; rm -rf .venv for that too)
clean:
	rm -rf build install log

## demo: set up, start the node on the PUMA 560 in its own process, drive it along a trajectory,
## call every service, print what it says and write PNG plots to demo_output/
demo: setup
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( 1 + $$$$ % 100 ))} scripts/in-env python scripts/demo.py \
	  --executable install/manip_dynamics/lib/manip_dynamics/manip_dynamics_node

## run: set up, then run the installed node on the PUMA 560 by itself (config/puma560.yaml names
## the shipped URDF by package://), in the foreground until Ctrl-C. It is for people, not for
## test isolation: it runs on the shell's ROS_DOMAIN_ID, else on ROS's default (0), so that
## any other shell, tool or node finds it with the same setting.
run: setup
	@if [ -n "$${ROS_DOMAIN_ID:-}" ]; then domain="ROS_DOMAIN_ID=$$ROS_DOMAIN_ID (the shell's)"; \
	  else domain="ROS's default domain 0 (ROS_DOMAIN_ID is not set)"; fi; \
	  echo "manip_dynamics on the PUMA 560, on $$domain; stop it with Ctrl-C."; \
	  echo "Call it from another shell with the same ROS_DOMAIN_ID (the README's client example):"; \
	  echo "  scripts/in-env python scripts/client_example.py"; \
	  exec scripts/in-env \
	    install/manip_dynamics/lib/manip_dynamics/manip_dynamics_node --ros-args \
	    --params-file install/manip_dynamics/share/manip_dynamics/config/puma560.yaml

## bench: set up, then the benchmark suite (library against Pinocchio, node against a bare rclpy
## floor, measured in the same run); prints medians, spread and ratios. Not part of make test.
bench: setup
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( 1 + $$$$ % 100 ))} scripts/in-env python scripts/bench.py

## soak: set up, then the 10-minute run at 1 kHz with services called once a second and the
## mixed load (payload, long trajectories, retiming, identification, parameter and model
## changes, malformed joint_states) beside them (RSS, its slope, and
## latency percentiles over time). Not part of make test.
soak: setup
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( 1 + $$$$ % 100 ))} scripts/in-env python scripts/soak.py --mixed
