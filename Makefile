# smach_recovery — the two commands of the README:
#   make demo   set up if needed, then run the kitting task on the mock Baxter
#   make test   set up if needed, then run every pytest and every rostest
SHELL := /bin/bash
.PHONY: setup demo test test-unit test-ros bench clean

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

clean:
	rm -rf .catkin_ws demo_output
