#!/bin/bash
# deploy/k8s validated offline against the Kubernetes API's schemas (tests/deploy/k8s/validate.mjs:
# kubernetes-models' compiled schemas, unknown fields refused, references across documents), and
# the same validator shown to refuse a copy with defects put in. No cluster is involved.
# Installs tests/deploy/k8s's npm packages from its committed package-lock.json (npm ci, skipped
# while node_modules matches it). Skipped (77), saying why, without node or npm.
#   k8s_manifests_test.sh
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
for tool in node npm; do
  command -v "$tool" >/dev/null || { echo "SKIP: $tool not installed (scripts/install-console-deps.sh)"; exit 77; }
done
fail() { echo "FAIL: $*" >&2; exit 1; }

cd "$HERE/k8s"
# One install at a time (ctest -j may run this while a person runs it by hand).
exec 9>"$HERE/k8s/.install.lock"
flock 9
STAMP=node_modules/.robotteam-package-lock.json
if ! cmp -s package-lock.json "$STAMP"; then
  npm ci --ignore-scripts --no-audit --no-fund --prefer-offline --loglevel=error >/dev/null \
    || fail "npm ci failed (the npm registry or its cache must be reachable)"
  cp package-lock.json "$STAMP"
fi
exec 9>&-

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
passed=0
node validate.mjs "$ROOT/deploy/k8s" >"$TMP/valid.out" 2>&1 || fail "deploy/k8s: $(cat "$TMP/valid.out")"
docs=$(grep -c '^ok ' "$TMP/valid.out")
# Every workload, Service, claim, ConfigMap and example Secret: a folder left out would show here.
[ "$docs" -ge 15 ] || fail "only $docs documents validated"
passed=$((passed + 1))

# A copy with one defect of each kind the validator must see.
cp -r "$ROOT/deploy/k8s" "$TMP/k8s"
sed -i 's/  replicas: 2/  replicas: two/' "$TMP/k8s/common/predictor.yaml"                # a type
sed -i 's/readinessProbe:/readinesProbe:/' "$TMP/k8s/common/gateway.yaml"                # a typo
sed -i 's/name: robotteam-service-token/name: robotteam-svc-token/' "$TMP/k8s/common/trainer.yaml"
printf 'apiVersion: apps/v1\nkind: Deployent\nmetadata:\n  name: x\n' >"$TMP/k8s/common/bad.yaml"
# The predictor's Deployment, refused, no longer counts as a workload: its Service then selects
# nothing, the fifth error.
set +e
out=$(node validate.mjs "$TMP/k8s" 2>&1)
code=$?
set -e
[ "$code" = 1 ] || fail "broken manifests: exit $code, want 1: $out"
for want in "predictor.yaml document 1 (Deployment predictor): /spec/replicas must be integer" \
            "gateway.yaml document 2 (Deployment gateway): spec.template.spec.containers[0].readinesProbe: unknown field" \
            "container trainer: env ROBOTTEAM_TRAINER_STORE_TOKEN: Secret robotteam-svc-token is not defined" \
            'bad.yaml document 1: no Kubernetes schema for apiVersion "apps/v1" kind "Deployent"' \
            "5 error(s)"; do
  grep -qF -- "$want" <<<"$out" || fail "broken manifests: no '$want' in: $out"
done
passed=$((passed + 1))
echo "$passed passed, 0 failed"
