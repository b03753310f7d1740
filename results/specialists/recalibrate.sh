#!/usr/bin/env bash
# Ran 2026-12-22 13:58-14:06 UTC at 3820220 (beta calibration among the maps). Refit every shipped model's calibration with the current code (beta calibration among the choices), on a
# fresh serve stack of /work/main (ports 2800x), then check what is served (results/served_model.json).
set -eu
cd /work/main
PY=/work/main/.venv/bin/python
export IFR_VAR_DIR=/work/serve/var IFR_DATA_DIR=/work/train3/var/data IFR_MODEL_SHIPPED_DIR=/work/main/services/model/shipped
export IFR_ENV_PORT=28001 IFR_MODEL_PORT=28002 IFR_ORCH_PORT=28003 IFR_EVALUATOR_PORT=28004 IFR_REDIS_PORT=26390
export IFR_ENV_URL=http://127.0.0.1:28001 IFR_MODEL_URL=http://127.0.0.1:28002 IFR_ORCH_URL=http://127.0.0.1:28003 IFR_EVALUATOR_URL=http://127.0.0.1:28004
export IFR_MODEL_INFERENCE_PER_MINUTE=100000 IFR_MODEL_INFERENCE_BURST=1000
IFR="$PY -m services.cli.main"
$IFR down > /dev/null || true
rm -rf /work/serve/var/models
$IFR up
for room in bathroom bedroom kitchen living_room; do
  version=$(python3 -c "import json;print(json.load(open('services/model/shipped/$room/card.json'))['version'])")
  echo "== $(date -u +%FT%TZ) calibrate $room $version"
  $IFR model calibrate "$version" --room-type $room
done
default=$(python3 -c "import json;print(json.load(open('services/model/shipped/default/card.json'))['version'])")
echo "== $(date -u +%FT%TZ) calibrate default $default"
$IFR model calibrate "$default"
for route in default bathroom bedroom kitchen living_room; do
  version=$(python3 -c "import json;print(json.load(open('services/model/shipped/$route/card.json'))['version'])")
  $PY -m services.model.shipped "$version" --store /work/serve/var/models --out services/model/shipped/$route --refresh-card > /dev/null
done
echo "== $(date -u +%FT%TZ) check"
$IFR model check --scenes 20 --budget-fraction 0.2 --out results/served_model.json
echo "== $(date -u +%FT%TZ) done"
