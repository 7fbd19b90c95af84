#!/usr/bin/env python3
"""bench_summary.py - median and range over the rounds of scripts/bench_repeat.sh.

Usage: bench_summary.py SET DIR OUT.csv   (prints Markdown on stdout)

Forward sets (DIR/round-K[-NAME].csv from `twsolve bench`): one summary row per process NAME,
mesh, light, path label, threads and budgets: the error (equal in every round), and the CPU and
wall microseconds per vertex as median, min and max over the rounds.  Then the same-run
ratios: in every round and process, each label's cheapest configuration (CPU time) whose
error is within 1 %, 2 %, 3 % and 5 %, divided by the Haar tree's in that same round and
process; printed as the median and range of those per-round ratios (OUT-ratios.csv).

Benchmark-program sets (DIR/round-K.log): every number of the first round's log that a
line of every round has at the same place is replaced by its median and, when the rounds
differ, its range "median (min-max)"; the result is the program's own tables, summarised.
"""
import csv
import glob
import os
import re
import statistics
import sys


def rng(vals, fmt):
    """median (min-max) of vals, each formatted with fmt."""
    med = statistics.median(vals)
    lo, hi = min(vals), max(vals)
    if fmt % lo == fmt % hi:
        return fmt % med
    return "%s (%s–%s)" % (fmt % med, fmt % lo, fmt % hi)


def forward(set_name, d, out_csv):
    rows = []
    for path in sorted(glob.glob(os.path.join(d, "round-*.csv"))):
        m = re.match(r"round-(\d+)(?:-(.*))?\.csv$", os.path.basename(path))
        rnd, proc = int(m.group(1)), m.group(2) or "all"
        with open(path, newline="") as fp:
            for r in csv.DictReader(fp):
                r["round"], r["proc"] = rnd, proc
                rows.append(r)
    if not rows:
        sys.exit("bench_summary.py: no round-*.csv in " + d)
    rounds = sorted({r["round"] for r in rows})
    key = lambda r: (r["proc"], r["mesh"], r["light"], r["label"], r["threads"],
                     int(r["budget_v"]), int(r["budget_rho"]), int(r["budget_l"]))
    groups = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    fields = ["set", "process", "mesh", "light", "label", "threads", "budget_v", "budget_rho",
              "budget_l", "rounds", "rel_rms", "rel_rms_spread", "cpu_us_median", "cpu_us_min",
              "cpu_us_max", "wall_us_median", "wall_us_min", "wall_us_max",
              "wall_mevals_per_s_median", "mean_nnz_v", "mean_nnz_rho", "mean_cells",
              "blocks_read", "blocks_total", "bytes_compressed", "bytes_decompressed",
              "tensor_bytes", "setup_s_median", "tensor_fraction_read", "tensor_decode_s_median"]
    out = []
    for k in sorted(groups):
        g = groups[k]
        cpu = [float(r["cpu_us_per_vertex"]) for r in g]
        wall = [float(r["us_per_vertex"]) for r in g]
        err = [float(r["rel_rms"]) for r in g]
        out.append(dict(zip(fields, [
            set_name, k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], len(g),
            "%.6g" % err[0], "%.2g" % (max(err) - min(err)),
            "%.4g" % statistics.median(cpu), "%.4g" % min(cpu), "%.4g" % max(cpu),
            "%.4g" % statistics.median(wall), "%.4g" % min(wall), "%.4g" % max(wall),
            "%.4g" % (1 / statistics.median(wall)), g[0]["mean_nnz_v"], g[0]["mean_nnz_rho"],
            g[0]["mean_cells"], g[0]["blocks_read"], g[0]["blocks_total"],
            g[0]["bytes_compressed"], g[0]["bytes_decompressed"], g[0]["tensor_bytes"],
            "%.3g" % statistics.median(float(r["setup_s"]) for r in g),
            g[0].get("tensor_fraction_read", ""),
            "%.3g" % statistics.median(float(r.get("tensor_decode_s") or 0) for r in g)])))
    with open(out_csv, "w", newline="") as fp:
        w = csv.DictWriter(fp, fieldnames=fields)
        w.writeheader()
        w.writerows(out)
    print("# %s: %d rounds, %s\n" % (set_name, len(rounds), d))
    mf = os.path.join(d, "machine.txt")
    if os.path.exists(mf):
        print("Machine: " + "; ".join(open(mf).read().split("\n")).strip("; ") + "\n")
    last = None
    for o in out:
        head = (o["process"], o["mesh"], o["light"])
        if head != last:
            print("\n## %s — %s — %s\n" % head)
            print("| label | threads | V/ρ/L | error | CPU µs/vertex | wall µs/vertex | cells | "
                  "blocks | compressed B | decoded B | file read |")
            print("|---|---|---|---|---|---|---|---|---|---|---|")
            last = head
        b = lambda x: str(x) if x else "all"
        print("| %s | %s | %s/%s/%s | %s | %s (%s–%s) | %s (%s–%s) | %s | %s/%s | %s | %s | %s |" % (
            o["label"], o["threads"], b(o["budget_v"]), b(o["budget_rho"]), b(o["budget_l"]),
            o["rel_rms"], o["cpu_us_median"], o["cpu_us_min"], o["cpu_us_max"],
            o["wall_us_median"], o["wall_us_min"], o["wall_us_max"], o["mean_cells"],
            o["blocks_read"], o["blocks_total"], o["bytes_compressed"], o["bytes_decompressed"],
            o["tensor_fraction_read"] or "—"))
    ratios(set_name, rows, rounds, out_csv)


def ratios(set_name, rows, rounds, out_csv):
    """Same-run ratios at equal error: per round, label / Haar tree, cheapest within thr."""
    res = []
    heads = sorted({(r["proc"], r["mesh"], r["light"], r["threads"]) for r in rows})
    for head in heads:
        sub = [r for r in rows if (r["proc"], r["mesh"], r["light"], r["threads"]) == head]
        labels = sorted({r["label"] for r in sub})
        tree = [l for l in labels if l.endswith("(tree)")]
        if not tree:
            continue
        for thr in (0.01, 0.02, 0.03, 0.05):
            for lab in labels:
                if lab == tree[0]:
                    continue
                per, cfg = [], []
                for rnd in rounds:
                    def best(label):
                        c = [r for r in sub if r["round"] == rnd and r["label"] == label
                             and float(r["rel_rms"]) <= thr]
                        return min(c, key=lambda r: float(r["cpu_us_per_vertex"])) if c else None
                    a, h = best(lab), best(tree[0])
                    if a is None or h is None:
                        continue
                    per.append(float(a["cpu_us_per_vertex"]) / float(h["cpu_us_per_vertex"]))
                    cfg.append("%s/%s %.4f %.3g µs vs %s/%s %.4f %.3g µs" % (
                        a["budget_v"], a["budget_rho"], float(a["rel_rms"]),
                        float(a["cpu_us_per_vertex"]), h["budget_v"], h["budget_rho"],
                        float(h["rel_rms"]), float(h["cpu_us_per_vertex"])))
                if per:
                    res.append({"set": set_name, "process": head[0], "mesh": head[1],
                                "light": head[2], "threads": head[3], "error_within": thr,
                                "label": lab, "vs": tree[0], "rounds": len(per),
                                "ratio_median": "%.3g" % statistics.median(per),
                                "ratio_min": "%.3g" % min(per), "ratio_max": "%.3g" % max(per),
                                "round1": cfg[0]})
    if not res:
        return
    rcsv = out_csv[:-4] + "-ratios.csv"
    with open(rcsv, "w", newline="") as fp:
        w = csv.DictWriter(fp, fieldnames=list(res[0].keys()))
        w.writeheader()
        w.writerows(res)
    print("\n## Same-run ratios: CPU time of the cheapest configuration within the error, "
          "label / Haar tree (median and range of the per-round ratios)\n")
    print("| process | mesh | light | error ≤ | label | ratio | rounds | round 1: label vs tree |")
    print("|---|---|---|---|---|---|---|---|")
    for r in res:
        med, lo, hi = r["ratio_median"], r["ratio_min"], r["ratio_max"]
        print("| %s | %s | %s | %g%% | %s | %s (%s–%s) | %d | %s |" % (
            r["process"], r["mesh"], r["light"], 100 * r["error_within"], r["label"], med, lo,
            hi, r["rounds"], r["round1"]))


NUM = re.compile(r"(?<![A-Za-z_0-9.])-?\d+(?:,\d{3})*(?:\.\d+)?(?:[eE][-+]?\d+)?")


def logs(set_name, d, out_csv):
    paths = sorted(glob.glob(os.path.join(d, "round-*.log")),
                   key=lambda p: int(re.search(r"round-(\d+)", p).group(1)))
    if not paths:
        sys.exit("bench_summary.py: no round-*.log in " + d)
    per = []
    for p in paths:
        seen, lines = {}, []
        for line in open(p, encoding="utf-8", errors="replace").read().splitlines():
            tmpl = re.sub(r"\s+", " ", NUM.sub("#", line))  # padding follows the widths
            n = seen.get(tmpl, 0)
            seen[tmpl] = n + 1
            lines.append(((tmpl, n), NUM.findall(line), line))
        per.append(lines)
    index = [{k: nums for k, nums, _ in lines} for lines in per]
    print("# %s: %d rounds, %s (every number: median (min–max) over the rounds)\n" % (
        set_name, len(paths), d))
    mf = os.path.join(d, "machine.txt")
    if os.path.exists(mf):
        print("Machine: " + "; ".join(open(mf).read().split("\n")).strip("; ") + "\n")
    rows = []
    for k, nums, line in per[0]:
        others = [ix.get(k) for ix in index]
        if not nums or any(o is None or len(o) != len(nums) for o in others):
            print(line)
            continue
        parts = NUM.split(line)
        text = parts[0]
        for i, tok in enumerate(nums):
            if all(o[i] == tok for o in others):  # the same in every round: verbatim
                text += tok + parts[i + 1]
                continue
            vals = [float(o[i].replace(",", "")) for o in others]
            dec = len(tok.split(".")[1]) if "." in tok and "e" not in tok.lower() else 0
            fmt = "%.*g" if "e" in tok.lower() else "%.*f"
            f = (lambda v, dec=dec, fmt=fmt: fmt % (dec if fmt == "%.*f" else 3, v))
            s = f(statistics.median(vals))
            if f(min(vals)) != f(max(vals)):
                s += " (%s–%s)" % (f(min(vals)), f(max(vals)))
            text += s + parts[i + 1]
            rows.append({"set": set_name, "line": k[0], "occurrence": k[1], "field": i,
                         "median": statistics.median(vals), "min": min(vals), "max": max(vals),
                         "rounds": len(vals)})
        print(text)
    with open(out_csv, "w", newline="") as fp:
        w = csv.DictWriter(fp, fieldnames=["set", "line", "occurrence", "field", "median", "min",
                                           "max", "rounds"])
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    name, d, o = sys.argv[1:]
    (forward if name.startswith("forward") else logs)(name, d, o)
