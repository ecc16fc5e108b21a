#!/usr/bin/env python3
"""Floating-point work of a callgrind run, counted per executed instruction.

Callgrind counts how often each instruction ran; objdump says what each instruction is. This
script joins the two and sums the double-precision arithmetic: scalar (sd) add, sub, mul, div
and sqrt are one flop, packed (pd) ones two per xmm register (four for ymm, eight for zmm),
fused multiply-adds twice that. Everything else (loads, stores, shuffles, compares, integer
and branch instructions) is "other". It gives the measured floor in docs/performance.md
("The RTI step's instructions: the measured floor").

Record with absolute, uncompressed instruction positions (callgrind writes object-relative
addresses, which objdump of the same binary or shared library uses too):

  valgrind --tool=callgrind --dump-instr=yes --dump-line=no --compress-pos=no \
      --compress-strings=no --toggle-collect='*BM_Rti*' --callgrind-out-file=rti.cg \
      build/benchmarks/sightline_bench_rti --benchmark_filter='^RtiStep/N:10/obstacles:3/'
  python3 benchmarks/flop_count.py rti.cg --per 'RtiSolver<.*>::feedback\\('

--per divides by the number of calls of the functions it matches (here: per control step, each
one feedback and one prepare; the benchmark function also records the flight and keeps its
statistics, a few per cent of the total). Valgrind takes one --toggle-collect pattern (the
first). Only objdump (binutils) is needed besides valgrind; no PMU counters (this machine, a
KVM guest, has none). Valgrind 3.19 cannot run AVX-512 code (native builds on this machine).
"""
import argparse
import collections
import re
import subprocess
import sys

ARITH = re.compile(r'^v?(add|sub|mul|div|sqrt)(pd|sd)$')
FMA = re.compile(r'^vf(n?m(?:add|sub)|maddsub|msubadd)(132|213|231)(pd|sd)$')


def lanes(kind, operands):
    if kind == 'sd':
        return 1
    if 'zmm' in operands:
        return 8
    if 'ymm' in operands:
        return 4
    return 2


def read_callgrind(path, per_pattern):
    """Self cost per (object, address), the function of each, and the calls of per_pattern."""
    cost = collections.Counter()
    function = {}
    calls = 0
    obj = fn = cfn = None
    skip_call_cost = False
    with open(path) as f:
        for line in f:
            line = line.rstrip('\n')
            if skip_call_cost:  # the line after calls= is the callee's inclusive cost
                skip_call_cost = False
                continue
            if line.startswith('ob='):
                obj = line[3:]
            elif line.startswith('fn='):
                fn = line[3:]
            elif line.startswith('cfn='):
                cfn = line[4:]
            elif line.startswith('calls='):
                skip_call_cost = True
                if per_pattern and cfn and per_pattern.search(cfn) and not (fn and per_pattern.search(fn)):
                    calls += int(line[6:].split()[0])
            elif line[:2] == '0x':
                parts = line.split()
                if len(parts) >= 2:
                    key = (obj, int(parts[0], 16))
                    cost[key] += int(parts[1])
                    function[key] = fn
    return cost, function, calls


def disassemble(objects):
    """(object, address) -> (mnemonic, operands) for every instruction of the objects."""
    out = {}
    line_re = re.compile(r'^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$')
    for obj in objects:
        try:
            text = subprocess.run(['objdump', '-d', '--no-show-raw-insn', obj],
                                  capture_output=True, text=True, check=False).stdout
        except OSError:
            continue
        for line in text.splitlines():
            m = line_re.match(line)
            if m:
                out[(obj, int(m.group(1), 16))] = (m.group(2), m.group(3))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('callgrind_file')
    ap.add_argument('--per', help='regex of the function(s) whose calls the totals are divided by')
    ap.add_argument('--top', type=int, default=20, help='functions listed (by self instructions)')
    args = ap.parse_args()
    per = re.compile(args.per) if args.per else None
    cost, function, calls = read_callgrind(args.callgrind_file, per)
    if per and calls == 0:
        sys.exit(f'flop_count: no calls of functions matching {args.per!r} in {args.callgrind_file}')
    code = disassemble(sorted({o for o, _ in cost}))
    div = calls if per else 1

    total = unknown = flops = 0
    kinds = collections.Counter()
    fn_ir = collections.Counter()
    fn_flops = collections.Counter()
    for key, n in cost.items():
        total += n
        fn_ir[function[key]] += n
        ins = code.get(key)
        if ins is None:
            unknown += n
            continue
        mnemonic, operands = ins
        f = 0
        m = ARITH.match(mnemonic)
        if m:
            kinds[f'{m.group(1)}_{m.group(2)}'] += n
            f = lanes(m.group(2), operands)
        else:
            m = FMA.match(mnemonic)
            if m:
                kinds[f'fma_{m.group(3)}'] += n
                f = 2 * lanes(m.group(3), operands)
        if f:
            flops += f * n
            fn_flops[function[key]] += f * n

    unit = f'per call of {args.per}' if per else 'in total'
    arith = sum(kinds.values())
    print(f'{unit}{f" ({calls} calls)" if per else ""}:')
    print(f'  instructions          {total / div:12.0f}  (not disassembled: {unknown / div:.0f})')
    print(f'  FP arithmetic         {arith / div:12.0f}  ({100.0 * arith / max(total, 1):.1f} % of them)')
    for k in sorted(kinds):
        print(f'    {k:<8}            {kinds[k] / div:12.0f}')
    print(f'  flops                 {flops / div:12.0f}  ({total / max(flops, 1):.2f} instructions per flop)')
    print(f'functions by self instructions ({unit}):')
    print(f'  {"instructions":>12} {"flops":>10} {"instr/flop":>10}  function')
    for name, n in fn_ir.most_common(args.top):
        fl = fn_flops[name]
        ratio = f'{n / fl:10.2f}' if fl else f'{"-":>10}'
        print(f'  {n / div:12.0f} {fl / div:10.0f} {ratio}  {name[:110]}')


if __name__ == '__main__':
    main()
