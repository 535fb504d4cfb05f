#!/usr/bin/env python3
"""Prints the markdown tables of docs/servo.md from the JSON lines that
scripts/servo_studies.sh wrote (default folder target/servo-studies)."""
import json
import sys
from pathlib import Path

out = Path(sys.argv[1] if len(sys.argv) > 1 else "target/servo-studies")
LAWS = ["mfvs", "gp", "jo-cn", "jo-cnd", "jo-robust"]
NAMES = {"mfvs": "MFVS", "gp": "SRVS-GP", "jo-cn": "SRVS-JO-CN", "jo-cnd": "SRVS-JO-CND", "jo-robust": "JO-robust (ours)"}


def load(name):
    p = out / f"{name}.json"
    return json.loads(p.read_text()) if p.exists() else None


def pct(v):
    return "—" if v is None else f"{100 * v:.0f} %"


def num(v, f="{:.3g}"):
    return "—" if v is None else f.format(v)


print("### confined, seeds 1-5 (success / max cond mean / peak cond / J err mean)\n")
print("| law | " + " | ".join(f"seed {s}" for s in range(1, 6)) + " |")
print("|---|" + "---|" * 5)
for law in LAWS:
    cells = []
    for s in range(1, 6):
        d = load(f"confined_seed{s}")
        l = d and d["laws"].get(law)
        cells.append("—" if not l else f"{pct(l['success_rate'])} / {num(l['max_cond'])} / {num(l['peak_cond'])} / {pct(l['jacobian_error'])}")
    print(f"| {NAMES[law]} | " + " | ".join(cells) + " |")
for s in range(1, 6):
    d = load(f"confined_seed{s}")
    if d:
        print(f"\nseed {s}: redraws {d['redraws']}, unreachable {d['unreachable']}, oracle {d['oracle_reached']} of {d['runs']}", end="")
print("\n")

print("### noise, seed 1 (success / distance px / avg cond / J err mean)\n")
d = load("noise_seed1")
if d:
    print("| noise | " + " | ".join(NAMES[l] for l in LAWS) + " |")
    print("|---|" + "---|" * len(LAWS))
    for lvl in d["levels"]:
        cells = []
        for law in LAWS:
            l = lvl["laws"].get(law)
            cells.append("—" if not l else f"{pct(l['success_rate'])} / {num(l['distance_px'], '{:.2f}')} / {num(l['avg_cond'])} / {pct(l['jacobian_error'])}")
        print(f"| ±{lvl['noise_px']:g} | " + " | ".join(cells) + " |")
print()
print("### noise, seeds 1-5: our law vs MFVS, success and distance per level\n")
print("| seed | " + " | ".join(f"±{e} px" for e in (5, 10, 15, 20)) + " |")
print("|---|---|---|---|---|")
for s in range(1, 6):
    d = load(f"noise_seed{s}")
    if not d:
        continue
    cells = []
    for lvl in d["levels"]:
        r, m = lvl["laws"]["jo-robust"], lvl["laws"]["mfvs"]
        ok = "✓" if r["success_rate"] >= m["success_rate"] and (r["distance_px"] or 1e9) < (m["distance_px"] or 1e9) else "✗"
        cells.append(f"{ok} {pct(r['success_rate'])} vs {pct(m['success_rate'])}, {num(r['distance_px'], '{:.1f}')} vs {num(m['distance_px'], '{:.1f}')}")
    print(f"| {s} | " + " | ".join(cells) + " |")
print()
print("### singular3, seeds 1-5 (peak cond MFVS / JO-CN, ratio; JO-CN max cond)\n")
print("| seed | MFVS peak | JO-CN peak | ratio | JO-CN max cond (mean) | JO-robust peak | success MFVS / JO-CN / ours |")
print("|---|---|---|---|---|---|---|")
for s in range(1, 6):
    d = load(f"singular3_seed{s}")
    if not d:
        continue
    m, j, r = d["laws"]["mfvs"], d["laws"]["jo-cn"], d["laws"]["jo-robust"]
    print(f"| {s} | {num(m['peak_cond'])} | {num(j['peak_cond'])} | {m['peak_cond'] / j['peak_cond']:.2f} | {num(j['max_cond'])} | {num(r['peak_cond'])} | {pct(m['success_rate'])} / {pct(j['success_rate'])} / {pct(r['success_rate'])} |")
print()
print("### confined sweeps (seed 1): success per value, MFVS / JO-CN / ours\n")
for p in sorted(out.glob("sweep_*.txt")):
    line = p.read_text().strip().splitlines()[-1]
    d = json.loads(line)
    cells = []
    for row in d["rows"]:
        L = row["laws"]
        cells.append(f"{row['value']:g}: {pct(L['mfvs']['success_rate'])} / {pct(L['jo-cn']['success_rate'])} / {pct(L['jo-robust']['success_rate'])}")
    oracle = ", ".join(f"{row['value']:g}: {row['oracle_reached']}" for row in d["rows"])
    print(f"- `{d['sweep']}`: " + "; ".join(cells) + f" (oracle reached, of 100: {oracle})")
print()
print("### confined with the stick-slip contact (config/confined-stick-slip.toml)\n")
print("| seed | oracle reached | " + " | ".join(NAMES[l] for l in LAWS) + " | max cond MFVS / JO-CN | how JO-CN and ours end |")
print("|---|---|" + "---|" * len(LAWS) + "---|---|")
for s in range(1, 6):
    p = out / f"confined_stickslip_seed{s}.txt"
    if not p.exists():
        continue
    d = json.loads(p.read_text().strip().splitlines()[-1])
    L = d["laws"]
    ends = "; ".join(
        f"{law}: " + ", ".join(f"{k} {v}" for k, v in sorted(L[law]["outcomes"].items()))
        for law in ("jo-cn", "jo-robust")
    )
    print(f"| {s} | {d['oracle_reached']} of {d['runs']} | " + " | ".join(pct(L[l]["success_rate"]) for l in LAWS)
          + f" | {num(L['mfvs']['max_cond'])} / {num(L['jo-cn']['max_cond'])} | {ends} |")
print()
print("### confined with a soft wall (config/confined-soft-wall.toml), seeds 1 / 2 / 3\n")
print("| break-away | oracle reached | " + " | ".join(NAMES[l] for l in LAWS) + " | mean max cond MFVS / JO-CN |")
print("|---|---|" + "---|" * len(LAWS) + "---|")
for scale in ("0.5", "1", "2", "4"):
    runs = []
    for s in (1, 2, 3):
        p = out / f"confined_softwall_x{scale}_seed{s}.txt"
        if p.exists():
            runs.append(json.loads(p.read_text().strip().splitlines()[-1]))
    if not runs:
        continue
    success = ["/".join(f"{100 * d['laws'][l]['success_rate']:.0f}" for d in runs) + " %" for l in LAWS]
    conds = ", ".join(f"{num(d['laws']['mfvs']['max_cond'])} / {num(d['laws']['jo-cn']['max_cond'])}" for d in runs)
    print(f"| x{scale} | " + "/".join(str(d["oracle_reached"]) for d in runs) + " | " + " | ".join(success) + f" | {conds} |")
print()
print("### singular3 against the inner tube's extension at the start (seed 1)\n")
p = out / "s3sweep_inner.txt"
if p.exists():
    d = json.loads(p.read_text().strip().splitlines()[-1])
    print("| inner tube out, mm | MFVS peak | JO-CN peak | ratio | JO-CN max cond (mean) | success MFVS / JO-CN / ours |")
    print("|---|---|---|---|---|---|")
    for row in d["rows"]:
        L = row["laws"]
        m, j, r = L["mfvs"], L["jo-cn"], L["jo-robust"]
        print(f"| {row['value']:g} | {num(m['peak_cond'])} | {num(j['peak_cond'])} | {m['peak_cond'] / j['peak_cond']:.3g} | {num(j['max_cond'])} | {pct(m['success_rate'])} / {pct(j['success_rate'])} / {pct(r['success_rate'])} |")
print()
t = out / "times.txt"
if t.exists():
    print("wall times: " + "; ".join(t.read_text().strip().splitlines()))
