"""Markdown tables of benchmarks/results/c172_jsbsim.json (c172p) and c172x_jsbsim.json (for docs/c172.md).

    python benchmarks/c172_table.py [results.json [second.json]]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "c172_jsbsim.json"
SECOND = Path(__file__).parent / "results" / "c172x_jsbsim.json"
MODES = ("short period", "phugoid", "dutch roll", "roll subsidence", "spiral")


def _mode_cell(row, name, nrow=None):
    a, b = row.get("jaxflight"), row.get("jsbsim")
    if not a or not b:
        return "-"
    if name == "spiral":
        ta, tb = a.get("time_to_double"), b.get("time_to_double")
        cell = f"{ta:.0f} s / {tb:.0f} s" if ta and tb else "-"
        if nrow and nrow.get("jaxflight", {}).get("time_to_double"):
            cell += f" ({nrow['jaxflight']['time_to_double']:.0f} s)"
        return cell
    if name == "phugoid" and a.get("period") and b.get("period"):
        cell = f"{a['period']:.1f} s / {b['period']:.1f} s ({row['period_ratio']:.2f}"
        ratio = nrow.get("period_ratio") if nrow else None
        return cell + (f"; {ratio:.2f})" if ratio else ")")
    cell = f"{a['natural_frequency']:.3f} / {b['natural_frequency']:.3f} ({row['frequency_ratio']:.2f}"
    ratio = nrow.get("frequency_ratio") if nrow else None
    return cell + (f"; {ratio:.2f})" if ratio else ")")


def tables(d: dict, model: str, label: str = "refined") -> str:
    res, nom = d["refined"], d.get("nominal")
    out = [f"Level trim at 1000 m, jaxflight / JSBSim {model}" + (" (nominal = public data before the fit)" if nom
                                                                  else "") + ":\n"]
    if nom:
        out.append("| V [m/s] | alpha [deg] nominal | alpha [deg] fitted | JSBSim | throttle nominal | throttle fitted "
                   "| JSBSim | elevator nominal | elevator fitted | JSBSim |")
        out.append("|---|---|---|---|---|---|---|---|---|---|")
        for n, r in zip(nom["trim"], res["trim"]):
            flag = "" if r["status"] == "converged" else f" ({r['status']})"
            out.append(f"| {r['airspeed']:.0f}{flag} | {n['alpha_deg']:.2f} | {r['alpha_deg']:.2f} | "
                       f"{r['jsbsim_alpha_deg']:.2f} | {n['throttle']:.3f} | {r['throttle']:.3f} | "
                       f"{r['jsbsim_throttle']:.3f} | {n['elevator']:+.3f} | {r['elevator']:+.3f} | "
                       f"{r['jsbsim_elevator']:+.3f} |")
    else:
        out.append("| V [m/s] | alpha [deg] | JSBSim | throttle | JSBSim | elevator | JSBSim |")
        out.append("|---|---|---|---|---|---|---|")
        for r in res["trim"]:
            out.append(f"| {r['airspeed']:.0f} | {r['alpha_deg']:.2f} | {r['jsbsim_alpha_deg']:.2f} | "
                       f"{r['throttle']:.3f} | {r['jsbsim_throttle']:.3f} | {r['elevator']:+.3f} | "
                       f"{r['jsbsim_elevator']:+.3f} |")
    out.append("")
    out.append(f"Held-out manoeuvres at 50 m/s, 1000 m, 30 s open loop from each model's trim (RMS error; "
               f"criteria < 1 m/s, < 5 m, < 2 deg, < 2 deg){', nominal -> fitted' if nom else ''}:\n")
    out.append("| manoeuvre | airspeed [m/s] | altitude [m] | roll [deg] | pitch [deg] "
               "| JSBSim's roll excursion [deg] |")
    out.append("|---|---|---|---|---|---|")
    for name, m in res["manoeuvres"].items():
        r = m["rms"]
        if nom:
            nm = nom["manoeuvres"][name]["rms"]
            cells = [f"{nm[k]:.2f} -> {r[k]:.2f}" for k in ("airspeed", "altitude", "roll", "pitch")]
        else:
            cells = [f"{r[k]:.2f}" for k in ("airspeed", "altitude", "roll", "pitch")]
        out.append(f"| {name} | " + " | ".join(cells) + f" | {m['jsbsim_peak_excursion']['roll']:.1f} |")
    out.append("")
    out.append(f"Linear modes: natural frequency [rad/s] (phugoid: period [s]; spiral: time to double [s], negative "
               f"= time to halve), jaxflight / JSBSim {model}'s linearisation (ratio" + ("; nominal's" if nom else "")
               + "); criteria: frequencies within 20 %, phugoid period within 15 %, spiral sign and time "
               "within 30 %:\n")
    out.append("| V [m/s] | " + " | ".join(MODES) + " |")
    out.append("|---|---|---|---|---|---|")
    for v, rows in res["modes"].items():
        nrows = nom["modes"][v] if nom else {}
        out.append(f"| {v} | " + " | ".join(_mode_cell(rows.get(n, {}), n, nrows.get(n)) for n in MODES) + " |")
    out.append("")
    for key, r in (("fitted", res), ("nominal", nom)):
        if r is None:
            continue
        sc = r["score"]
        failed = [k for k, ok in r["checks"].items() if not ok]
        out.append(f"{key.capitalize()} model against {model}: {sc['total']} of {sc['of']} criteria (trim "
                   f"{sc['trim']}, manoeuvres {sc['manoeuvres']}, modes {sc['modes']}); not met: "
                   f"{'; '.join(failed) or 'none'}.")
    return "\n".join(out)


if __name__ == "__main__":
    first = Path(sys.argv[1]) if len(sys.argv) > 1 else RESULTS
    second = Path(sys.argv[2]) if len(sys.argv) > 2 else SECOND
    print(tables(json.loads(first.read_text()), "c172p"))
    if second.exists():
        print("\n" + tables(json.loads(second.read_text()), "c172x"))
