"""Style report: real takes and StyleModel samples side by side (issue: StyleModel quality).

    python eval/style_report.py [OUT_DIR] [--samples 20] [--seconds 10] [--seed 0]

For the normal walk (35_01 + 35_02) and the funky walk (131_01 + 131_02) it fits a model,
draws samples, and prints markdown tables: per-DOF statistics and band energies, the hip-knee
relation of the paper's Figure 4 scored by a kernel density of real frames, step-to-step
variation, a not-a-copy test on 1-s windows, diversity between seeds, and foot contacts of the
samples. Writes ``style_report.json`` and ``figure4_samples.png`` to OUT_DIR (default
``out/style_report``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from torchtexture import ContactError, StyleModel, read_bvh
from torchtexture.analysis.bands import decompose
from torchtexture.analysis.phases import FLIGHT, detect_contacts, find_feet, step_statistics
from torchtexture.analysis.stats import (
    band_energy_table,
    hip_knee_angles,
    leg_joints,
    main_rotation_column,
    nearest_window_distance,
    windows,
)
from torchtexture.data import cmu_take
from torchtexture.style.kde import kde_log_density

STYLES = {"normal walk": ("35_01", "35_02"), "funky walk": ("131_01", "131_02")}


def contact_summary(motions, planned=None) -> dict:
    steps, flight, agree, alternation, per10 = [], [], [], [], []
    no_contact = 0
    for i, m in enumerate(motions):
        try:
            c = detect_contacts(m)
        except ContactError:  # a foot that never rests: a broken take, counted as such
            no_contact += 1
            continue
        steps.append(step_statistics(c))
        flight.append(float((c.labels == FLIGHT).mean()))
        feet = [s.foot for s in c.steps]
        if len(feet) > 1:
            alternation.append(np.mean([a != b for a, b in zip(feet[:-1], feet[1:], strict=True)]))
        per10.append(len(c.steps) / m.duration * 10)
        if planned is not None:
            agree.append(float((c.labels == planned[i]).mean()))
    out = {
        "step_length_mean": float(np.nanmean([s["step_length_mean"] for s in steps])),
        "step_length_std": float(np.nanmean([s["step_length_std"] for s in steps])),
        "step_time_mean": float(np.nanmean([s["step_time_mean"] for s in steps])),
        "step_time_std": float(np.nanmean([s["step_time_std"] for s in steps])),
        "steps_per_10s": float(np.mean(per10)),
        "flight_fraction": float(np.mean(flight)),
        "alternation": float(np.mean(alternation)) if alternation else float("nan"),
        "takes_without_contact": no_contact,
    }
    if planned is not None:
        out["phase_agreement"] = float(np.mean(agree))
    return out


def report_style(name: str, takes: tuple[str, ...], n: int, seconds: float, seed: int) -> dict:
    raw = [read_bvh(cmu_take(t)) for t in takes]
    t0 = time.perf_counter()
    model = StyleModel().fit(raw)
    fit_s = time.perf_counter() - t0
    real = [model.prepare(m) for m in raw]
    t0 = time.perf_counter()
    bands, phases = model.sample_tables(n, seconds=seconds, seed=seed, progress=True)
    sample_s = time.perf_counter() - t0
    samples = model.to_motions(bands, prefix=f"{takes[0]}_sample")
    spec = model.spec_
    real_tabs = [spec.encode(m)[0] for m in real]
    samp_tabs = [spec.encode(m)[0] for m in samples]
    R, S = np.concatenate(real_tabs), np.concatenate(samp_tabs)
    names = spec.dof_names
    mu_r, sd_r, mu_s, sd_s = R.mean(0), R.std(0), S.mean(0), S.std(0)
    angle = np.array([not n_.startswith("root.") for n_ in names])

    # 1. DOF statistics and band energies
    K = model.bands
    e_real = band_energy_table([decompose(t, K) for t in real_tabs])
    e_samp = band_energy_table([decompose(t, K) for t in samp_tabs])
    feet = find_feet(model.spec_.skeleton)
    key = ["root.height", "root.forward_velocity"]
    for side in ("left", "right"):
        hip, knee = leg_joints(spec.skeleton, feet[side])
        for j in (hip, knee):
            ch = main_rotation_column(real[0].channels, spec.skeleton, j)
            key.append(spec.names[spec.channels.index(ch)])
    dof_rows = [{"dof": k, "real_mean": float(mu_r[spec.column(k)]),
                 "sample_mean": float(mu_s[spec.column(k)]),
                 "real_std": float(sd_r[spec.column(k)]),
                 "sample_std": float(sd_s[spec.column(k)])} for k in key]
    safe = sd_r > 1e-6
    dof_summary = {
        "median_abs_mean_diff_over_std": float(np.median(np.abs(mu_s - mu_r)[safe] / sd_r[safe])),
        "median_std_ratio": float(np.median(sd_s[safe] / sd_r[safe])),
    }
    band_rows = []
    for k in range(K):
        live = angle & (e_real[k] > 1e-9)
        band_rows.append({"band": k, "real_energy": float(e_real[k, angle].sum()),
                          "sample_energy": float(e_samp[k, angle].sum()),
                          "ratio": float(e_samp[k, angle].sum() / e_real[k, angle].sum()),
                          "median_dof_ratio": float(np.median(e_samp[k, live] / e_real[k, live]))})

    # 2. Figure 4 relation, leave-one-take-out
    hk_real = [hip_knee_angles(m) for m in real]
    hk_samp = np.concatenate([hip_knee_angles(m) for m in samples])
    held, samp = [], []
    for i in range(len(real)):
        ref = np.concatenate([hk_real[j] for j in range(len(real)) if j != i])
        held.append(kde_log_density(hk_real[i], ref).mean())
        samp.append(kde_log_density(hk_samp, ref).mean())
    fig4 = {"heldout_real_logp": float(np.mean(held)), "sample_logp": float(np.mean(samp)),
            "logp_ratio": float(np.mean(samp) / np.mean(held)),
            "density_ratio": float(np.exp(np.mean(samp) - np.mean(held)))}

    # 3 + 6. steps and contacts
    contacts = {"real": contact_summary(real),
                "samples": contact_summary(samples, planned=phases.numpy())}

    # 4 + 5. not a copy, diversity (z-scored DOF tables, 1-s windows)
    L = int(round(model.fps))
    z = [(t - mu_r) / np.where(safe, sd_r, 1.0) for t in real_tabs]
    zs = [(t - mu_r) / np.where(safe, sd_r, 1.0) for t in samp_tabs]
    real_between = nearest_window_distance(windows(z[1], L, 5), windows(z[0], L))
    ref_all = np.concatenate([windows(t, L) for t in z])
    samp_to_real = np.concatenate([nearest_window_distance(windows(t, L, 5), ref_all) for t in zs])
    div = np.concatenate([nearest_window_distance(windows(zs[i], L, 5),
                                                  windows(zs[(i + 1) % len(zs)], L))
                          for i in range(len(zs))])
    # fair version: a model of the first take alone, its samples against that take
    solo = StyleModel().fit(raw[0]).sample(n, seconds=seconds, seed=seed)
    solo_z = [(spec.encode(m)[0] - mu_r) / np.where(safe, sd_r, 1.0) for m in solo]
    solo_to_a = np.concatenate([nearest_window_distance(windows(t, L, 5), windows(z[0], L))
                                for t in solo_z])
    copy = {"real_take_to_other_take_median": float(np.median(real_between)),
            "solo_sample_to_its_take_median": float(np.median(solo_to_a)),
            "solo_sample_to_its_take_min": float(solo_to_a.min()),
            "real_take_to_other_take_min": float(real_between.min()),
            "sample_to_real_median": float(np.median(samp_to_real)),
            "sample_to_real_min": float(samp_to_real.min()),
            "sample_to_other_sample_median": float(np.median(div))}
    return {"style": name, "takes": list(takes), "model": repr(model), "fit_s": fit_s,
            "sample_s": sample_s, "samples": n, "seconds": seconds, "dofs": dof_rows,
            "dof_summary": dof_summary, "bands": band_rows, "figure4": fig4,
            "contacts": contacts, "not_a_copy": copy,
            "_scatter": (np.concatenate(hk_real), hk_samp)}


def print_report(results: list[dict]) -> None:
    for r in results:
        print(f"\n### {r['style']} ({' + '.join(r['takes'])}): {r['samples']} samples × "
              f"{r['seconds']:g} s at 30 fps (fit {r['fit_s']:.2f} s, sampling "
              f"{r['sample_s']:.2f} s)\n")
        print("| DOF | real mean | sample mean | real std | sample std |")
        print("|---|---:|---:|---:|---:|")
        for d in r["dofs"]:
            print(f"| {d['dof']} | {d['real_mean']:.3f} | {d['sample_mean']:.3f} | "
                  f"{d['real_std']:.3f} | {d['sample_std']:.3f} |")
        s = r["dof_summary"]
        print(f"\nAll DOFs: median |mean difference| / real std = "
              f"{s['median_abs_mean_diff_over_std']:.3f}; median std ratio (sample/real) = "
              f"{s['median_std_ratio']:.3f}\n")
        print("| band (0 = lowest) | real energy (deg², sum over angles) | sample energy | ratio |"
              " median ratio per angle |")
        print("|---|---:|---:|---:|---:|")
        for b in r["bands"]:
            print(f"| {b['band']} | {b['real_energy']:.3f} | {b['sample_energy']:.3f} | "
                  f"{b['ratio']:.2f} | {b['median_dof_ratio']:.2f} |")
        f = r["figure4"]
        print(f"\nFigure 4 (left hip vs knee), mean log-density under a KDE of the other real "
              f"take(s): held-out real {f['heldout_real_logp']:.3f}, samples "
              f"{f['sample_logp']:.3f}; log-density ratio {f['logp_ratio']:.3f}, "
              f"geometric-mean density ratio {f['density_ratio']:.3f}\n")
        c = r["contacts"]
        print("| contacts | step length (m) | step length std | step time (s) | step time std |"
              " steps / 10 s | L/R alternation | flight frames | planned-phase agreement |"
              " takes with a foot never resting |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for k in ("real", "samples"):
            v = c[k]
            agree = f"{v['phase_agreement']:.2f}" if "phase_agreement" in v else "–"
            print(f"| {k} | {v['step_length_mean']:.3f} | {v['step_length_std']:.3f} | "
                  f"{v['step_time_mean']:.3f} | {v['step_time_std']:.3f} | "
                  f"{v['steps_per_10s']:.1f} | {v['alternation']:.2f} | "
                  f"{v['flight_fraction']:.3f} | {agree} | {v['takes_without_contact']} |")
        n = r["not_a_copy"]
        print(f"\nNot a copy (RMS z-score distance of 1-s windows to the nearest 1-s window): "
              f"real take → other real take median {n['real_take_to_other_take_median']:.3f} "
              f"(min {n['real_take_to_other_take_min']:.3f}); sample → real data median "
              f"{n['sample_to_real_median']:.3f} (min {n['sample_to_real_min']:.3f}); "
              f"diversity, sample → another seed's sample median "
              f"{n['sample_to_other_sample_median']:.3f}. Leave-one-take-out: a model of "
              f"{r['takes'][0]} alone, its samples → {r['takes'][0]} median "
              f"{n['solo_sample_to_its_take_median']:.3f} (min "
              f"{n['solo_sample_to_its_take_min']:.3f}) against {r['takes'][1]} → "
              f"{r['takes'][0]} median {n['real_take_to_other_take_median']:.3f}")


def plot_figure4(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.8))
    for ax, r in zip(np.atleast_1d(axes), results, strict=True):
        real, samp = r["_scatter"]
        ax.scatter(samp[:, 0], samp[:, 1], s=2, alpha=0.25, color="tab:orange",
                   label=f"{r['samples']} samples")
        ax.scatter(real[:, 0], real[:, 1], s=4, color="tab:blue", label="real takes")
        ax.set_title(f"{r['style']}: knee vs hip (left leg)")
        ax.set_xlabel("hip flexion (deg)")
        ax.set_ylabel("knee flexion (deg)")
        ax.legend(loc="best", markerscale=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", default="out/style_report")
    p.add_argument("--samples", type=int, default=20)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = [report_style(name, takes, args.samples, args.seconds, args.seed)
               for name, takes in STYLES.items()]
    print_report(results)
    plot_figure4(results, out / "figure4_samples.png")
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    (out / "style_report.json").write_text(json.dumps(clean, indent=2))
    print(f"\nwrote {out / 'style_report.json'} and {out / 'figure4_samples.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
