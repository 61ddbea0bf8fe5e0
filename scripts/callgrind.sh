#!/usr/bin/env bash
# Instructions per 752x480 frame for each front-end stage, with valgrind --tool=callgrind
# (repeatable, unlike wall time). Usage: scripts/callgrind.sh OUTDIR [FRAMES] [TARGETS]
# TARGETS: SIMD targets to count one after the other (e.g. "AVX2 SSE2"; simd.h), each in
# OUTDIR/TARGET; without it, the target RAVVEN_SIMD names or the best one valgrind runs (AVX2).
set -euo pipefail
out=${1:-out/callgrind}
frames=${2:-10}
if [ -n "${3:-}" ]; then
  for t in $3; do
    echo "== SIMD target $t"
    RAVVEN_SIMD=$t bash "$0" "$out/$t" "$frames"
  done
  exit 0
fi
mkdir -p "$out"
bin=$(command -v frontend_bench || true)
[ -n "$bin" ] || bin=$(dirname "$0")/../.ws/devel/lib/ravven_tag/frontend_bench
[ -x "$bin" ] || { echo "callgrind.sh: frontend_bench not built (make build)"; exit 1; }
command -v valgrind >/dev/null || { echo "callgrind.sh: valgrind missing (make deps)"; exit 1; }
valgrind --tool=callgrind --callgrind-out-file="$out/callgrind.out" \
  --toggle-collect='ravven_tag::FrontEnd::process*' "$bin" --frames "$frames" > "$out/bench.txt" 2> "$out/valgrind.log"
callgrind_annotate --inclusive=yes --threshold=100 "$out/callgrind.out" > "$out/annotate.txt" 2>/dev/null
python3 - "$out/annotate.txt" "$frames" "$out/bench.txt" <<'PY'
import re, sys
text = open(sys.argv[1]).read(); frames = int(sys.argv[2])
def ir(pattern):
    total = 0
    for line in text.splitlines():
        m = re.match(r'\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(.*)$', line)
        # (a stage's lambdas are inside its own inclusive count: not counted twice)
        if m and re.search(pattern, m.group(2)) and '{lambda' not in m.group(2):
            total += int(m.group(1).replace(',', ''))
    return total
stages = [('preprocess', r'ravven_tag::(toGray|gaussianSmooth)\('),
          ('gradient', r'ravven_tag::computeGradient\('),  # includes cordicRow
          ('kirsch', r'ravven_tag::computeKirsch\('),
          ('binarize', r'ravven_tag::(computeStatistics|binarize)\('),
          ('segmenter', r'ravven_tag::Segmenter::run\(')]
whole = ir(r'ravven_tag::FrontEnd::process\(')
target = next((l.strip() for l in open(sys.argv[3]) if l.startswith('simd target')), 'simd target: ?')
print(f'instructions per 752x480 frame (callgrind, {frames} frames of the built-in scene; {target})')
print(f"{'stage':12s} {'Ir/frame':>14s} {'share':>7s}")
for name, pat in stages:
    v = ir(pat) / frames
    print(f'{name:12s} {v:14,.0f} {100*v/max(whole/frames,1):6.1f}%')
print(f"{'total':12s} {whole/frames:14,.0f}")
PY
