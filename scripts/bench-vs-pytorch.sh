#!/bin/bash
# Training and inference speed beside PyTorch, on the same pairs, in one run (docs/benchmarks.md).
#
#   bash scripts/install-bench-deps.sh          # once: Debian's python3-torch and OpenBLAS
#   bash scripts/bench-vs-pytorch.sh [--network paper|per-cell] [--epochs 20] [--batch 128]
#
# 1. starts a store and a trainer on loopback (build/, as scripts/build.sh makes it);
# 2. writes demonstrations with `rtctl synth --structures 350 --per-structure 5 --seed 1`
#    (20,160 pairs; the trainer holds out 10 % of the structures for validation and trains on
#    about 18,100) and imports them;
# 3. times `rtctl train --network NETWORK --epochs E --batch B --patience E --wait` end to end
#    (replay from the store, training, evaluation; patience E, so every epoch runs);
# 4. times the PyTorch twin (scripts/pytorch_twin.py) on the same file, same epochs and batch;
# 5. times a batch-1 forward pass and batch-256 inference on both sides (nn_benchmark here);
# and prints the figures side by side with the ratios. ROBOTTEAM_NN_KERNELS (auto, avx2,
# avx512, portable) chooses the project's kernels, as for every service; with avx2, PyTorch's
# libraries are held to AVX2 as well (OPENBLAS_CORETYPE=Haswell, DNNL_MAX_CPU_ISA=AVX2; Debian's
# ATen already runs its AVX2 kernels), so that both sides run as on a CPU without AVX-512.
set -euo pipefail
cd "$(dirname "$0")/.."

NETWORK=paper
EPOCHS=20
BATCH=128
PORT_BASE=${ROBOTTEAM_PORT_BASE:-57051}
while [ $# -gt 0 ]; do
  case "$1" in
    --network) NETWORK=$2; shift 2 ;;
    --epochs) EPOCHS=$2; shift 2 ;;
    --batch) BATCH=$2; shift 2 ;;
    *) echo "usage: $0 [--network paper|per-cell] [--epochs N] [--batch N]" >&2; exit 2 ;;
  esac
done
case "$NETWORK" in
  paper) TWIN_ARCH=paper ;;
  per-cell) TWIN_ARCH=default ;;
  *) echo "error: --network must be paper or per-cell, not '$NETWORK'" >&2; exit 2 ;;
esac

PYTHON=/usr/bin/python3
if ! "$PYTHON" -c 'import torch' 2>/dev/null; then
  echo "error: PyTorch is missing: run 'bash scripts/install-bench-deps.sh' (Debian's python3-torch)" >&2
  exit 1
fi
for bin in build/services/demostore/demostore build/services/trainer/trainer \
  build/clients/rtctl/rtctl build/core/nn/nn_benchmark; do
  if [ ! -x "$bin" ]; then
    echo "error: $bin is not built: run 'bash scripts/build.sh'" >&2
    exit 1
  fi
done

OUT=$(mktemp -d /tmp/bench-vs-pytorch.XXXXXX)
RTCTL=build/clients/rtctl/rtctl
export ROBOTTEAM_STORE=127.0.0.1:$PORT_BASE
export ROBOTTEAM_TRAINER=127.0.0.1:$((PORT_BASE + 1))
source scripts/lib/services.sh
RT_LOG_DIR=$OUT
trap rt_stop_all EXIT
# start NAME ADDRESS BINARY ARGS...: starts a service and waits until it serves.
start() {
  local name=$1 address=$2; shift 2
  rt_start "$name" "serving on" "$@" --listen "$address" || exit 1
}
start demostore "$ROBOTTEAM_STORE" build/services/demostore/demostore --db "$OUT/store.db"
start trainer "$ROBOTTEAM_TRAINER" build/services/trainer/trainer --store "$ROBOTTEAM_STORE" \
  --data-dir "$OUT/trainer"

"$RTCTL" synth --out "$OUT/demos.jsonl" --structures 350 --per-structure 5 --seed 1 >/dev/null
"$RTCTL" import "$OUT/demos.jsonl" >/dev/null

echo "== machine"
grep -m1 "model name" /proc/cpuinfo | sed 's/.*: /cpu: /'
echo "cpu flags: $(grep -m1 -o -w -E 'avx2|fma|avx512f|avx512bw|avx512vl' /proc/cpuinfo | sort -u | tr '\n' ' ')"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"

echo "== robotteam: rtctl train --network $NETWORK --epochs $EPOCHS --batch $BATCH"
T0=$(date +%s.%N)
"$RTCTL" train --network "$NETWORK" --epochs "$EPOCHS" --batch "$BATCH" --patience "$EPOCHS" \
  --seed 1 --wait >"$OUT/train.txt" 2>"$OUT/train.err"
T1=$(date +%s.%N)
OURS=$(echo "$T1 - $T0" | bc -l)
tail -n 1 "$OUT/train.err" | tr '\r' '\n' | tail -n 1
grep -E "states of|entirely" "$OUT/train.txt" || true
printf 'wall time %.1f s\n' "$OURS"

echo "== PyTorch twin: scripts/pytorch_twin.py --arch $TWIN_ARCH"
if [ "${ROBOTTEAM_NN_KERNELS:-auto}" = avx2 ]; then
  export OPENBLAS_CORETYPE=Haswell DNNL_MAX_CPU_ISA=AVX2
  echo "PyTorch held to AVX2: OPENBLAS_CORETYPE=$OPENBLAS_CORETYPE DNNL_MAX_CPU_ISA=$DNNL_MAX_CPU_ISA"
fi
"$PYTHON" scripts/pytorch_twin.py --jsonl "$OUT/demos.jsonl" --arch "$TWIN_ARCH" \
  --epochs "$EPOCHS" --batch "$BATCH" --threads 2 --json "$OUT/twin.json" >"$OUT/twin.txt"
head -n 1 "$OUT/twin.txt"
tail -n 12 "$OUT/twin.txt" | grep -m1 "^epoch $EPOCHS:" || grep "^epoch" "$OUT/twin.txt" | tail -n 1

echo "== inference: nn_benchmark --network $NETWORK (random weights and states)"
build/core/nn/nn_benchmark --network "$NETWORK" --steps 0 --forwards 20000 --json "$OUT/nn.json" |
  grep -E "forward|batch 256"

"$PYTHON" - "$OURS" "$OUT/twin.json" "$OUT/nn.json" <<'EOF'
import json, sys
ours = float(sys.argv[1])
twin = json.load(open(sys.argv[2]))
nn = json.load(open(sys.argv[3]))
print("== side by side (ratio: how many times faster robotteam is)")
print(f"training {twin['epochs']} epochs x {twin['train_pairs']} pairs: robotteam {ours:.1f} s "
      f"(end to end through the store and trainer), PyTorch {twin['train_seconds']:.1f} s "
      f"(the loop alone): {twin['train_seconds'] / ours:.2f}x")
print(f"batch-1 forward p50: robotteam {nn['forward1_p50_us']:.1f} us, PyTorch "
      f"{twin['forward1_p50_us']:.1f} us: {twin['forward1_p50_us'] / nn['forward1_p50_us']:.2f}x")
print(f"batch-256 inference: robotteam {nn['batch256_states_per_second']:.0f} states/s, PyTorch "
      f"{twin['batch256_states_per_second']:.0f} states/s: "
      f"{nn['batch256_states_per_second'] / twin['batch256_states_per_second']:.2f}x")
EOF
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
