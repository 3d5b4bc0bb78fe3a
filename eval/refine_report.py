"""Refinement report (issue 8): raw vs refined walkers vs real takes, all checked in MuJoCo.

    python eval/refine_report.py OUT [--n 20] [--seconds 10] [--iterations N]
        [--styles normal,funky] [--plans timeline,straight,circle,in-place]
        [--speed-sizes 1,10,100] [--dynamic-characters 4] [--skip-dynamic] [--skip-speed]
        [--skip-heldout]

For the normal walk (35_01 + 35_02) and the funky walk (131_01 + 131_02) it fits a model and
draws ``n`` characters along each plan — ``timeline`` (the default plan: each raw sample's own
timeline, its feet pinned where it put them), ``straight`` (12 steps), ``circle`` (radius 3 m,
sized to ``seconds``) and ``in-place`` (12 steps); every character has its own plan seed. Raw
samples, refined takes and the real takes at the samples' 30 fps (reference frame dropped,
``StyleModel.prepare``) all go through ``torchtexture.physics.check``. Then: contacts read back
by the same detector as the real takes (``style_report.contact_summary``), style kept (Figure 4
log-density ratio, band energies, not a copy, diversity, as in ``eval/style_report.py``), how
the pelvis height moves from frame to frame (its jumps are a glitch no foot figure shows), the
dynamic check's time upright on a few characters, the speed of batched sample + refine (each
size in its own process, so peak RSS is that size's), a held-out check (fit on 35_01, 35_02 as
the reference) and figures. Writes ``refine_report.json``, ``refine_report.md`` and PNGs to OUT.

``--iterations N`` caps the main loop at N steps (and ``min_iterations`` / ``final_iterations``
at N as well); without it the refinement runs with ``RefineParams()`` as the library ships it.
Straight and in-place plans of 12 steps differ in length from character to character; one call
needs one length, so all are cut to the shortest (``FootPlan.truncated``).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import warnings
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from torchtexture import ContactError, StyleModel, read_bvh
from torchtexture.analysis.bands import decompose
from torchtexture.analysis.phases import detect_contacts
from torchtexture.analysis.stats import (
    band_energy_table,
    hip_knee_angles,
    nearest_window_distance,
    windows,
)
from torchtexture.data import cmu_take
from torchtexture.physics import build_humanoid, check, check_report
from torchtexture.style.kde import kde_log_density
from torchtexture.style.plan import PlanError
from torchtexture.style.refine import RefineParams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe  # noqa: E402
from style_report import contact_summary as _contact_summary  # noqa: E402  (not a package)

STYLES = {"normal": ("normal walk", ("35_01", "35_02")),
          "funky": ("funky walk", ("131_01", "131_02"))}
PLANS = ("timeline", "straight", "circle", "in-place")
CHECK_KEYS = ("skate_mm", "penetrate_mm", "max_penetration_mm", "float_mm", "skate_ratio")
COLS = ("planted_mean_mm", "planted_max_mm", "plan_error_mm") + CHECK_KEYS
HEAD = ("planted mean mm", "planted max mm", "plan_error_mm (check)", "skate mm",
        "penetrate mm", "max pen mm", "float mm", "skate ratio")
PLAN_SEED = 1000  # character i of a plan kind gets plan seed PLAN_SEED + i


def contact_summary(motions, planned=None) -> dict:
    """``style_report.contact_summary``, quiet about means of nothing (no take with contacts)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return _contact_summary(motions, planned)


def plan_contacts(motions, plans, sampled: np.ndarray) -> dict:
    """``contact_summary`` read against each plan's own phase timeline (``plan.labels()``:
    the planned phases), plus the agreement with the phases the walk was sampled in
    (``sampled`` ``(n, T)``: for the walking plans their phases, with any the model has no
    data for replaced (``plan_labels_for``); a timeline plan departs from its sample's where
    it closes flights, drops 1-2-frame taps and lifts the heel) and the plans' own L/R
    alternation (consecutive footfalls on different feet)."""
    for k, (p, m) in enumerate(zip(plans, motions, strict=True)):
        if p.frames != len(m):
            raise ValueError(f"plan {k} has {p.frames} frames, its walk {len(m)}")
    out = contact_summary(motions, planned=np.stack([p.labels() for p in plans]))
    agree = []
    for m, s in zip(motions, sampled, strict=True):
        try:
            agree.append(float((detect_contacts(m).labels == s).mean()))
        except ContactError:  # counted in takes_without_contact
            continue
    out["sampled_agreement"] = float(np.mean(agree)) if agree else float("nan")
    alt = []
    for p in plans:
        feet = [f.foot for f in p.footfalls]
        if len(feet) > 1:
            alt.append(np.mean([a != b for a, b in zip(feet[:-1], feet[1:], strict=True)]))
    out["plan_alternation"] = float(np.mean(alt)) if alt else float("nan")
    return out


def refine_params(iterations: int | None) -> RefineParams:
    p = RefineParams()
    if iterations is None:
        return p
    return replace(p.capped(iterations), final_iterations=min(p.final_iterations, iterations))


def synthesize(model: StyleModel, kind: str, n: int, seconds: float, params: RefineParams,
               seed: int = 0):
    """``n`` refined characters along plans of ``kind``, each with its own plan seed."""
    if kind == "timeline":
        return model.synthesize(n, seconds=seconds, seed=seed, refine=True,
                                refine_params=params), []
    rejected: list[dict] = []
    if kind == "circle":
        plans = [build_plan(model, kind, i, rejected, steps=None, seconds=seconds, radius=3.0)
                 for i in range(n)]
        return model.synthesize(n, seconds=seconds, seed=seed, plan=plans, refine=True,
                                refine_params=params), rejected
    plans = [build_plan(model, kind, i, rejected, steps=12) for i in range(n)]
    frames = min(p.frames for p in plans)
    plans = [p.truncated(frames) if p.frames > frames else p for p in plans]
    return model.synthesize(n, seed=seed, plan=plans, refine=True,
                            refine_params=params), rejected


def build_plan(model: StyleModel, kind: str, i: int, rejected: list, **kw):
    """Character ``i``'s plan, seed ``PLAN_SEED + i``; a seed whose plan the builder itself
    rejects (``PlanError``) is logged in ``rejected`` and the next seed
    ``PLAN_SEED + 1000·k + i`` is tried."""
    for k in range(20):
        s = PLAN_SEED + 1000 * k + i
        try:
            return model.plan(kind, seed=s, **kw)
        except PlanError as e:
            rejected.append({"character": i, "seed": s, "error": str(e)})
    raise PlanError(f"no valid {kind} plan for character {i} in 20 seeds")


# ---------------------------------------------------------------- foot figures
def footfall_figures(fits) -> dict:
    """Planted-foot error of one character from its FootfallFit list."""
    if not fits:
        return {"planted_mean_mm": float("nan"), "planted_max_mm": float("nan"), "footfalls": 0,
                "missed": 0}
    return {"planted_mean_mm": float(np.mean([f.mean_mm for f in fits])),
            "planted_max_mm": float(max(f.max_mm for f in fits)), "footfalls": len(fits),
            "missed": int(sum(f.missed for f in fits))}


PELVIS_JUMP = 0.05  # m in one frame: a take whose pelvis moves more has a visible jump


def pelvis_figures(motions) -> dict:
    """How the pelvis (root) height moves from frame to frame: the largest and 99th
    percentile change in a frame (m), vertical acceleration (m/s², second difference), and
    how many takes have a change of more than :data:`PELVIS_JUMP` in one frame (takes of
    fewer than 3 frames are left out; NaN if none is left)."""
    ys = [(m.root_positions()[:, 1], m.fps) for m in motions]
    ys = [(y, fps) for y, fps in ys if len(y) >= 3]
    if not ys:
        nan = float("nan")
        return {"jump_max_m": nan, "jump_p99_m": nan, "accel_p99": nan, "accel_max": nan,
                "takes_with_jump": 0, "takes": len(motions)}
    dh = [np.abs(np.diff(y)) for y, _ in ys]
    d = np.concatenate(dh)
    a = np.concatenate([np.abs(np.diff(y, 2)) * fps ** 2 for y, fps in ys])
    return {"jump_max_m": float(d.max()), "jump_p99_m": float(np.percentile(d, 99)),
            "accel_p99": float(np.percentile(a, 99)), "accel_max": float(a.max()),
            "takes_with_jump": int(sum(x.max() > PELVIS_JUMP for x in dh)),
            "takes": len(motions)}


def check_rows(motions, plans, hum) -> list[dict]:
    rows = []
    for i, m in enumerate(motions):
        steps = plans[i].check_steps() if plans is not None else None
        rows.append(check(m, plan=steps, humanoid=hum))
    return rows


def summarise(rows: list[dict], fits=None) -> dict:
    """Mean and worst (per column, over characters) of check rows (+ footfall fits)."""
    per = []
    for i, r in enumerate(rows):
        d = {k: float(r[k]) for k in CHECK_KEYS}
        d["plan_error_mm"] = float(r["plan_error_mm"]) if r.get("plan_error_mm") is not None \
            else float("nan")
        if fits is not None:
            d.update(footfall_figures(fits[i]))
        per.append(d)
    mean = {k: float(np.mean([d[k] for d in per])) for k in per[0]}
    worst = {k: float(np.max([d[k] for d in per])) for k in per[0]}
    if fits is not None:  # pooled over every footfall of every character
        allf = [f for ff in fits for f in ff]
        mean["planted_mean_mm"] = float(np.mean([f.mean_mm for f in allf])) if allf \
            else float("nan")
        mean["planted_max_mm"] = float(np.mean([d["planted_max_mm"] for d in per]))
        worst["planted_mean_mm"] = float(np.max([d["planted_mean_mm"] for d in per]))
        mean["missed_footfalls"] = int(sum(d["missed"] for d in per))
        mean["footfalls"] = len(allf)
    return {"mean": mean, "worst": worst, "per_character": per}


def fmt(v, spec: str = "{:.2f}") -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return spec.format(v)


def check_row(name: str, d: dict) -> str:
    specs = ["{:.2f}"] * 7 + ["{:.3f}"]
    return f"| {name} | " + " | ".join(fmt(d.get(k), s) for k, s in zip(COLS, specs,
                                                                       strict=True)) + " |"


def targets(refined: dict, real: dict) -> dict:
    """Issue 8 foot targets on one plan's refined takes: value, goal, met."""
    m, w = refined["mean"], refined["worst"]
    out = {
        "planted mean < 2 mm": (m["planted_mean_mm"], m["planted_mean_mm"] < 2.0),
        "planted max < 10 mm": (w["planted_max_mm"], w["planted_max_mm"] < 10.0),
        "skate < 1.0 mm": (m["skate_mm"], m["skate_mm"] < 1.0),
        "penetrate < 0.5 mm": (m["penetrate_mm"], m["penetrate_mm"] < 0.5),
        "max pen < 5 mm": (w["max_penetration_mm"], w["max_penetration_mm"] < 5.0),
        f"float ≤ real {real['float_mm']:.2f} mm": (m["float_mm"],
                                                   m["float_mm"] <= real["float_mm"]),
        f"skate ratio ≤ real {real['skate_ratio']:.3f}": (m["skate_ratio"],
                                                          m["skate_ratio"] <= real["skate_ratio"]),
    }
    return {k: {"value": float(v), "met": bool(ok)} for k, (v, ok) in out.items()}


def target_line(t: dict, spec: str = "{:.2f}") -> str:
    return "; ".join(f"{k}: {spec.format(v['value'])} {'met' if v['met'] else 'NOT met'}"
                     for k, v in t.items())


# ---------------------------------------------------------------- style kept
class StyleRef:
    """The real takes' tables of one style, as eval/style_report.py scores samples."""

    def __init__(self, model: StyleModel, real):
        spec = model.spec_
        self.model, self.spec, self.real = model, spec, real
        self.real_tabs = [spec.encode(m)[0] for m in real]
        R = np.concatenate(self.real_tabs)
        self.mu, self.sd = R.mean(0), R.std(0)
        self.safe = self.sd > 1e-6
        self.angle = np.array([not n_.startswith("root.") for n_ in spec.dof_names])
        self.K = model.bands
        self.e_real = band_energy_table([decompose(t, self.K) for t in self.real_tabs])
        self.hk_real = [hip_knee_angles(m) for m in real]
        self.L = int(round(model.fps))
        self.z = [self.z_score(t) for t in self.real_tabs]
        self.ref_all = np.concatenate([windows(t, self.L) for t in self.z])
        held = []
        for i in range(len(real)):
            held.append(kde_log_density(self.hk_real[i], self.ref_kde(i)).mean())
        self.held = float(np.mean(held))

    def z_score(self, t):
        return (t - self.mu) / np.where(self.safe, self.sd, 1.0)

    def ref_kde(self, i: int):
        return np.concatenate([self.hk_real[j] for j in range(len(self.real)) if j != i])

    def score(self, motions) -> dict:
        tabs = [self.spec.encode(m)[0] for m in motions]
        e = band_energy_table([decompose(t, self.K) for t in tabs])
        bands = []
        for k in range(self.K):
            live = self.angle & (self.e_real[k] > 1e-9)
            bands.append({"band": k,
                          "ratio": float(e[k, self.angle].sum() / self.e_real[k, self.angle].sum()),
                          "median_dof_ratio": float(np.median(e[k, live] / self.e_real[k, live]))})
        hk = np.concatenate([hip_knee_angles(m) for m in motions])
        samp = float(np.mean([kde_log_density(hk, self.ref_kde(i)).mean()
                              for i in range(len(self.real))]))
        zs = [self.z_score(t) for t in tabs]
        to_real = np.concatenate([nearest_window_distance(windows(t, self.L, 5), self.ref_all)
                                  for t in zs])
        div = np.concatenate([nearest_window_distance(windows(zs[i], self.L, 5),
                                                      windows(zs[(i + 1) % len(zs)], self.L))
                              for i in range(len(zs))])
        return {"figure4_logp": samp, "figure4_logp_ratio": samp / self.held, "bands": bands,
                "to_real_median": float(np.median(to_real)),
                "to_real_min": float(to_real.min()),
                "diversity_median": float(np.median(div)) if len(zs) > 1 else float("nan")}

    def real_score(self) -> dict:
        between = nearest_window_distance(windows(self.z[1], self.L, 5), windows(self.z[0], self.L))
        bands = [{"band": k, "ratio": 1.0, "median_dof_ratio": 1.0} for k in range(self.K)]
        return {"figure4_logp": self.held, "figure4_logp_ratio": 1.0, "bands": bands,
                "to_real_median": float(np.median(between)), "to_real_min": float(between.min()),
                "diversity_median": float("nan")}


def dynamic_upright(motions) -> list[float]:
    from torchtexture.physics.dynamics import track
    return [float(track(m).to_dict()["upright_s"]) for m in motions]


# ---------------------------------------------------------------- one style
def report_style(key: str, args, params: RefineParams) -> dict:
    name, takes = STYLES[key]
    raw_takes = [read_bvh(cmu_take(t)) for t in takes]
    t0 = time.perf_counter()
    model = StyleModel().fit(raw_takes)
    fit_s = time.perf_counter() - t0
    real = [model.prepare(t) for t in raw_takes]
    hum = build_humanoid(real[0].skeleton)
    real_rows = check_rows(real, None, hum)
    real_sum = summarise(real_rows)
    ref = StyleRef(model, real)
    out = {"style": name, "takes": list(takes), "fit_s": fit_s, "real": real_sum,
           "real_contacts": contact_summary(real), "real_style": ref.real_score(),
           "real_pelvis": pelvis_figures(real), "plans": {}}
    keep = None
    for kind in args.plans:
        t0 = time.perf_counter()
        syn, rejected = synthesize(model, kind, args.n, args.seconds, params, args.seed)
        wall = time.perf_counter() - t0
        res = syn.refinement
        plans = syn.plans
        raw = summarise(check_rows(syn.raw, plans, hum))
        ref_rows = summarise(check_rows(syn.motions, plans, hum), res.footfalls)
        phases = syn.phases.numpy()
        d = {"seconds": syn.motions[0].duration, "frames": int(phases.shape[1]),
             "wall_s": wall, "refine_s": float(res.seconds),
             "iterations_mean": float(np.mean(res.iterations)),
             "converged": int(np.sum(res.converged)),
             "raw": raw, "refined": ref_rows, "targets": targets(ref_rows, real_sum["mean"]),
             "contacts": {"raw": plan_contacts(syn.raw, plans, phases),
                          "refined": plan_contacts(syn.motions, plans, phases)},
             "style": {"raw": ref.score(syn.raw), "refined": ref.score(syn.motions)},
             "pelvis": {"raw": pelvis_figures(syn.raw), "refined": pelvis_figures(syn.motions)},
             "history": res.history, "rejected_plan_seeds": rejected}
        print(f"[{name} / {kind}] {args.n} × {d['seconds']:.2f} s: sample+refine {wall:.1f} s, "
              f"iterations {d['iterations_mean']:.1f}, converged {d['converged']}/{args.n}",
              flush=True)
        out["plans"][kind] = d
        if kind == "timeline" or keep is None:
            keep = (kind, syn)
    # dynamic check and figures on the default plan (or the first one run)
    kind, syn = keep
    if not args.skip_dynamic:
        k = min(args.dynamic_characters, args.n)
        t0 = time.perf_counter()
        out["dynamic"] = {"plan": kind, "characters": k,
                          "real": dynamic_upright(real),
                          "raw": dynamic_upright(syn.raw[:k]),
                          "refined": dynamic_upright(syn.motions[:k])}
        out["dynamic"]["wall_s"] = time.perf_counter() - t0
    out["figures"] = plot_style(key, name, kind, syn, Path(args.out))
    return out


# ---------------------------------------------------------------- held out
def report_heldout(args, params: RefineParams) -> dict:
    fit_t, held_t = "35_01", "35_02"
    a, b = read_bvh(cmu_take(fit_t)), read_bvh(cmu_take(held_t))
    model = StyleModel().fit(a)
    real_fit, real_held = model.prepare(a), model.prepare(b)
    hum = build_humanoid(real_fit.skeleton)
    t0 = time.perf_counter()
    syn = model.synthesize(args.n, seconds=args.seconds, seed=args.seed, refine=True,
                           refine_params=params)
    wall = time.perf_counter() - t0
    res = syn.refinement
    held = summarise(check_rows([real_held], None, hum))
    fit = summarise(check_rows([real_fit], None, hum))
    raw = summarise(check_rows(syn.raw, syn.plans, hum))
    refined = summarise(check_rows(syn.motions, syn.plans, hum), res.footfalls)
    phases = syn.phases.numpy()
    # Figure 4 against the held-out take: samples vs the fitted take's own frames
    hk_held = hip_knee_angles(real_held)
    base = float(kde_log_density(hip_knee_angles(real_fit), hk_held).mean())
    fig4 = {name: float(kde_log_density(np.concatenate([hip_knee_angles(m) for m in ms]),
                                        hk_held).mean()) / base
            for name, ms in (("raw", syn.raw), ("refined", syn.motions))}
    print(f"[held out: fit {fit_t}] {args.n} × {args.seconds:g} s: sample+refine {wall:.1f} s, "
          f"iterations {np.mean(res.iterations):.1f}", flush=True)
    return {"fit": fit_t, "held_out": held_t, "wall_s": wall,
            "iterations_mean": float(np.mean(res.iterations)),
            "real_held_out": held, "real_fit": fit, "raw": raw, "refined": refined,
            "targets": targets(refined, held["mean"]),
            "contacts": {"real_held_out": contact_summary([real_held]),
                         "raw": plan_contacts(syn.raw, syn.plans, phases),
                         "refined": plan_contacts(syn.motions, syn.plans, phases)},
            "figure4_logp_ratio_vs_heldout": fig4}


# ---------------------------------------------------------------- speed
def speed_child(n: int, seconds: float, iterations: int | None) -> None:
    """One size of the speed curve, in its own process (prints one JSON line)."""
    model = StyleModel().fit([read_bvh(cmu_take(t)) for t in STYLES["normal"][1]])
    model.refine_problem(refine_params(iterations).window)  # built once per model, not timed
    t0 = time.perf_counter()
    syn = model.synthesize(n, seconds=seconds, seed=0, refine=True,
                           refine_params=refine_params(iterations))
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KB on Linux
    print(json.dumps({"characters": n, "seconds": seconds, "wall_s": wall,
                      "refine_s": float(syn.refinement.seconds),
                      "iterations_mean": float(np.mean(syn.refinement.iterations)),
                      "converged": int(np.sum(syn.refinement.converged)),
                      "peak_rss_mb": rss}))


def speed_run(n: int, args) -> dict:
    """One size of the speed curve, run in a child process of this script."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_speed-child", str(n),
           "--seconds", str(args.seconds)]
    if args.iterations is not None:
        cmd += ["--iterations", str(args.iterations)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"speed run of {n} characters failed:\n{out.stderr[-2000:]}")
    row = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"[speed] {n} × {args.seconds:g} s: {row['wall_s']:.1f} s, "
          f"{row['peak_rss_mb']:.0f} MB", flush=True)
    return row


# ---------------------------------------------------------------- figures
def plot_style(key: str, name: str, kind: str, syn, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plan = syn.plans[0]
    steps = plan.check_steps()
    reps = {"raw": check_report(syn.raw[0], plan=steps),
            "refined": check_report(syn.motions[0], plan=steps)}
    fig, axes = plt.subplots(2, 2, figsize=(13, 6), sharex=True)
    for col, side in enumerate(("left", "right")):
        for lab, rep, color in (("raw", reps["raw"], "tab:orange"),
                                ("refined", reps["refined"], "k")):
            s = rep.series
            t_pair = s.time[:-1] + 0.5 / rep.fps
            h, v = s.height[side], s.speed[side]
            axes[0, col].plot(s.time if h.shape[0] == s.time.shape[0] else t_pair, 1e2 * h,
                              lw=1, color=color, label=lab)
            axes[1, col].plot(s.time if v.shape[0] == s.time.shape[0] else t_pair, v,
                              lw=1, color=color, label=lab)
        for f in plan.footfalls:
            if f.foot == side:
                for ax in axes[:, col]:
                    ax.axvspan(f.start / plan.fps, f.end / plan.fps, color="tab:blue", alpha=0.12,
                               lw=0)
        axes[0, col].axhline(0.0, color="0.4", lw=1)
        axes[0, col].set_ylabel("lowest foot point (cm)")
        axes[1, col].set_ylabel("horizontal speed (m/s)")
        axes[1, col].set_xlabel("time (s)")
        axes[0, col].set_title(f"{name}, {kind} plan, character 0: {side} foot "
                               "(blue: planned footfalls)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    feet = out / f"feet_{key}.png"
    fig.savefig(feet, dpi=100)
    plt.close(fig)

    hist = syn.refinement.history
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(hist))
    ax.semilogy(x, [max(h["pin_max_mm"], 1e-3) for h in hist], label="worst pinned point (mm)")
    ax.semilogy(x, [max(h["below_max_mm"], 1e-3) for h in hist],
                label="deepest point below floor (mm)")
    final = [i for i, h in enumerate(hist) if h["stage"] != "main"]
    if final:
        ax.axvline(final[0], color="0.5", ls=":", lw=1, label="last pass starts")
    ax.set_xlabel("Adam step (mean over characters)")
    ax.set_ylabel("mm")
    ax.set_title(f"{name}, {kind} plan: pin error per iteration")
    ax.legend(fontsize=8)
    fig.tight_layout()
    pin = out / f"pin_error_{key}.png"
    fig.savefig(pin, dpi=100)
    plt.close(fig)
    return [str(feet), str(pin)]


# ---------------------------------------------------------------- tables
def real_and_plan_rows(row, real: dict, plans: dict, part: str) -> list[str]:
    """Table rows: the real takes', then each plan's raw and refined ``part``."""
    return [row("real takes", real)] + [row(f"{kind}: {s}", d[part][s])
                                        for kind, d in plans.items() for s in ("raw", "refined")]


def style_tables(r: dict, args) -> str:
    L = [f"### {r['style']} ({' + '.join(r['takes'])}): {args.n} characters × "
         f"{args.seconds:g} s, 30 fps\n"]
    L.append("Foot figures (`torchtexture.physics.check`; planted-foot error from the "
             "refinement's footfall fits, pooled mean and per-character max; `plan_error_mm` "
             "from `check` against `plan.check_steps()`; worst = per column, the worst "
             "character):\n")
    L.append("| takes | " + " | ".join(HEAD) + " |")
    L.append("|---|" + "---:|" * len(HEAD))
    L.append(check_row(f"real takes {' + '.join(r['takes'])} (mean)", r["real"]["mean"]))
    for kind, d in r["plans"].items():
        L.append(check_row(f"{kind}: raw (mean)", d["raw"]["mean"]))
        L.append(check_row(f"{kind}: refined (mean)", d["refined"]["mean"]))
        L.append(check_row(f"{kind}: refined (worst character)", d["refined"]["worst"]))
    L.append("")
    for kind, d in r["plans"].items():
        m = d["refined"]["mean"]
        L.append(f"- targets, {kind} ({d['frames']} frames, {m['missed_footfalls']} of "
                 f"{m['footfalls']} footfalls reported missed, iterations "
                 f"{d['iterations_mean']:.0f}, converged {d['converged']}/{args.n}): "
                 + target_line(d["targets"]))
        if d["rejected_plan_seeds"]:
            bad = d["rejected_plan_seeds"]
            L.append(f"  - the {kind} plan builder itself rejected {len(bad)} plan seed(s) "
                     f"(next seed used), e.g. seed {bad[0]['seed']}: {bad[0]['error']}")
    L.append("\nContacts read back by the detector (`style_report.contact_summary`):\n")
    L.append("| takes | steps / 10 s | L/R alternation | the plans' own alternation "
             "| flight frames | planned-phase agreement | agreement with the sampled phases "
             "| takes with a foot never resting |")
    L.append("|---|---:|---:|---:|---:|---:|---:|---:|")

    def crow(label, c):
        return (f"| {label} | {fmt(c['steps_per_10s'], '{:.1f}')} | {fmt(c['alternation'])} | "
                f"{fmt(c.get('plan_alternation'))} | "
                f"{fmt(c['flight_fraction'], '{:.3f}')} | {fmt(c.get('phase_agreement'))} | "
                f"{fmt(c.get('sampled_agreement'))} | {c['takes_without_contact']} |")

    L += real_and_plan_rows(crow, r["real_contacts"], r["plans"], "contacts")
    L.append("")
    for kind, d in r["plans"].items():
        c = d["contacts"]["refined"]
        ok = [f"alternation {fmt(c['alternation'])} "
              f"{'met' if c['alternation'] >= 0.95 else 'NOT met'} (the plans' own "
              f"{fmt(c['plan_alternation'])}, the takes' {fmt(r['real_contacts']['alternation'])})",
              f"agreement {fmt(c['phase_agreement'])} "
              f"{'met' if c['phase_agreement'] >= 0.9 else 'NOT met'}",
              f"foot never resting {c['takes_without_contact']} "
              f"{'met' if c['takes_without_contact'] == 0 else 'NOT met'}"]
        if r["takes"][0].startswith("35"):
            ok.insert(1, f"flight {fmt(c['flight_fraction'], '{:.3f}')} "
                         f"{'met' if c['flight_fraction'] <= 0.03 else 'NOT met'}")
        L.append(f"- contact targets, {kind} refined: " + "; ".join(ok))
    K = len(r["real_style"]["bands"])
    L.append("\nStyle kept (Figure 4 log-density ratio vs held-out real frames; band energy "
             "ratio vs real, sum over angles (median per angle); 1-s windows: median distance "
             "to the nearest real window (real row: one take → the other), diversity: to "
             "another character's):\n")
    L.append("| takes | Fig. 4 log-density ratio | " +
             " | ".join(f"band {k} ratio (per angle)" for k in range(K)) +
             " | not a copy, median | diversity, median |")
    L.append("|---|" + "---:|" * (K + 3))

    def srow(label, s):
        b = " | ".join(f"{x['ratio']:.2f} ({x['median_dof_ratio']:.2f})" for x in s["bands"])
        return (f"| {label} | {s['figure4_logp_ratio']:.3f} | {b} | {s['to_real_median']:.3f} "
                f"| {fmt(s['diversity_median'], '{:.3f}')} |")

    L += real_and_plan_rows(srow, r["real_style"], r["plans"], "style")
    L.append("")
    normal = r["takes"][0].startswith("35")
    for kind, d in r["plans"].items():
        s, w = d["style"]["refined"], d["style"]["raw"]
        bands = [x["ratio"] for x in s["bands"]]
        ok = [f"bands {', '.join(f'{b:.2f}' for b in bands)} "
              f"{'met' if all(0.75 <= b <= 1.3 for b in bands) else 'NOT met'} (0.75–1.3)"]
        if normal:
            f4 = s["figure4_logp_ratio"]
            ok.insert(0, f"Fig. 4 {f4:.3f} {'met' if 0.97 <= f4 <= 1.03 else 'NOT met'} "
                         "(0.97–1.03)")
        else:
            top = s["bands"][-1]["median_dof_ratio"]
            ok.append(f"top band per angle {top:.2f}× {'met' if top <= 2 else 'NOT met'} (≤ 2×)")
        ok.append(f"not a copy {s['to_real_median']:.3f} vs raw {w['to_real_median']:.3f} "
                  f"{'met' if s['to_real_median'] >= w['to_real_median'] else 'NOT met'}")
        if np.isfinite(s["diversity_median"]):
            ok.append(f"diversity {s['diversity_median']:.3f} vs raw "
                      f"{w['diversity_median']:.3f} "
                      f"{'met' if s['diversity_median'] >= w['diversity_median'] else 'NOT met'}")
        L.append(f"- style targets, {kind} refined: " + "; ".join(ok))
    L.append(f"\nPelvis height from frame to frame (root y at 30 fps: the largest and 99th "
             f"percentile change in one frame, vertical acceleration; not an issue target — a "
             f"jump of more than {PELVIS_JUMP * 100:g} cm in a frame is a visible glitch):\n")
    L.append("| takes | largest change in a frame (m) | 99th pct (m) | vertical accel 99th pct "
             "(m/s²) | vertical accel max (m/s²) | takes with a jump |")
    L.append("|---|---:|---:|---:|---:|---:|")

    def prow(label, q):
        return (f"| {label} | {q['jump_max_m']:.3f} | {q['jump_p99_m']:.3f} | "
                f"{q['accel_p99']:.1f} | {q['accel_max']:.1f} | "
                f"{q['takes_with_jump']} of {q['takes']} |")

    L += real_and_plan_rows(prow, r["real_pelvis"], r["plans"], "pelvis")
    if "dynamic" in r:
        dy = r["dynamic"]
        L.append(f"\nDynamic check (`physics.dynamics.track`, time upright; the first "
                 f"{dy['characters']} characters of the {dy['plan']} plan only, the real takes "
                 f"at 30 fps): real {np.mean(dy['real']):.2f} s "
                 f"({', '.join(f'{x:.2f}' for x in dy['real'])}), raw "
                 f"{np.mean(dy['raw']):.2f} s, refined {np.mean(dy['refined']):.2f} s "
                 f"(refined per character: {', '.join(f'{x:.2f}' for x in dy['refined'])}).")
    return "\n".join(L)


def heldout_table(h: dict, args) -> str:
    L = [f"### Held out: fit on {h['fit']} only, {args.n} characters × {args.seconds:g} s "
         f"(timeline plan), {h['held_out']} as the real reference\n"]
    L.append("| takes | " + " | ".join(HEAD) + " |")
    L.append("|---|" + "---:|" * len(HEAD))
    L.append(check_row(f"real {h['held_out']} (held out)", h["real_held_out"]["mean"]))
    L.append(check_row(f"real {h['fit']} (fitted)", h["real_fit"]["mean"]))
    L.append(check_row("raw (mean)", h["raw"]["mean"]))
    L.append(check_row("refined (mean)", h["refined"]["mean"]))
    L.append(check_row("refined (worst character)", h["refined"]["worst"]))
    c = h["contacts"]
    L.append(f"\n- targets (vs {h['held_out']}): " + target_line(h["targets"]))
    L.append(f"- contacts, refined: alternation {fmt(c['refined']['alternation'])} (the plans' "
             f"own {fmt(c['refined'].get('plan_alternation'))}), flight "
             f"{fmt(c['refined']['flight_fraction'], '{:.3f}')}, planned-phase agreement "
             f"{fmt(c['refined'].get('phase_agreement'))} (with the sampled phases "
             f"{fmt(c['refined'].get('sampled_agreement'))}), takes with a foot never resting "
             f"{c['refined']['takes_without_contact']} (raw: {fmt(c['raw']['alternation'])}, "
             f"{fmt(c['raw']['flight_fraction'], '{:.3f}')}, "
             f"{fmt(c['raw'].get('phase_agreement'))}, {c['raw']['takes_without_contact']})")
    f = h["figure4_logp_ratio_vs_heldout"]
    L.append(f"- Figure 4 log-density under a KDE of {h['held_out']}, relative to {h['fit']}'s "
             f"own frames: raw {f['raw']:.3f}, refined {f['refined']:.3f}")
    return "\n".join(L)


def speed_table(rows: list[dict], args) -> str:
    L = ["### Speed: batched sample + refine, normal walk, default plan\n",
         f"Measured on: {describe()}.\n",
         "| characters × s | wall time (s) | refine (s) | iterations (mean) | converged | "
         "peak RSS (MB) |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        L.append(f"| {r['characters']} × {r['seconds']:g} | {r['wall_s']:.1f} | "
                 f"{r['refine_s']:.1f} | {r['iterations_mean']:.1f} | "
                 f"{r['converged']}/{r['characters']} | {r['peak_rss_mb']:.0f} |")
    by = {r["characters"]: r for r in rows}
    ok = []
    if 1 in by:
        ok.append(f"1 × 10 s < 2 s: {by[1]['wall_s']:.1f} s "
                  f"{'met' if by[1]['wall_s'] < 2 else 'NOT met'}")
    if 100 in by:
        ok.append(f"100 × 10 s < 30 s: {by[100]['wall_s']:.1f} s "
                  f"{'met' if by[100]['wall_s'] < 30 else 'NOT met'}")
    peak = max(r["peak_rss_mb"] for r in rows)
    ok.append(f"peak memory < 4 GB: {peak:.0f} MB {'met' if peak < 4096 else 'NOT met'}")
    L.append("\n- targets: " + "; ".join(ok))
    return "\n".join(L)


# ---------------------------------------------------------------- main
def git_state() -> dict:
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--short", "torchtexture"], cwd=root,
                               capture_output=True, text=True).stdout.split("\n")
        return {"commit": head, "modified_library_files": [d for d in dirty if d.strip()]}
    except OSError:
        return {}


def choices(p: argparse.ArgumentParser, text: str, allowed, what: str) -> list[str]:
    """The comma-separated names in ``text``; a name not in ``allowed`` is a usage error."""
    names = [s for s in text.split(",") if s]
    for s in names:
        if s not in allowed:
            p.error(f"unknown {what} {s!r}; choose from {', '.join(allowed)}")
    return names


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", default="out/refine_report")
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--styles", default="normal,funky")
    p.add_argument("--plans", default=",".join(PLANS))
    p.add_argument("--speed-sizes", default="1,10,100")
    p.add_argument("--dynamic-characters", type=int, default=4)
    p.add_argument("--skip-dynamic", action="store_true")
    p.add_argument("--skip-speed", action="store_true")
    p.add_argument("--skip-heldout", action="store_true")
    p.add_argument("--_speed-child", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args._speed_child is not None:
        speed_child(args._speed_child, args.seconds, args.iterations)
        return 0
    args.styles = choices(p, args.styles, STYLES, "style")
    args.plans = choices(p, args.plans, PLANS, "plan")
    args.speed_sizes = [int(s) for s in args.speed_sizes.split(",") if s]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = refine_params(args.iterations)
    t_all = time.perf_counter()
    report = {"settings": {"n": args.n, "seconds": args.seconds, "iterations": args.iterations,
                           "seed": args.seed, "styles": args.styles, "plans": args.plans,
                           "refine_params": asdict(params), "plan_seed": PLAN_SEED},
              "git": git_state(), "styles": {}}
    md = []

    def save(text: str | None = None) -> None:  # after every part, so a cut run keeps its parts
        if text is not None:
            md.append(text)
            print("\n" + text + "\n", flush=True)
        report["wall_s"] = time.perf_counter() - t_all
        tail = (f"Report wall time {report['wall_s']:.0f} s; settings: n={args.n}, "
                f"{args.seconds:g} s, iterations={args.iterations or 'default'}.")
        (out / "refine_report.md").write_text("\n\n".join([*md, tail]) + "\n")
        (out / "refine_report.json").write_text(json.dumps(report, indent=1, default=float))

    for key in args.styles:
        r = report_style(key, args, params)
        report["styles"][key] = r
        save(style_tables(r, args))
    if not args.skip_heldout:
        report["heldout"] = report_heldout(args, params)
        save(heldout_table(report["heldout"], args))
    if not args.skip_speed:
        report["speed"] = []
        for n in args.speed_sizes:
            report["speed"].append(speed_run(n, args))
            save()
        save(speed_table(report["speed"], args))
    save()
    print(f"\nwrote {out / 'refine_report.json'}, {out / 'refine_report.md'} and figures "
          f"(wall {report['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
