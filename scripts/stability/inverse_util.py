#!/usr/bin/env python3
"""inverse_util.py — small helpers of scripts/stability/inverse.sh and positivity.sh (the
case scripts of `make stability`, group inverse / positivity).  Pure Python 3, no numpy.

  sun OUT.pfm W RATIO      lat-long PFM W x W/2: a sky 0.5 + 0.5 max(y, 0) and one pixel (45°
                           above the horizon) of RATIO x the sky's solid-angle mean
  json FILE EXPR...        prints each EXPR evaluated on the JSON object j of FILE
                           (r = j['results'][0] when present), TAB-separated
  plydiff A.ply B.ply      relative RMS of B against A over the vertices A's mask keeps (all
                           vertices without a mask), RGB; then min and max of B and its
                           negative and non-finite value counts, TAB-separated
  maxdiff A.ply B.ply      max |B - A| / max |A| over every vertex and channel (RGB)
  mask KEEP IN.ply OUT.ply keep the first KEEP vertices IN's mask keeps, mask the rest
                           (KEEP = 0 masks every vertex)
  same A.json B.json KEY.. the largest relative difference of the numeric fields KEY of the
                           two refine reports' first result (0 = identical)
"""
import json
import math
import struct
import sys


def sun(out, w, ratio):
    h = w // 2
    rows = []
    num = den = 0.0
    for y in range(h):
        th = math.pi * (y + 0.5) / h
        v = 0.5 + 0.5 * max(math.cos(th), 0.0)
        rows.append([v] * w)
        num += v * math.sin(th) * w
        den += math.sin(th) * w
    rows[h // 4][w * 3 // 8] = ratio * num / den
    with open(out, 'wb') as f:
        f.write(b'PF\n%d %d\n-1.0\n' % (w, h))
        for y in range(h - 1, -1, -1):  # PFM rows run bottom to top
            f.write(b''.join(struct.pack('<3f', v, v, v) for v in rows[y]))


def read_ply(path):
    """Returns (header lines, props, rows) of an ASCII per-vertex PLY."""
    with open(path) as f:
        lines = f.read().split('\n')
    end = lines.index('end_header')
    props, n, inv = [], 0, False
    for ln in lines[:end]:
        t = ln.split()
        if t[:2] == ['element', 'vertex']:
            n, inv = int(t[2]), True
        elif t[:1] == ['element']:
            inv = False
        elif t[:1] == ['property'] and inv:
            props.append(t[-1])
    rows = [ln.split() for ln in lines[end + 1:end + 1 + n]]
    return lines, end, props, rows


def maxdiff(a, b):
    _, _, pa, ra = read_ply(a)
    _, _, pb, rb = read_ply(b)
    ia = [pa.index(c) for c in ('red', 'green', 'blue')]
    ib = [pb.index(c) for c in ('red', 'green', 'blue')]
    if len(ra) != len(rb):
        sys.exit('inverse_util.py maxdiff: %d vs %d vertices' % (len(ra), len(rb)))
    worst = top = 0.0
    for x, y in zip(ra, rb):
        for i, j in zip(ia, ib):
            worst = max(worst, abs(float(y[j]) - float(x[i])))
            top = max(top, abs(float(x[i])))
    print('%.1e' % (worst / top if top > 0 else worst))


def plydiff(a, b):
    _, _, pa, ra = read_ply(a)
    _, _, pb, rb = read_ply(b)
    ia = [pa.index(c) for c in ('red', 'green', 'blue')]
    ib = [pb.index(c) for c in ('red', 'green', 'blue')]
    km = pa.index('mask') if 'mask' in pa else None
    num = den = 0.0
    lo, hi, neg, bad = math.inf, -math.inf, 0, 0
    for x, y in zip(ra, rb):
        vb = [float(y[i]) for i in ib]
        for v in vb:
            if not math.isfinite(v):
                bad += 1
                continue
            lo, hi = min(lo, v), max(hi, v)
            neg += v < 0
        if km is not None and int(float(x[km])) == 0:
            continue
        for i, j in zip(ia, ib):
            d = float(y[j]) - float(x[i])
            num += d * d
            den += float(x[i]) ** 2
    print('%.6g\t%.6g\t%.6g\t%d\t%d' % (math.sqrt(num / den) if den > 0 else math.nan, lo, hi,
                                        neg, bad))


def mask(keep, src, dst):
    lines, end, props, rows = read_ply(src)
    km = props.index('mask')
    kept = 0
    for r in rows:
        if int(float(r[km])) and kept < keep:
            kept += 1
        else:
            r[km] = '0'
    n = len(rows)
    with open(dst, 'w') as f:
        f.write('\n'.join(lines[:end + 1]) + '\n')
        f.write('\n'.join(' '.join(r) for r in rows) + '\n')
        rest = lines[end + 1 + n:]
        f.write('\n'.join(rest))
    print(kept)


def load(path):
    with open(path) as f:
        j = json.load(f)
    r = j['results'][0] if j.get('results') else {}
    return j, r


def main():
    cmd = sys.argv[1]
    if cmd == 'sun':
        sun(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
    elif cmd == 'json':
        j, r = load(sys.argv[2])
        out = []
        for e in sys.argv[3:]:
            v = eval(e, {'math': math}, {'j': j, 'r': r})
            out.append('%.4g' % v if isinstance(v, float) else str(v))
        print('\t'.join(out))
    elif cmd == 'plydiff':
        plydiff(sys.argv[2], sys.argv[3])
    elif cmd == 'maxdiff':
        maxdiff(sys.argv[2], sys.argv[3])
    elif cmd == 'mask':
        mask(int(sys.argv[2]), sys.argv[3], sys.argv[4])
    elif cmd == 'same':
        _, ra = load(sys.argv[2])
        _, rb = load(sys.argv[3])
        worst = 0.0
        for k in sys.argv[4:]:
            a, b = ra, rb
            for part in k.split('.'):
                a = a[int(part)] if isinstance(a, list) else a[part]
                b = b[int(part)] if isinstance(b, list) else b[part]
            d = abs(a - b) / max(abs(a), abs(b), 1e-300)
            worst = max(worst, d)
        print('%.3g' % worst)
    else:
        sys.exit('inverse_util.py: unknown command ' + cmd)


if __name__ == '__main__':
    main()
