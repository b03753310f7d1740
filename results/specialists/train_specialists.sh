#!/usr/bin/env bash
# Trains one specialist per room type (the Ours-Final schedule of `ifr reproduce --preset cpu`: 5 loops x
# 1,000 interactions, cpu preset, PPO release setting, seed $SEED or 0) on a stack of a worktree's code.
# Usage: [SEED=0] train_specialists.sh WORKTREE ROOM [ROOM...]   (WORKTREE: a `git worktree` at the commit to train with)
# Resumable: each run has a fixed id, and `ifr run start` with a known id returns the same run.
# Ran: bathroom at commit 2f736c1 (/work/train); bedroom, kitchen, living_room at 8fb0f89 (/work/train2).
set -u
seed=${SEED:-0}
tree=$1; shift
cd "$tree"
export PYTHONPATH=$tree IFR_VAR_DIR=$tree/var IFR_DATA_DIR=$tree/var/data
export IFR_ENV_PORT=18001 IFR_MODEL_PORT=18002 IFR_ORCH_PORT=18003 IFR_EVALUATOR_PORT=18004 IFR_REDIS_PORT=16390
export IFR_ENV_URL=http://127.0.0.1:18001 IFR_MODEL_URL=http://127.0.0.1:18002 IFR_ORCH_URL=http://127.0.0.1:18003 IFR_EVALUATOR_URL=http://127.0.0.1:18004
IFR="/work/main/.venv/bin/python -m services.cli.main"
echo "== $(date -u +%FT%TZ) commit $(git rev-parse HEAD) on $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2)"
for room in bathroom bedroom kitchen living_room; do
  $IFR data generate --room-type $room --split train 2>/dev/null | tail -1 || exit 1
done
$IFR up || exit 1
for room in "$@"; do
  echo "== $(date -u +%FT%TZ) $room"
  $IFR run start --room-type $room --net-preset cpu --seed $seed --run-id spec-$room-s$seed --no-wait
  $IFR run status spec-$room-s$seed --follow 2>/dev/null | grep -v '^\s*$' | tail -12 || true
  $IFR run status spec-$room-s$seed --json > var/spec-$room-s$seed.json
  echo "== $(date -u +%FT%TZ) $room done: $(python3 -c "import json;d=json.load(open('var/spec-$room-s$seed.json'));print(d['status'], d.get('model_version'), d.get('validation_f1'))")"
done
