"""Markdown tables of benchmarks/results/c172_jsbsim.json (for docs/aircraft_models.md and the README).

    python benchmarks/c172_table.py [results.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "c172_jsbsim.json"


def tables(d: dict) -> str:
    out = []
    out.append("Level trim at 1000 m, jaxflight / JSBSim c172x (nominal = public data before the refinement):\n")
    out.append("| V [m/s] | alpha [deg] nominal | alpha [deg] refined | JSBSim | throttle nominal | throttle refined "
               "| JSBSim | elevator refined | JSBSim |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    for n, r in zip(d["nominal"]["trim"], d["refined"]["trim"]):
        flag = "" if r["status"] == "converged" else f" ({r['status']})"
        out.append(f"| {r['airspeed']:.0f}{flag} | {n['alpha_deg']:.2f} | {r['alpha_deg']:.2f} | "
                   f"{r['jsbsim_alpha_deg']:.2f} | {n['throttle']:.3f} | {r['throttle']:.3f} | {r['jsbsim_throttle']:.3f} "
                   f"| {r['elevator']:+.3f} | {r['jsbsim_elevator']:+.3f} |")
    out.append("")
    out.append("Held-out manoeuvres at 50 m/s, 1000 m, 30 s open loop from each model's trim (RMS error; "
               "criteria < 1 m/s, < 5 m, < 2 deg, < 2 deg), nominal -> refined:\n")
    out.append("| manoeuvre | airspeed [m/s] | altitude [m] | roll [deg] | pitch [deg] | JSBSim's roll excursion [deg] |")
    out.append("|---|---|---|---|---|---|")
    for name, m in d["refined"]["manoeuvres"].items():
        nm = d["nominal"]["manoeuvres"][name]["rms"]
        r = m["rms"]
        out.append(f"| {name} | {nm['airspeed']:.2f} -> {r['airspeed']:.2f} | {nm['altitude']:.1f} -> {r['altitude']:.1f} "
                   f"| {nm['roll']:.2f} -> {r['roll']:.2f} | {nm['pitch']:.2f} -> {r['pitch']:.2f} "
                   f"| {m['jsbsim_peak_excursion']['roll']:.1f} |")
    out.append("")
    out.append("Linear modes: natural frequency [rad/s] (phugoid: period [s]), jaxflight refined / JSBSim's "
               "linearisation, ratio (criteria: frequencies within 20 %, phugoid period within 15 %); nominal ratio:\n")
    out.append("| V [m/s] | short period | phugoid | dutch roll | roll subsidence | spiral |")
    out.append("|---|---|---|---|---|---|")
    for v, rows in d["refined"]["modes"].items():
        cells = []
        for name in ("short period", "phugoid", "dutch roll", "roll subsidence", "spiral"):
            row, nrow = rows.get(name, {}), d["nominal"]["modes"][v].get(name, {})
            if not row.get("jaxflight") or not row.get("jsbsim"):
                cells.append("-")
                continue
            a, b = row["jaxflight"], row["jsbsim"]
            if name == "phugoid" and a.get("period") and b.get("period"):
                cells.append(f"{a['period']:.1f} s / {b['period']:.1f} s ({row['period_ratio']:.2f}; "
                             f"{nrow.get('period_ratio', float('nan')):.2f})")
            else:
                cells.append(f"{a['natural_frequency']:.3f} / {b['natural_frequency']:.3f} "
                             f"({row['frequency_ratio']:.2f}; {nrow.get('frequency_ratio', float('nan')):.2f})")
        out.append(f"| {v} | " + " | ".join(cells) + " |")
    out.append("")
    checks = d["checks"]["refined"]
    met = [k for k, ok in checks.items() if ok]
    out.append(f"Criteria met by the refined model: {len(met)} of {len(checks)}; not met: "
               + "; ".join(k for k, ok in checks.items() if not ok) + ".")
    nchecks = d["checks"]["nominal"]
    out.append(f"Nominal model: {sum(nchecks.values())} of {len(nchecks)}.")
    return "\n".join(out)


if __name__ == "__main__":
    print(tables(json.loads(Path(sys.argv[1] if len(sys.argv) > 1 else RESULTS).read_text())))
