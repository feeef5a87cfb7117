# tspfl: the two commands are `make demo` and `make test`; both run the
# setup first (it skips whatever is already up to date).
SHELL := /bin/bash

.PHONY: all setup test demo clean

all: test

setup:
	@tools/setup.sh

test: setup
	@tools/test.sh

demo: setup
	@tools/demo.sh $(ARGS)

# Removes the environment and everything built into it (not your bags/).
clean:
	rm -rf .venv build install log
