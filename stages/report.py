"""report: report.md with the paper's tables beside ours, each table as CSV and LaTeX, figures as PNG.

Every choice (each model's L, the best models) is made on the validation split; accuracies are the test
split's. Writes into its folder: report.md, architectures / convergence / comparison-mlp / comparison-nets / frequencies /
comparison-other / safety / search / timing / export / pool / verified / planning / repair / trajopt / synthetic / samplesize / cspace / geometry
(.csv, .tex), summary.csv (mean/std per model and L), accuracy-mlp.png, accuracy-nets.png, frequencies.png,
accuracy-other.png, safety.png, timing.png, planning.png, synthetic.png, samplesize.png, loss.png, cspace.png, models.png;
and <results>/report.md, the same text with links into report/.
"""

from __future__ import annotations

import functools
import json
import shutil

import numpy as np
import pandas as pd

from pipeline import atomic, figures, paper_results, planning_report, report, train
from pipeline.runner import STAGE_FILE, Context

NAME = "report"
PARAMS = ("report", "train", "export", "timing.segment_step", "planning", "synthetic", "samplesize", "cspace.resolution")
DEPS = ("generate", "encode", "search", "train", "export", "timing", "planning", "synthetic", "samplesize", "cspace", "geometry")
PACKAGES = ("numpy", "scipy", "pandas", "matplotlib")  # distributions whose versions its results depend on
OUTPUTS = {"report": "report.md", "table_csv": "{}.csv", "table_tex": "{}.tex", "figure": "{}.png"}  # and <results>/report.md, the same text with links into report/


def _scaled(resolved: dict) -> list[str]:
    """What this profile changed from the paper's protocol."""
    ours = {k: functools.reduce(lambda d, part: d[part], k.split("."), resolved) for k in paper_results.PROTOCOL}
    out = [f"`{k}` = {v} (paper: {paper_results.PROTOCOL[k]})" for k, v in ours.items() if v != paper_results.PROTOCOL[k]]
    out += [f"`train.max_samples.{f}` = {n} training rows (paper: all)" for f, n in resolved["train"]["max_samples"].items()]
    return out


def _engine_rule(t: dict) -> str:
    c = t["convergence"]
    return (f"Adam on binary cross-entropy until the loss on a {c['holdout']:.0%} held-out cut of the training rows has not improved for {c['patience']:,} updates "
            f"(checked every {c['eval_every']:,}; the best weights kept), at most {c['max_updates']:,} updates")


def _mlp_protocol(resolved: dict, runs: pd.DataFrame) -> str:
    """How the MLPs were trained, and what the stopping rule left them."""
    s, t = resolved["search"], resolved["train"]
    mlp = runs[report.in_table(runs, "mlp")]
    ran = (f"; they ran a median {mlp.n_updates.median():,.0f} updates ({mlp.n_updates.min():,.0f} to {mlp.n_updates.max():,.0f}), {mlp.capped.mean():.0%} of them to the cap"
           if len(mlp) else "")
    batch = f"mini-batches of {t['mlp_batch_size']}" if t["mlp_batch_size"] else "each configuration's own mini-batch (auto-sklearn's min(200, rows))"
    return (f"the PyTorch engine (`pipeline.nets.train_module`, one thread per worker): each scikit-learn configuration's layers, widths, activation, "
            f"L2 penalty (alpha) and learning rate, {batch}, scikit-learn's initialisation; {_engine_rule(t)}{ran}. Its own early_stopping key is replaced by that rule. "
            f"Search trials: scikit-learn's MLPClassifier, up to {s['mlp_max_epochs']} epochs, patience {s['mlp_patience']} epochs (auto-sklearn: 512 and 32).")


def _net_protocol(resolved: dict, torch_version: str) -> str:
    t = resolved["train"]
    rows = ", ".join(f"{n} {t['max_samples'][n]:,}" for n in t["nets"] if n in t["max_samples"]) or "the whole training split"
    return (f"PyTorch {torch_version}, {_engine_rule(t)}, learning rate {t['net_learning_rate']}, mini-batches of {t['net_batch_size']}, one thread per worker; "
            f"at L {t['net_L']}; training rows: {rows}; networks and frequency modes: " + ", ".join(f"{n} {'/'.join(m)}" for n, m in t["nets"].items()))


def _robot_loss_curves(ctx: Context, curves: dict) -> tuple[str, dict[str, np.ndarray]] | None:
    """The robot's loss-curve panel from train's curves: PT-MLP (fixed frequencies) at L = 0 and report.loss_L."""
    t, L = ctx.params.train, ctx.params.report.loss_L
    if "fixed" not in t.nets.get("mlp_torch", []):
        return None
    model = train.model_name("mlp_torch", t.net_mlp)
    runs = {label: [curves[train.Task.key_of(model, l, r)]["loss"] for r in range(t.repeats)] for label, l in (("raw (L = 0)", 0), (f"encoded (L = {L})", L))}
    epochs = min(len(c) for rs in runs.values() for c in rs)  # each run stops when it converges: the epochs every one ran
    return f"Robot (6D): {model}, raw against L = {L}, first {epochs} epochs", {label: np.array([c[:epochs] for c in rs]) for label, rs in runs.items()}


def _studies(ctx: Context, md: dict, manifest: dict, cmp: pd.DataFrame, train_rows: int):
    """The paper's qualitative studies: tables into md, figures into the report folder; returns the
    renderer of their sections."""
    out, alpha = ctx.out, ctx.params.report.alpha
    syn = ctx.params.synthetic
    field = json.loads(ctx.input("synthetic", "field").read_text())
    syn_runs = pd.read_csv(ctx.input("synthetic", "runs"))
    syn_curves = json.loads(ctx.input("synthetic", "curves").read_text())
    md["synthetic"] = report.write_table(report.synthetic_table(syn_runs, field["inputs"]), out, "synthetic", "2D synthetic study: mean test accuracy, raw against encoded input")
    with np.load(ctx.input("synthetic", "maps")) as z:
        figures.plot_synthetic({k: z[k] for k in ("truth", "raw", "encoded")},
                               {"truth": "ground truth (blue: collision)", "raw": "raw x, y (2 inputs)", "encoded": f"encoded, L = {syn.L} ({field['inputs']['encoded']} inputs)"}, out / "synthetic.png")
    loss_panels = [(f"2D synthetic: {field['net']}, raw against L = {syn.L}",
                    {label: np.array([syn_curves[f"{k}-r{r}"] for r in range(syn.repeats)]) for label, k in (("raw (L = 0)", "raw"), (f"encoded (L = {syn.L})", "encoded"))})]
    robot_panel = _robot_loss_curves(ctx, json.loads(ctx.input("train", "curves").read_text()))
    loss_panels += [robot_panel] if robot_panel else []
    figures.plot_loss_curves(loss_panels, ctx.output("figure", "loss"))

    ss_summary = pd.read_csv(ctx.input("samplesize", "summary"))
    ss_fit = json.loads(ctx.input("samplesize", "fit").read_text())
    figures.plot_sample_size(ss_summary, ss_fit["fits"], ss_fit["target"], paper_results.SAMPLE_SIZE_GAP_PCT, ctx.output("figure", "samplesize"))
    wide = ss_summary.assign(gap_pct=100 * ss_summary.gap_mean).pivot(index="n_train", columns="L", values=["train_mean", "test_mean", "gap_pct"])
    wide.columns = [f"{v.removesuffix('_mean').replace('_pct', ' %')} (L = {L})" for v, L in wide.columns]
    md["samplesize"] = report.write_table(wide.round(4), out, "samplesize", "Train and test accuracy against training rows")

    cs = pd.read_csv(ctx.input("cspace", "cspace"))
    with np.load(ctx.input("cspace", "maps")) as z:
        joints = [str(j) for j in z["joints"]]
        rows = [[(f"{r.model} " + ("raw" if r.variant == "raw" else f"L = {r.L}"), z[f"{r.model}|{r.L}"]) for r in cs[cs.variant == v].itertuples()] for v in ("raw", "encoded")]
        figures.plot_cspace(z["x"], z["y"], z["truth"], rows, joints, ctx.output("figure", "cspace"))
        truth_rate = float(z["truth"].mean())
    md["cspace"] = report.write_table(cs.set_index("model").round(4), out, "cspace", "Agreement of each model with FCL on the configuration-space grid")
    enc = cs[cs.variant == "encoded"].set_index("model").accuracy
    better = [m for m in enc.index if enc[m] > cs[(cs.variant == "raw") & (cs.model == m)].accuracy.iloc[0]]

    geo = pd.read_csv(ctx.input("geometry", "geometry"))
    shutil.copy(ctx.input("geometry", "models"), ctx.output("figure", "models"))
    totals = geo.groupby("geometry").agg(links=("link", "count"), **{"triangles drawn": ("triangles", "sum")})
    totals["FCL mesh triangles"] = [manifest["triangles"][g] for g in totals.index]
    totals["FCL primitives"] = [manifest["primitives"][g] for g in totals.index]
    totals["paper's robot: triangles"] = [paper_results.PRECISE_TRIANGLES if g == "precise" else paper_results.SIMPLIFIED_TRIANGLES for g in totals.index]
    md["geometry"] = report.write_table(totals, out, "geometry", "Triangles of the robot's two collision models")
    scaled = f"{syn.n_samples:,} points, {syn.repeats} repeats, {syn.epochs} epochs"

    def render(prefix: str) -> list[str]:
        lines = ["", "## 2D synthetic study (paper: Preliminary experiments in 2D space, Fig. circles)", "",
                 f"Points uniform in [0, 1]^2, collision inside any of {syn.n_circles} circles with centres uniform in the square and radii uniform in "
                 f"[{syn.radius[0]}, {syn.radius[1]}] (seed {syn.seed}; centres and radii in `results/synthetic/field.json`); {field['collision_fraction']:.1%} of the points collide. "
                 f"{scaled}; split {field['rows']['train']:,} / {field['rows']['test']:,} / {field['rows']['validation']:,} (train / test / validation). "
                 f"Network: {field['net']} ({' x '.join(map(str, syn.hidden))}, {syn.activation}), Adam {syn.learning_rate}, batches of {syn.batch_size}, no early stopping.", "",
                 report.synthetic_sentence(syn_runs, alpha), "", md["synthetic"], "", f"![2D study: truth and predictions]({prefix}synthetic.png)"]
        lines += ["", "## Training-set size (paper: Dataset and training, Fig. acc_vs_datano)", "",
                  f"{ss_fit['reference_model'].removesuffix(' (paper)')}'s architecture from the paper's Table 1 in PyTorch ({ss_fit['net']}), trained on the first n rows of a fresh FCL-labelled, balanced pool "
                  f"({ss_fit['pool']['rows']:,} rows from {ss_fit['pool']['draws']:,} draws), {ctx.params.samplesize.trials} trials per size and L, scored on the main test split. "
                  f"Each training stops by the train stage's rule ({_engine_rule(ctx.resolved['train'])}); the median run took {ss_summary.updates.median():,.0f} updates. "
                  f"The sizes stop at {ss_summary.n_train.max():,} rows: what this machine affords in this profile; the `paper` profile runs the paper's 100k to 5M.", ""]
        lines += [f"- {t}" for t in report.sample_size_sentences(ss_summary, ss_fit)]
        lines += [f"- **One answer.** {report.consistency_sentence(cmp, ss_summary, ss_fit, train_rows)}"]
        lines += ["", md["samplesize"], "", f"![accuracy against training rows]({prefix}samplesize.png)"]
        lines += ["", "## Loss curves (paper: Training performance, Fig. loss_curves)", "", "Mean training cross-entropy per epoch over the repeats, the band one standard deviation.", ""]
        lines += [f"- {title}: {report.loss_sentence(c)}." for title, c in loss_panels]
        if robot_panel is None:
            lines += ["- The robot panel needs PT-MLP with fixed frequencies in `train.nets`; this profile has none."]
        lines += ["", f"![loss curves]({prefix}loss.png)"]
        lines += ["", "## Configuration-space maps (paper: Qualitative results, Fig. configuration_space)", "",
                  f"A {ctx.params.cspace.resolution} x {ctx.params.cspace.resolution} grid over {joints[0]} x {joints[1]} across their sampling ranges, every other joint at the default configuration; "
                  f"FCL on the precise model gives the truth ({truth_rate:.1%} of the grid collides). Each model is refitted with repeat 0's seed raw (top row) and encoded at its L chosen on validation (bottom row). "
                  f"Encoding raises the agreement with FCL for {len(better)} of {len(enc)} models" + (f" ({', '.join(better)})." if better else "."), "",
                  md["cspace"], "", f"![configuration-space maps]({prefix}cspace.png)"]
        lines += ["", "## The robot's two collision models (paper Fig. fcl_models)", "",
                  "Drawn from the meshes the checker loads, posed at the default configuration: the precise model labels the data; the simplified one is what FCL-simplified is timed on. "
                  "Primitives (boxes, cylinders) are drawn tessellated; FCL checks them as primitives.", "", md["geometry"], "", f"![precise and simplified models]({prefix}models.png)"]
        return lines

    return render


def run(ctx: Context) -> dict:
    out, ins, resolved = ctx.out, ctx.inputs, ctx.resolved
    alpha = ctx.params.report.alpha
    manifest = json.loads(ctx.input("generate", "manifest").read_text())
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    runs = pd.read_csv(ctx.input("train", "runs"))
    curves = json.loads(ctx.input("train", "curves").read_text())
    timing = pd.read_csv(ctx.input("timing", "timing"))
    verified = pd.read_csv(ctx.input("timing", "verified")).set_index("workload")
    exports = pd.read_csv(ctx.input("export", "exports"))
    stages = {s: json.loads((ins[s] / STAGE_FILE).read_text()) for s in DEPS}
    seconds = {s: st["seconds"] for s, st in stages.items()}

    summary = report.summarise(runs)
    summary.to_csv(ctx.output("table_csv", "summary"), index=False)
    cmp = report.compare(runs, alpha)
    is_mlp, is_net, is_other = (report.in_table(cmp, t) for t in ("mlp", "nets", "other"))
    mlp_models, net_models, other_models = (cmp[t].model.tolist() for t in (is_mlp, is_net, is_other))
    fixed_nets = is_net & (cmp.frequencies == "fixed") & cmp.search_L.isna()  # the paper's Table 3 networks
    sim = manifest["simplified_vs_precise"]["dataset"]
    walltime_hit = [f"{i['family']} at L = {i['L']}" for i in incumbents if i["ended_by"] == "walltime"]

    md = {}
    md["architectures"] = report.write_table(report.architecture_table(incumbents), out, "architectures", "MLP found per search L (ours), beside the paper's Table 1")
    md["comparison-mlp"] = report.write_table(report.comparison_table(cmp[is_mlp], paper_results.COMPARISON_MLP), out, "comparison-mlp", "Mean test accuracy without and with positional encoding, MLPs")
    md["comparison-nets"] = report.write_table(report.comparison_table(cmp[fixed_nets], paper_results.COMPARISON_NETS), out, "comparison-nets", "Mean test accuracy without and with positional encoding, NeRF-like networks")
    frequencies = report.frequency_table(cmp, runs, alpha)
    md["frequencies"] = report.write_table(frequencies, out, "frequencies", "Fixed against learned encoding frequencies")
    md["comparison-other"] = report.write_table(report.comparison_table(cmp[is_other], paper_results.COMPARISON_OTHER), out, "comparison-other", "Mean test accuracy without and with positional encoding, classical classifiers")
    md["safety"] = report.write_table(report.safety_table(cmp, sim), out, "safety", "Best models chosen on validation, with their test false-negative rates")
    md["search"] = report.write_table(report.search_table(incumbents), out, "search", "Hyperparameter searches")
    md["timing"] = report.write_table(report.timing_table(timing), out, "timing", "Time per configuration: exported models (ONNX Runtime) and FCL, one thread")
    exported = exports[exports.skipped.isna()].drop(columns="skipped").set_index("model")
    md["export"] = report.write_table(exported.round(4), out, "export", "Exported models: safe threshold chosen on validation, its test error rates")
    pool_file = ctx.input("export", "pool")
    pool = pd.read_csv(pool_file).astype({"training rows": int}) if pool_file.exists() else None
    if pool is not None:
        cols = ["model", "L", "training rows", "test accuracy (0.5)", "safe threshold", "FNR (safe, test)", "FPR (safe, test)"]
        shown = pool[cols].assign(**{"training rows": pool["training rows"].map("{:,}".format)})  # tabulate prints 1e+06 for a float column
        md["pool"] = report.write_table(shown.set_index("model").round(4), out, "pool", "Checkers at the paper's scale against the same models at the tables' row count")
    md["verified"] = report.write_table(verified.round(4), out, "verified", "Verified mode (FCL confirms every free answer) against FCL alone")
    report.plot_timing(timing, ctx.output("figure", "timing"))
    if mlp_models:
        report.plot_accuracy(summary, cmp, mlp_models, ctx.output("figure", "accuracy-mlp"), "MLP architectures: mean test accuracy vs L")
    if net_models:
        report.plot_accuracy(summary, cmp, net_models, ctx.output("figure", "accuracy-nets"), "PyTorch networks: mean test accuracy vs L, fixed and learned frequencies")
    if not frequencies.empty:
        report.plot_frequencies(cmp, runs, curves, manifest["joints"], ctx.output("figure", "frequencies"))
    if other_models:
        report.plot_accuracy(summary, cmp, other_models, ctx.output("figure", "accuracy-other"), "Classical classifiers: mean test accuracy vs L")
    report.plot_safety(cmp, sim, ctx.output("figure", "safety"))

    convergence = report.convergence_table(runs)
    md["convergence"] = report.write_table(convergence.round(3), out, "convergence", "Updates the PyTorch engine ran per family, and the share that hit the cap")
    train_rows = int(runs[report.in_table(runs, "mlp")].n_train_rows.median()) if report.in_table(runs, "mlp").any() else int(runs.n_train_rows.max())
    studies = _studies(ctx, md, manifest, cmp, train_rows)
    planning_section = planning_report.section({n: ctx.input("planning", n) for n in ("plans", "planning", "repair", "trajopt")}, out, ctx.params.planning, stages["planning"]["summary"]["models"])

    counts = manifest["counts"]
    s = resolved["search"]
    trials = f"{s['n_trials']} trials" + (f" ({', '.join(f'{f} {n}' for f, n in s['family_trials'].items())})" if s["family_trials"] else "")
    header = {
        "robot": f"{manifest['robot']} ({len(manifest['joints'])} configuration joints; precise model: visual geometry, {manifest['triangles']['precise']:,} triangles, "
                 f"{manifest['primitives']['precise']} primitives; simplified model: {manifest['simplified_model']}, {manifest['triangles']['simplified']:,} triangles, {manifest['primitives']['simplified']} primitives)",
        "sampling ranges [rad]": ", ".join(f"{j} [{lo:.3f}, {hi:.3f}]" for j, (lo, hi) in manifest["sampling_ranges"].items()),
        "profile": resolved["profile"],
        "dataset": ", ".join(f"{s} {c['collision'] + c['free']:,}" for s, c in counts.items()) + f" (balanced 1:1; raw collision rate {manifest['raw_collision_rate']['precise']:.3f})",
        "L grid (train)": resolved["encode"]["L"],
        "search": f"backend {s['backend']}, {trials} per (family, L), wall-clock safety net {s['walltime_s']} s, on {s['max_samples']:,} training rows; " + ", ".join(f"{f} at L {g}" for f, g in s["families"].items()),
        "repeats": resolved["train"]["repeats"],
        "MLP training": _mlp_protocol(resolved, runs),
        "network training": _net_protocol(resolved, stages["train"]["packages"].get("torch", "not installed")),
        "package versions": ", ".join(f"{k} {v}" for k, v in manifest["versions"].items()),
        "compute time per stage [s]": ", ".join(f"{s} {t:.0f}" for s, t in seconds.items()),
    }

    def render(prefix: str) -> str:
        lines = ["# Positional encoding for learned self-collision checking: results", ""]
        lines += [f"Generated by `python -m pipeline run` from this pipeline's own runs. Rows marked *(paper)* are transcribed from {paper_results.CITATION}.", ""]
        lines += [f"- **{k}**: {v}" for k, v in header.items()]
        scaled = _scaled(resolved)
        if scaled:
            lines += ["", "Scaled from the paper's protocol: " + "; ".join(scaled) + "."]
        lines += ["", "**How L is chosen.** Each model's encoded L is the one of best mean *validation* accuracy; the tables give the *test* accuracy there, "
                  "and the Welch test compares that L's test repeats with L = 0's. The paper picked the L of best mean test accuracy; that column stays "
                  "beside ours so our rows compare with the paper's, but a choice made on the test split overstates what a user would get."]
        if walltime_hit:
            lines += ["", f"**Not deterministic**: the wall-clock safety net ended the searches {', '.join(walltime_hit)} before their trial budget, so their incumbents depend on this machine's speed."]
        lines += ["", "## MLP architectures per search L (paper Table 1)", "", "Searched MLPs are named MLP*L* after the L they were searched at; *MLP*L* (paper)* is the paper's Table 1 architecture for that L (its N1..N3 and activation, the rest at auto-sklearn's defaults), trained the same way.", "", md["architectures"]]
        lines += ["", "## Training to convergence", "",
                  f"Every MLP and network trains in one PyTorch engine until its held-out loss stops improving ({_engine_rule(resolved['train'])}). "
                  "Training rows per family are in the table (the engine's held-out cut comes out of them); the classical families' are in the header's scaling list.", "", md["convergence"]]
        lines += ["", "## MLPs with and without positional encoding (paper Table 2)", "", report.significance_sentence(cmp[is_mlp], alpha), "", md["comparison-mlp"]]
        if mlp_models:
            lines += ["", f"![MLP accuracy vs L]({prefix}accuracy-mlp.png)"]
        lines += ["", "## NeRF-like networks with and without positional encoding (paper Table 3)", "",
                  "The paper's three networks (its Fig. architectures b-d) in PyTorch, not searched: NeRF (8 x 256, ReLU, the input concatenated to the 6th layer's input), "
                  "NeRF_MLP (9 x 256 + 128, linear 8th layer, sigmoid 10th) and NeRF_MLP+BN (batch norm before each ReLU). The encoding is the network's first layer.", "",
                  report.significance_sentence(cmp[fixed_nets], alpha), "", md["comparison-nets"]]
        if net_models:
            lines += ["", f"![Network accuracy vs L]({prefix}accuracy-nets.png)"]
        lines += ["", "## Learned encoding frequencies (beyond the paper: its future work)", "",
                  "The encoding's frequencies f[k, j] (band k, joint j) become parameters trained with the network, initialised at the paper's 2^k pi; the width stays dof (1 + 2L). "
                  "PT-MLP3 is the paper's MLP3 (3 x 51, ReLU) in PyTorch. At L = 0 there are no frequencies, so fixed and learned are the same network.", "",
                  report.frequency_sentence(frequencies, alpha), "", md["frequencies"]]
        if not frequencies.empty:
            lines += ["", f"![learned against initial frequencies]({prefix}frequencies.png)"]
        lines += ["", "## Classical classifiers with and without positional encoding (paper Table 4)", "", report.significance_sentence(cmp[is_other], alpha), "", md["comparison-other"]]
        if other_models:
            lines += ["", f"![Classical accuracy vs L]({prefix}accuracy-other.png)"]
        lines += ["", "## False negatives of the best models", "", "A false negative is a collision predicted free, the dangerous error for a planner. Models are ranked, and their L chosen over the whole grid (L = 0 included), on validation accuracy.", "", md["safety"], "", f"![accuracy vs false negatives]({prefix}safety.png)"]
        lines += ["", "## Inference time against FCL (paper Fig. times)", "",
                  "One process, one thread, the same test configurations for every checker, in one run: each exported ONNX model (encoding inside, raw radians in) "
                  "and FCL on both models of the robot (forward kinematics included). Each model is timed at its L chosen on validation (the paper averaged over its L grid).", ""]
        lines += [f"- {t}" for t in report.timing_sentences(timing)]
        lines += ["", md["timing"], "", f"![time per configuration]({prefix}timing.png)"]
        v = verified.iloc[0]
        lines += ["", "### Verified mode (beyond the paper)", "",
                  f"{v.model} (the exported model of best validation accuracy, threshold 0.5) answers; every configuration it calls free is checked by FCL on the precise model, "
                  "so no collision is reported free; only its false positives remain. One configuration per call, against FCL alone on the same configurations: "
                  + "; ".join(f"{w}: {r['speed-up']:.2f}x faster, {r['sent to FCL']:.0%} sent to FCL, {r['false negatives']} false negatives, {r['false positives']} false positives"
                              for w, r in verified.iterrows()) + f". The joint-space segments are straight edges between random configurations, checked every {ctx.params.timing.segment_step:g} rad, as a planner checks an edge.", "", md["verified"]]
        skipped = exports[exports.skipped.notna()]
        lines += ["", "## Exported checkers", "",
                  f"Each model is exported to ONNX at its L chosen on validation (`python -m pipeline check --model results/export/<model>.onnx q1 ... q{len(manifest['joints'])}`). "
                  f"Its safe threshold is the largest whose validation false-negative rate is at most {ctx.params.export.target_fnr:g}; the table gives what it costs on the test split, "
                  f"with a one-sided {int(100 * ctx.params.export.confidence)}% upper bound on the test false-negative rate."
                  + (f" Not exported: {', '.join(f'{r.model} ({r.skipped})' for r in skipped.itertuples())}." if len(skipped) else ""), "", md["export"]]
        if pool is not None:
            best = pool.loc[pool["test accuracy (0.5)"].idxmax()]
            lines += ["", "### Checkers at the paper's scale", "",
                      f"XGBoost's incumbent and the MLP with the fewest weights, retrained at the same L and seed on a fresh pool of {int(pool['training rows'].max()):,} FCL-labelled rows "
                      f"({int(pool.draws.max()):,} draws; `results/export/<model>-pool.onnx`), scored on the same test split. The best reaches test accuracy {best['test accuracy (0.5)']:.4f} "
                      f"({best.model}, {int(best['training rows']):,} rows) and, at its safe threshold, a test FN rate of {best['FNR (safe, test)']:.4f} for an FP rate of {best['FPR (safe, test)']:.4f} "
                      f"(target: accuracy >= 0.97 and FP <= 0.15 at FN <= 0.005).", "", md["pool"]]
        lines += planning_section(prefix)
        lines += studies(prefix)
        lines += ["", "## Searches", "", "The search holdout is the search's own 33% cut of its training rows (auto-sklearn's holdout), not the dataset's validation split.", "", md["search"], ""]
        return "\n".join(lines)

    ctx.output("report").write_text(render(""))
    top = ins["generate"].parent / ctx.output("report").name  # <results>/report.md, links into report/
    atomic.write_text(top, render("report/"))
    best = cmp.sort_values("val_operating").iloc[-1]
    return {"models": len(cmp), "best (validation)": best.model, "best L": int(best.operating_L)}
