# One entry point for users and CI. `make demo` and `make test` set everything up on a fresh machine.
SHELL := /bin/bash
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup up down logs status demo test test-fast lint compose-check images bench clean docs

# setup.py and the C file: the sampling kernel is compiled by the install
$(STAMP): pyproject.toml setup.py services/nets/_sampling.c
	@command -v $(PY) >/dev/null || { echo "need $(PY) (Python 3.11) on PATH"; exit 1; }
	@command -v cc >/dev/null && $(PY) -c "import os, sysconfig; assert os.path.exists(sysconfig.get_paths()['include'] + '/Python.h')" 2>/dev/null || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "a C compiler or Python's headers are missing (the sampling kernel is compiled): installing gcc and $(PY)-dev..."; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc $(PY)-dev; \
	  else echo "need a C compiler and Python's headers: sudo apt-get install gcc $(PY)-dev"; exit 1; fi; }
	@test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch is pinned to 2.13.0 in pyproject.toml: the CPU build; anything else pulls CUDA
	$(BIN)/pip install -q -e '.[dev]'
	@touch $(STAMP)

setup: $(STAMP)
	@$(BIN)/python -c "from services.stack.redis_server import find_redis_server as f; print('redis-server:', f())"

up: setup
	$(BIN)/ifr up

down:
	@if [ -x $(BIN)/ifr ]; then $(BIN)/ifr down; else echo "nothing to stop (no venv)"; fi

logs:
	$(BIN)/ifr logs

# works on a fresh clone too: nothing is installed just to say nothing runs
status:
	@if [ -x $(BIN)/ifr ]; then $(BIN)/ifr status; else echo "not set up yet (no $(VENV)): run \`make up\`"; exit 1; fi

# The main job: the stack, its status, then one test scene played end to end like a robot would.
demo: up
	$(BIN)/ifr status
	$(BIN)/ifr demo

lint: setup
	$(BIN)/ruff check services tests bench
	$(BIN)/mypy

# Compose reads its secrets from .env; make one from the local stack's (gitignored, mode 600).
.env: $(STAMP)
	@$(BIN)/python -c "from services.stack.local import LocalStack as S; s=S().secrets(); \
	open('.env','w').write(''.join(f'{k}={v}\n' for k,v in s.items()))" && chmod 600 .env

# docker-compose is installed when missing, as redis-server is for `make up` (Debian's package, as root)
compose-check: setup .env
	@command -v docker-compose >/dev/null || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "docker-compose missing: installing Debian's package (apt-get install docker-compose)..."; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq docker-compose; \
	  else echo "need docker-compose: sudo apt-get install docker-compose"; exit 1; fi; }
	docker-compose config -q && echo "docker-compose.yml: valid"

# The three service images on their one shared base image (built first).
images: .env
	docker-compose build base
	docker-compose build env model orchestrator evaluator

# The docs site (docs/, mkdocs.yml) into var/site/: --strict fails on any warning, a broken link or anchor
# included; then every docs/ page (and #anchor) the README links to must exist in the built site.
docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d var/site
	@$(BIN)/python -c "import pathlib, re, sys; links = sorted(set(re.findall(r'\]\((docs/[^)\s]+\.md)(#[^)\s]*)?\)', pathlib.Path('README.md').read_text()))); \
	bad = [p + a for p, a in links if not pathlib.Path(p).is_file() or a and f'id=\"{a[1:]}\"' not in pathlib.Path('var/site', p[5:-3] + '.html').read_text()]; \
	print(f'README.md: {len(links)} links into docs/, ' + ('broken: ' + ', '.join(bad) if bad else 'all resolve')); \
	sys.exit(1 if bad or not links else 0)"

# The README's test command: the docs site, lint, the compose file, then every suite (slow ones included).
test: setup docs lint compose-check
	$(BIN)/pytest -q

# Day-to-day: skip the suites marked slow.
test-fast: setup
	$(BIN)/pytest -q -m "not slow"

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean: down
	rm -rf var .pytest_cache .mypy_cache .ruff_cache
