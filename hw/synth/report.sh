#!/usr/bin/env bash
# make synth: yosys synth_xilinx of the front end's top (hw/synth/synth.ys), then the cell counts
# and the longest path into hw/synth/report.md. Run from the repository root. Logs in build/synth/.
set -euo pipefail
mkdir -p build/synth
start=$(date +%s)
yosys -q -l build/synth/yosys.log hw/synth/synth.ys > build/synth/yosys.out 2>&1 \
  || { tail -30 build/synth/yosys.log; echo "[synth] yosys FAILED"; exit 1; }
secs=$(( $(date +%s) - start ))
python3 - "$secs" <<'PY'
import re, sys
secs = int(sys.argv[1])
stat = open('build/synth/stat.txt').read()
cellre = re.compile(r'^\s+(\w+)\s+(\d+)\s*$', re.M)
# per module (=== name === sections), then the whole design (=== design hierarchy ===)
sections = re.split(r'^=== (.+?) ===\s*$', stat, flags=re.M)
modules = {}
for name, body in zip(sections[1::2], sections[2::2]):
    modules[name.strip()] = {m.group(1): int(m.group(2)) for m in cellre.finditer(body)}
cells = modules.get('design hierarchy') or {m.group(1): int(m.group(2)) for m in cellre.finditer(stat)}
g = lambda *names: sum(cells.get(n, 0) for n in names)
lut_logic = g('LUT1', 'LUT2', 'LUT3', 'LUT4', 'LUT5', 'LUT6')
inv = g('INV')  # yosys' inverters (mostly a carry chain's propagate input): each a LUT1 in a real mapping
# LUTs a LUT RAM primitive occupies (7-series SLICEM)
lutram = 4 * g('RAM32M', 'RAM64M') + 2 * g('RAM128X1S', 'RAM32X1D', 'RAM64X1D') + g('RAM32X1S', 'RAM64X1S') + 4 * g('RAM128X1D')
srl = g('SRL16E', 'SRLC32E')
ff = g('FDRE', 'FDSE', 'FDCE', 'FDPE')
b36, b18 = g('RAMB36E1'), g('RAMB18E1')
dsp, carry = g('DSP48E1'), g('CARRY4')
ltp = open('build/synth/ltp.txt').read()
m = re.search(r'Longest topological path in (\S+) \(length=(\d+)\)', ltp)
length = int(m.group(2)) if m else -1
path = [l.strip() for l in ltp.splitlines() if re.match(r'\s+\d+: ', l)]
total_lut = lut_logic + inv + lutram + srl
def ok(v, limit): return 'yes' if v <= limit else '**no**'
out = []
out.append('# Synthesis report: the front end for the xc7z020\n')
out.append('Written by `make synth` (hw/synth/report.sh): Yosys 0.23 `synth_xilinx -family xc7 -flatten` of '
           '`ravven_frontend` (hw/synth/synth.ys), default parameters (752 x 480, 4 buffers, mono in). '
           f'Yosys ran {secs} s. No place and route: the counts are the synthesized netlist\'s, '
           'and the longest path in logic levels stands in for Fmax.\n')
out.append('## Resources\n')
out.append('| resource | this design | thesis Table 5.16 | target (at most) | met |')
out.append('|---|---|---|---|---|')
out.append(f'| LUT (logic + INV + LUT RAM + SRL) | {total_lut} ({lut_logic} + {inv} + {lutram} + {srl}) | 12,673 | 6,300 | {ok(total_lut, 6300)} |')
out.append(f'| FF | {ff} | 10,894 | | |')
out.append(f'| BRAM36-equivalents | {b36 + b18 / 2:g} ({b36} RAMB36E1 + {b18} RAMB18E1) | 64 | 20 | {ok(b36 + b18 / 2, 20)} |')
out.append(f'| DSP48E1 | {dsp} | 81 | 10 | {ok(dsp, 10)} |')
out.append(f'| CARRY4 | {carry} | | | |')
out.append(f'| SRL16E / SRLC32E | {g("SRL16E")} / {g("SRLC32E")} | | | |')
out.append(f'| LUT RAM primitives | ' + ', '.join(f'{n} {cells[n]}' for n in sorted(cells) if n.startswith('RAM') and not n.startswith('RAMB')) + ' | | | |')
out.append(f'| longest path, logic levels (`ltp`) | {length} | | 12 | {ok(length, 12)} |')
out.append('')
out.append('LUT counts every LUT1-LUT6, every INV (yosys leaves an inverter where a carry chain\'s '
           'propagate input is a plain inversion, e.g. the LSB of an increment; a real mapping spends a '
           'LUT1 there), the LUTs of the LUT RAMs (RAM32M: 4, RAM128X1S: 2) and one per SRL.\n')
out.append('The thesis design (Table 5.16) held the whole front end including its segmenter, whose CCA '
           'never produced correct segments on the board, with a 2-frame delay. This netlist has stages 1-4 '
           '(preprocess, gradient + CORDIC, kirsch, binarize with its statistics engine), the register page, '
           'the output FIFO and stage 5 (four `segmenter` instances, sized for the width: 1024 labels, 512 runs) '
           'and the four `list_writer`s of list layout 1 (each frame\'s lists after its pixel words, '
           'docs/stream_format.md section 11, out on `m_axis_list`); the AXI4 writer of `m_axis_list` into DDR '
           'is not in it (hw/README.md). The per-module table counts `segmenter` '
           'once; the totals above count all four instances.\n')
out.append('## Per module\n')
out.append('| module | LUT (logic + INV) | LUT RAM + SRL (LUTs) | FF | RAMB36 / RAMB18 | DSP48E1 | CARRY4 |')
out.append('|---|---|---|---|---|---|---|')
for name, c in modules.items():
    if name == 'design hierarchy': continue
    h = lambda *n: sum(c.get(x, 0) for x in n)
    lr = 4 * h('RAM32M', 'RAM64M') + 2 * h('RAM128X1S', 'RAM32X1D', 'RAM64X1D') + h('RAM32X1S', 'RAM64X1S') + h('SRL16E', 'SRLC32E')
    out.append(f"| `{name}` | {h('LUT1','LUT2','LUT3','LUT4','LUT5','LUT6') + h('INV')} | {lr} | {h('FDRE','FDSE','FDCE','FDPE')} | "
               f"{h('RAMB36E1')} / {h('RAMB18E1')} | {h('DSP48E1')} | {h('CARRY4')} |")
out.append('')
out.append('## All cells\n')
out.append('```')
out.extend(f'{n:12s} {cells[n]}' for n in sorted(cells))
out.append('```\n')
out.append('## Longest path\n')
out.append('Flip-flops, block RAMs, DSPs, shift registers and LUT RAMs are removed before `ltp`, so the '
           'path runs from one register to the next; each cell on it (LUT, CARRY4, MUXF7/8) is one level.\n')
out.append('```')
out.extend(path[:80])
if len(path) > 80: out.append(f'... ({len(path) - 80} more)')
out.append('```')
open('hw/synth/report.md', 'w').write('\n'.join(out) + '\n')
print(f'[synth] LUT {total_lut}, FF {ff}, BRAM36 {b36 + b18 / 2:g}, DSP {dsp}, CARRY4 {carry}, '
      f'longest path {length} levels: hw/synth/report.md')
PY
