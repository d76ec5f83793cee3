# smach_recovery — the two commands of the README:
#   make demo   set up if needed, then run the kitting task on the mock Baxter
#   make test   set up if needed, then run every pytest, every rostest and the install-space check
SHELL := /bin/bash
.PHONY: setup demo test test-unit test-ros test-install bench clean

setup:
	@tools/setup.sh

demo: setup
	@tools/run_demo.sh $(DEMO_ARGS)

test: setup
	@tools/run_tests.sh

test-unit: setup
	@tools/run_tests.sh unit

test-ros: setup
	@tools/run_tests.sh ros

test-install: setup
	@tools/run_tests.sh install

clean:
	rm -rf .catkin_ws .catkin_ws_install demo_output
