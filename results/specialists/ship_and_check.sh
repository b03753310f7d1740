#!/usr/bin/env bash
# After a specialist's run: export it from the training worktree's store (the code that trained it),
# then, on a stack of main's code, fit its calibration and the default's on training-split validation
# scenes, check the served models on 20 test scenes per room type, and carry the fitted cards into the
# shipped models. Usage: [SEED=0] [TREE=/work/train2] [DATA=<benchmark cache>] [CALIBRATE_DEFAULT=0] ship_and_check.sh ROOM [ROOM...]
# (TREE: the worktree that trained them; ran for bathroom with /work/train, for bedroom with /work/train2,
# for living_room with TREE=/work/train3 DATA=/work/train3/var/data CALIBRATE_DEFAULT=0)
set -eu
TREE=${TREE:-/work/train}
PY=/work/main/.venv/bin/python
seed=${SEED:-0}
for room in "$@"; do
  # the loop version that validated best (what the promotion gate keeps), not merely the last
  version=$(python3 -c "import json;d=json.load(open('$TREE/var/spec-$room-s$seed.json'));print(max(d['loops'], key=lambda s: s['validation_f1'])['model_version'])")
  echo "== $(date -u +%FT%TZ) export $room $version"
  (cd $TREE && PYTHONPATH=$TREE $PY -m services.model.shipped "$version" --store var/models \
    --out /work/main/services/model/shipped/$room --data-version v2-seed0 \
    --training-command "(at commit $(git -C $TREE rev-parse --short HEAD)) ifr run start --room-type $room --net-preset cpu --seed $seed --run-id spec-$room-s$seed (defaults: 5 loops x 1000 interactions, 8 epochs, PPO release setting, precision auto = float32 on this AVX2-only CPU)" \
    --notes "the $room specialist, its run's best-validating loop version (as the promotion gate keeps): validation F1 at 20% by loop $(python3 -c "import json;d=json.load(open('$TREE/var/spec-$room-s$seed.json'));print(' / '.join(f\"{s['validation_f1']:.3f}\" for s in d['loops']))") on 10 held-out $room training scenes (baseline $(python3 -c "import json;d=json.load(open('$TREE/var/spec-$room-s$seed.json'));print(f\"{d['baseline_f1']:.3f}\")"))" | tail -3)
done
cd /work/main
export IFR_VAR_DIR=/work/serve/var IFR_DATA_DIR=${DATA:-/work/train/var/data} IFR_MODEL_SHIPPED_DIR=/work/main/services/model/shipped
export IFR_ENV_PORT=28001 IFR_MODEL_PORT=28002 IFR_ORCH_PORT=28003 IFR_EVALUATOR_PORT=28004 IFR_REDIS_PORT=26390
export IFR_ENV_URL=http://127.0.0.1:28001 IFR_MODEL_URL=http://127.0.0.1:28002 IFR_ORCH_URL=http://127.0.0.1:28003 IFR_EVALUATOR_URL=http://127.0.0.1:28004
export IFR_MODEL_INFERENCE_PER_MINUTE=100000 IFR_MODEL_INFERENCE_BURST=1000
IFR="$PY -m services.cli.main"
$IFR down > /dev/null || true
rm -rf /work/serve/var/models  # a fresh store: the shipped models are installed and routed
$IFR up
$IFR model list | head -8
default=$(python3 -c "import json;print(json.load(open('/work/main/services/model/shipped/default/card.json'))['version'])")
for room in "$@"; do
  version=$(python3 -c "import json;print(json.load(open('/work/main/services/model/shipped/$room/card.json'))['version'])")
  echo "== $(date -u +%FT%TZ) calibrate $room $version"
  $IFR model calibrate "$version" --room-type $room
done
if [ "${CALIBRATE_DEFAULT:-1}" = 1 ]; then
  echo "== $(date -u +%FT%TZ) calibrate default $default"
  $IFR model calibrate "$default"
fi
for route in default "$@"; do
  version=$(python3 -c "import json;print(json.load(open('/work/main/services/model/shipped/$route/card.json'))['version'])")
  $PY -m services.model.shipped "$version" --store /work/serve/var/models --out services/model/shipped/$route --refresh-card > /dev/null
done
echo "== $(date -u +%FT%TZ) check"
$IFR model check --scenes 20 --budget-fraction 0.2 --out results/served_model.json
echo "== $(date -u +%FT%TZ) done"
