"""Tolerance sweep of the shipped examples (BENCHMARKS.md, "Tolerance sweep of the shipped examples").

Usage: python3 tolerance_sweep.py BIN OUTDIR [PROCESS ...]. For each (example, PROCESS) and RelTol
1e-4 ... 1e-11 (AbsTol = RelTol/100) it writes a copy of the example with that PROCESS's RelTol and
AbsTol replaced, runs `BIN simulate` on it (in OUTDIR), records pass/fail, wall time and steps,
then compares every passing run with the tightest passing one: per column (controller timing and
iteration columns left out) the largest absolute difference over the rows matched by time and
occurrence, relative to the column's largest |value|; the worst column is reported.
"""
import re, subprocess, sys, time, os, json, math, csv
BIN, OUT = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples")
RUNS = [("flash", "FlashPIScenario"), ("flash", "FlashLMPC"), ("flash", "FlashSLMPC"),
        ("cstr", "CSTR_MPC"), ("cstr_mpc", "CSTR_SLMPC"), ("cstr_mpc", "CSTR_LMPC")]
if len(sys.argv) > 3:
    RUNS = [r for r in RUNS if r[1] in sys.argv[3:]]
TOLS = [10.0 ** -k for k in range(4, 12)]
os.makedirs(OUT, exist_ok=True)

def variant(file, proc, rtol):
    src = open(os.path.join(EXAMPLES, f"{file}.gpm")).read()
    start = src.index(f"PROCESS {proc}\n")
    end = src.find("\nEND", start)
    body = src[start:end]
    lines = body.split("\n")
    i = next(k for k, l in enumerate(lines) if l.strip() == "SOLUTIONPARAMETERS")
    line = lines[i + 1]
    line = re.sub(r"\s*RelTol := [^;]*;", "", line)
    line = re.sub(r"\s*AbsTol := [^;]*;", "", line)
    lines[i + 1] = line + f"  RelTol := {rtol:.0E} ;  AbsTol := {rtol / 100:.0E} ;"
    return src[:start] + "\n".join(lines) + src[end:]

def load(p):
    with open(p) as f:
        r = csv.reader(f); h = next(r)
        rows = [[float(x) if x != '' else math.nan for x in row] for row in r]
    return h, rows

def key_rows(rows):
    seen, out = {}, {}
    for row in rows:
        t = round(row[0], 9); k = seen.get(t, 0); seen[t] = k + 1
        out[(t, k)] = row
    return out

def compare(ref, tst):
    hr, r = load(ref); ht, t = load(tst)
    if hr != ht:
        return (math.nan, "headers differ")
    R, T = key_rows(r), key_rows(t)
    common = sorted(set(R) & set(T))
    skip = {j for j, n in enumerate(hr) if n.endswith("solve_time") or n.endswith("iterations")}
    worst = (0.0, "")
    for j in range(1, len(hr)):
        if j in skip:
            continue
        scale = max(abs(R[k][j]) for k in common)
        err = max(abs(R[k][j] - T[k][j]) for k in common)
        rel = err / max(scale, 1e-300)
        if rel > worst[0]:
            worst = (rel, hr[j])
    return worst

results = []
for file, proc in RUNS:
    rows = []
    for rtol in TOLS:
        tag = f"{proc}_{rtol:.0E}"
        gpm = f"{OUT}/{tag}.gpm"; out = f"{OUT}/{tag}.csv"
        open(gpm, "w").write(variant(file, proc, rtol))
        t0 = time.time()
        p = subprocess.run([BIN, "simulate", gpm, "--process", proc, "--out", out],
                           capture_output=True, text=True, cwd=OUT)
        wall = time.time() - t0
        last = [l for l in p.stderr.splitlines() if l.startswith(proc + ":")]
        err = [l for l in p.stderr.splitlines() if "Error" in l]
        steps = re.search(r"(\d+) steps", last[-1]).group(1) if last else "?"
        reached = re.search(r"t = ([^ ]+) reached", last[-1]).group(1) if last else "?"
        rows.append(dict(proc=proc, rtol=rtol, ok=p.returncode == 0, wall=wall, steps=steps,
                         reached=reached, csv=out, error=err[0][:300] if err else ""))
        print(f"{tag}: rc {p.returncode} wall {wall:.2f} s steps {steps} t {reached} {rows[-1]['error'][:200]}", flush=True)
    passing = [r for r in rows if r["ok"]]
    if passing:
        ref = passing[-1]
        for r in passing:
            r["err"], r["col"] = compare(ref["csv"], r["csv"]) if r is not ref else (0.0, "(reference)")
    results += rows
json.dump(results, open(f"{OUT}/results.json", "w"), indent=1)
print("| process | RelTol | pass | t reached | steps | wall s | worst column error vs tightest passing |")
for r in results:
    e = f"{r['err']:.1e} ({r['col']})" if "err" in r else ""
    print(f"| {r['proc']} | {r['rtol']:.0e} | {'yes' if r['ok'] else 'NO'} | {r['reached']} | {r['steps']} | {r['wall']:.2f} | {e} |")
