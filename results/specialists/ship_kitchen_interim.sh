set -eu
PY=/work/main/.venv/bin/python
cd /work/main
export IFR_VAR_DIR=/work/serve/var IFR_DATA_DIR=/work/train/var/data IFR_MODEL_SHIPPED_DIR=/work/main/services/model/shipped
export IFR_ENV_PORT=28001 IFR_MODEL_PORT=28002 IFR_ORCH_PORT=28003 IFR_EVALUATOR_PORT=28004 IFR_REDIS_PORT=26390
export IFR_ENV_URL=http://127.0.0.1:28001 IFR_MODEL_URL=http://127.0.0.1:28002 IFR_ORCH_URL=http://127.0.0.1:28003 IFR_EVALUATOR_URL=http://127.0.0.1:28004
export IFR_MODEL_INFERENCE_PER_MINUTE=100000 IFR_MODEL_INFERENCE_BURST=1000
IFR="$PY -m services.cli.main"
$IFR down > /dev/null || true
rm -rf /work/serve/var/models
$IFR up
$IFR model list | head -8
version=$(python3 -c "import json;print(json.load(open('/work/main/services/model/shipped/kitchen/card.json'))['version'])")
echo "== $(date -u +%FT%TZ) calibrate kitchen $version"
$IFR model calibrate "$version" --room-type kitchen
$PY -m services.model.shipped "$version" --store /work/serve/var/models --out services/model/shipped/kitchen --refresh-card > /dev/null
echo "== $(date -u +%FT%TZ) check"
$IFR model check --scenes 20 --budget-fraction 0.2 --out results/served_model.json
echo "== $(date -u +%FT%TZ) done"
