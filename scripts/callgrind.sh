#!/usr/bin/env bash
# Instructions per 752x480 frame for each front-end stage, with valgrind --tool=callgrind
# (repeatable, unlike wall time). Usage: scripts/callgrind.sh OUTDIR [FRAMES]
set -euo pipefail
out=${1:-out/callgrind}
frames=${2:-10}
mkdir -p "$out"
bin=$(command -v frontend_bench || true)
[ -n "$bin" ] || bin=$(dirname "$0")/../.ws/devel/lib/ravven_tag/frontend_bench
[ -x "$bin" ] || { echo "callgrind.sh: frontend_bench not built (make build)"; exit 1; }
command -v valgrind >/dev/null || { echo "callgrind.sh: valgrind missing (make deps)"; exit 1; }
valgrind --tool=callgrind --callgrind-out-file="$out/callgrind.out" \
  --toggle-collect='ravven_tag::FrontEnd::process*' "$bin" --frames "$frames" > "$out/bench.txt" 2> "$out/valgrind.log"
callgrind_annotate --inclusive=yes --threshold=100 "$out/callgrind.out" > "$out/annotate.txt" 2>/dev/null
python3 - "$out/annotate.txt" "$frames" <<'PY'
import re, sys
text = open(sys.argv[1]).read(); frames = int(sys.argv[2])
def ir(pattern):
    total = 0
    for line in text.splitlines():
        m = re.match(r'\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(.*)$', line)
        if m and re.search(pattern, m.group(2)):
            total += int(m.group(1).replace(',', ''))
    return total
stages = [('preprocess', r'ravven_tag::(toGray|gaussianSmooth)\('),
          ('gradient', r'ravven_tag::computeGradient\('),  # includes cordicRow
          ('kirsch', r'ravven_tag::computeKirsch\('),
          ('binarize', r'ravven_tag::(computeStatistics|binarize)\('),
          ('segmenter', r'ravven_tag::Segmenter::run\(')]
whole = ir(r'ravven_tag::FrontEnd::process\(')
print(f'instructions per 752x480 frame (callgrind, {frames} frames of the built-in scene)')
print(f"{'stage':12s} {'Ir/frame':>14s} {'share':>7s}")
for name, pat in stages:
    v = ir(pat) / frames
    print(f'{name:12s} {v:14,.0f} {100*v/max(whole/frames,1):6.1f}%')
print(f"{'total':12s} {whole/frames:14,.0f}")
PY
