"""The surrogate's commands of the ``fiberdesign`` CLI: sample, train, envelope, check, sensitivity, table.

Registered by :func:`fiberdesign.cli.build_parser`; heavy imports happen inside each command.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from fiberdesign.errors import InputError
from fiberdesign.provenance import cli_command

from .variables import UNIT_SYSTEMS, VARIABLES, Display, bare_design_values

log = logging.getLogger(__name__)


def cmd_sample(args) -> int:
    from fiberdesign.outputs import check_campaign_folder

    from .campaign import run_campaign
    from .plan import SamplingPlan

    if not 1 <= args.workers <= 256:
        raise InputError("--workers", "a whole number in [1, 256]", args.workers)
    if args.adaptive is not None and not 1 <= args.adaptive <= 100_000:
        raise InputError("--adaptive", "a whole number of new scenes in [1, 100000]", args.adaptive)
    if not 1 <= args.replicates <= 1000:
        raise InputError("--replicates", "a whole number in [1, 1000]", args.replicates)
    plan = SamplingPlan.from_toml(args.plan)  # bad input fails here, before any run starts
    check_campaign_folder(args.out)
    if args.dry_run:
        return _dry_run(plan, args)
    if args.adaptive is not None and args.model_out is not None:  # --model alone is retrained in place
        from fiberdesign.outputs import check_file

        from .training import trained_files

        for path in trained_files(args.model_out):
            check_file(path, overwrite=args.overwrite, where="--model-out")
    command = cli_command(args.argv)
    if args.adaptive is not None:
        from .adaptive import sample_adaptive

        summary = sample_adaptive(plan, args.out, args.adaptive, args.model, workers=args.workers,
                                  scheduler=args.scheduler, command=command, model_out=args.model_out,
                                  replicates=args.replicates)
    else:
        folders = run_campaign(plan, args.out, workers=args.workers, scheduler=args.scheduler,
                               retry_failed=args.retry_failed, command=command)
        summary = _campaign_summary(folders)
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        counts = ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items())
        print(f"{summary['runs']} runs in {args.out}: {counts}")
        for reason in summary["failures"][:5]:
            print(f"  failed: {reason}")
    return 0


def _dry_run(plan, args) -> int:
    """What ``sample PLAN`` would run and cost, without running anything."""
    from fiberdesign.batch import scene_key
    from fiberdesign.cost import campaign_cost

    if args.adaptive is not None:
        raise InputError("--dry-run", "a plain campaign (an --adaptive batch's points depend on the model's answers)",
                         "--adaptive")
    scenes = [scene for _, _, scene in plan.scenes()]
    runs = Path(args.out) / "runs"
    todo = [s for s in scenes if not ((runs / scene_key(s) / "result.json").exists()
                                      or (runs / scene_key(s) / "failed.json").exists())]
    cost = campaign_cost(todo)
    summary = {"scenes": len(scenes), "to_run": len(todo), "done": len(scenes) - len(todo), **cost,
               "workers": args.workers, "wall_hours_passing": cost["core_hours_passing"] / args.workers,
               "wall_hours_held": cost["core_hours_held"] / args.workers}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{len(scenes)} scenes, {len(todo)} to run ({summary['done']} done in {args.out}); estimated "
              f"{cost['core_hours_passing']:.2g}-{cost['core_hours_held']:.2g} core-hours, "
              f"{summary['wall_hours_passing']:.2g}-{summary['wall_hours_held']:.2g} h on {args.workers} workers "
              "(from each scene's time step and fibers pumped: every run to its end without a plug, or with a "
              "plug held from the start; runs that plug stop earlier; fiberdesign.cost)")
    return 0


def cmd_train(args) -> int:
    from fiberdesign.outputs import check_file

    from .dataset import gather
    from .model import Surrogate  # noqa: F401  (fails early if skops is missing)
    from .training import save_trained, trained_files, train

    if not 1 <= args.repeats <= 100:
        raise InputError("--repeats", "a whole number in [1, 100]", args.repeats)
    if not 0 <= args.bootstrap <= 2000:
        raise InputError("--bootstrap", "a whole number of refits in [0, 2000] (0: no interval)", args.bootstrap)
    out = Path(args.out)
    for path in trained_files(out):  # every file train writes, before any work
        check_file(path, overwrite=args.overwrite, where="--out")
    gathered = gather(args.runs, accept_numerics=args.accept_numerics,
                      leave_out_other_rules=args.leave_out_other_rules)
    for line in gathered.left_out + gathered.accepted_numerics:
        log.info("%s", line)
    table, base = gathered.table, gathered.base
    command = cli_command(args.argv)
    log.info("%d runs: %s; comparing candidates (%d x 5-fold cross-validation)...", len(table),
             table.outcome.value_counts().to_dict(), args.repeats)
    model, comparison, curve = train(table, base, repeats=args.repeats, command=command,
                                     bootstrap_draws=args.bootstrap)
    model.card["left_out"] = gathered.left_out  # what the model has not seen, and why
    model.card["label_rule"] = gathered.label_rule  # what its "bridged" (a permanent plug) means
    path, table_error = save_trained(model, table, comparison, curve, out)
    stem = path.with_suffix("")
    if args.json:
        print(json.dumps(model.card, indent=2))
    else:
        print(comparison.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        cv = model.card["cv"]
        print(f"\nchosen: {model.card['candidate']}: balanced accuracy {cv['balanced_accuracy']:.3f}, "
              f"Brier {cv['brier']:.3f} (baseline {model.card['baseline']['rule']}: "
              f"{model.card['baseline']['balanced_accuracy']:.3f}, {model.card['baseline']['brier']:.3f})")
        spread = model.card.get("seed_spread")
        if spread:
            low, high = spread["excess_brier_ci"]
            print(f"seed spread at {spread['points']} replicated points ({spread['runs']} runs): Brier floor "
                  f"{spread['noise_brier']:.3f} (seeds alone), model {spread['model_brier']:.3f} (excess "
                  f"{spread['excess_brier']:+.3f}, 95 % {low:+.3f}..{high:+.3f}); seed counts against the model's "
                  f"P: chi² p = {spread['calibration_p_value']:.2g}; balanced accuracy of the other seeds' "
                  f"majority {spread['seed_balanced_accuracy']:.3f}, model {spread['model_balanced_accuracy']:.3f}; "
                  f"model P inside the 95 % interval at {spread['points_with_model_p_in_interval']}/"
                  f"{spread['points']}: {'as good as' if spread['within_floor'] else 'short of'} the seeds' true p")
            if "within_noise" in spread:
                print(f"parametric bootstrap ({spread['bootstrap_draws']} draws, outcomes drawn from the model): "
                      f"excess p = {spread['bootstrap_excess_p_value']:.2g}, chi² p = "
                      f"{spread['bootstrap_chi2_p_value']:.2g}: the model's error is "
                      f"{'within' if spread['within_noise'] else 'NOT within'} what the seed noise makes")
        print(f"fast table for check/envelope: {table_error['nodes_per_axis']} nodes per axis, largest |dP| from "
              f"the model {table_error['max_abs']:.3g} over {table_error['probes']} points")
        print(f"wrote {path}, {stem}.table.npz, .card.json, .dataset.csv, .comparison.csv, .learning_curve.csv/.png")
    return 0


def cmd_envelope(args) -> int:
    from fiberdesign.version import __version__
    from fiberdesign.outputs import begin_folder, check_folder, commit_folder

    from .envelope import MAX_GRID, envelope, parse_fixed, write_envelope
    from .model import resolve_fast
    from .stage import even_stage, slip_checked

    fixed, written = parse_fixed(args.fix, _rate_density(args, None))
    stage = even_stage(args.entrances, args.at_least)
    if not 2 <= args.n <= MAX_GRID:
        raise InputError("--n", f"a whole number in [2, {MAX_GRID}]", args.n)
    final = Path(args.out)
    check_folder(final, "envelope", overwrite=args.overwrite, where="--out")
    volume = _pumped_volume(args.pumped_volume)
    each = stage.entrance_values(fixed) if stage is not None else dict(fixed)  # what one entrance sees
    model = resolve_fast(args.model, each, exact=args.exact, labels={k: f"--fix {k}" for k in fixed},
                         written=slip_checked(written, stage))
    env = envelope(model, args.x, args.y, fixed, n=args.n, volume=volume,
                   display=Display(args.units, model.base.fluid.density), stage=stage)
    work = begin_folder(final, "envelope", overwrite=args.overwrite, where="--out", version=__version__)
    _, table = write_envelope(env, work, runs=model.run_columns)
    commit_folder(work, final)
    out = final
    summary = {"x": env.x, "y": env.y, "fixed": {k: v for k, v in fixed.items()}, "grid": args.n,
               "boundary_points": len(table), "files": [str(out / "envelope.png"), str(out / "boundary.csv")]
               + ([str(out / "seed_spread.csv")] if env.seed_spread else []),
               "model": model.card.get("candidate"), "model_runs": model.card.get("runs"),
               "unanswered_points": env.unanswered,
               "pumped_volume_m3": env.volume if env.volume is not None else model.pumped_volume,
               "band": "bootstrap 95 %" if env.low is not None else None, "seed_spread": env.seed_spread,
               "probability_of": env.quantity, "entrances": env.entrances, "at_least": env.at_least,
               "units": env.display.system}
    if args.json:
        summary["boundary"] = table
        print(json.dumps(summary, indent=2))
    else:
        print(f"bridging envelope over {env.x} x {env.y} ({args.n} x {args.n}; model {summary['model']}, "
              f"{summary['model_runs']} runs): {len(table)} points on the p = 0.5 boundary, for "
              f"{_volume_text(summary['pumped_volume_m3'], model)}")
        if env.entrances:
            each = ("each entrance the training runs' volume" if env.volume is None else
                    f"{env.volume / env.entrances:.4g} m³ per entrance")
            print(f"  a stage split evenly over {env.entrances} entrances (the rate is the stage's, {each}): "
                  f"{env.quantity}")
        if env.low is not None:
            print("  dashed: where the boundary lies at the model's 2.5 % and 97.5 % (bootstrap refits)")
        if env.seed_spread:
            print(f"  {len(env.seed_spread)} replicated training points lie in this plane: their share of seeds "
                  "bridged (circles), with its 95 % interval beside the model's P and band in seed_spread.csv")
        if env.unanswered:
            print(f"  {env.unanswered} of {args.n * args.n} points lie beyond the laminar flow model (throat Reynolds "
                  "number): left without a probability (grey)")
        print(f"wrote {', '.join(summary['files'])}")
    return 0


UNITS_HELP = ("units of the output: lab (g/L, MPa, kg/s, cP, in; default) or field (ppt = lb/1000 gal, psi, bpm "
              "of the model's fluid, cP, in); input takes any unit either way")
PUMPED_HELP = ("fluid volume pumped with the fibers, with a unit (e.g. 10m**3, 2000L; default: the training runs' "
               "volume, about 1 L): P for a 10 m³ stage is not P for 1 L")


def _pumped_volume(text) -> float | None:
    """--pumped-volume in m³ (None when not given)."""
    if text is None:
        return None
    from fiberdesign.units import to_si

    volume = to_si(text, "volume", "--pumped-volume")
    if not 0 < volume <= 1e4:
        raise InputError("--pumped-volume", "a volume > 0 and <= 10000 m**3", text)
    return volume


def _volume_text(volume: float, model) -> str:
    training = model.pumped_volume
    if abs(volume - training) <= 1e-9 * training:
        return f"{volume * 1e3:.3g} L pumped (the training runs' volume; --pumped-volume for a stage)"
    return f"{volume:.4g} m³ pumped ({volume / training:.3g} x the training runs' {training * 1e3:.3g} L)"


def _check_values(args, labels: dict):
    """The design values of ``check`` (SI by variable name: the scene's, each option replacing one), the
    scene (or None), the values as written (options, and the scene file's bare numbers) for the bare-number
    rule, and the labels of those written in the scene file (``fluid.viscosity in scene.toml``)."""
    values, scene, written, written_labels = {}, None, {}, {}
    if args.scene:
        from fiberdesign.scene import Scene, read_toml

        data = read_toml(args.scene, "scene file")  # read once: the scene, and the numbers written bare in it
        scene = Scene.from_dict(data)
        values = {name: var.of(scene) for name, var in VARIABLES.items()}
        written = bare_design_values(data)
        written_labels = {name: f"{VARIABLES[name].part}.{VARIABLES[name].field} in {args.scene}" for name in written}
    for name, var in VARIABLES.items():
        given = getattr(args, name)
        if given is not None:
            value = var.to_si(given, labels[name], _rate_density(args, scene))
            if args.scene and value != values[name]:  # documented, and said: never a silent substitution
                log.info("%s %s replaces the scene's %s", labels[name], var.format(value), var.format(values[name]))
            values[name] = value
            written[name] = given
            written_labels.pop(name, None)  # the option's own label names it
    if not values:
        raise InputError("check", "a scene TOML or at least one of --loading, --rate, --viscosity, ...", "nothing")
    return values, scene, written, written_labels


def _rate_density(args, scene):
    """The fluid density a volume rate ("10 bpm") is converted with: the scene's fluid, else the model's base
    scene's (a function: the model's is read only when a volume rate needs it)."""
    from .model import base_density

    return (lambda: scene.fluid.density) if scene else (lambda: base_density(args.model))


def _stage_model(args, values: dict, stage, labels: dict, written: dict):
    """The model for a stage: the fast table only when it answers its highest and its lowest entrance rate."""
    from .model import resolve_fast
    from .table import ProbabilityTable

    for share in sorted({stage.shares.max(), stage.shares.min()}, reverse=True):
        model = resolve_fast(args.model, {**values, "rate": float(stage.rate * share)}, exact=args.exact,
                             labels={**labels, "rate": "--stage-rate"}, written=written)
        if not isinstance(model, ProbabilityTable):
            break
    return model


def cmd_check(args) -> int:
    from .envelope import check_design
    from .model import resolve_fast
    from .stage import slip_checked

    labels = {name: f"--{name.replace('_', '-')}" for name in VARIABLES}
    values, scene, written, written_labels = _check_values(args, labels)
    volume = _pumped_volume(args.pumped_volume)
    stage = _stage(args, scene, volume)
    if stage is None:
        model = resolve_fast(args.model, values, exact=args.exact, labels={**labels, **written_labels},
                             written=written)
    else:
        values = {k: v for k, v in values.items() if k != "rate"}
        model = _stage_model(args, values, stage, {**labels, **written_labels}, slip_checked(written, stage))
    other_physics = []
    if args.scene:
        from .dataset import physics_differences

        other_physics = physics_differences(scene, model.base)
        if other_physics and not args.other_scene:
            raise InputError(f"scene file {args.scene}", "a scene whose physics is the model's base scene apart "
                             "from the design variables (--other-scene answers anyway, with a warning)",
                             f"{len(other_physics)} other fields", hint="differs in " + "; ".join(other_physics))
    display = Display(args.units, model.base.fluid.density)
    if stage is not None:
        return _print_stage(model, values, stage, labels, args, other_physics, display)
    result = check_design(model, values, runs=model.run_columns, labels=labels, volume=volume, display=display)
    result.warnings[:0] = [f"the scene differs from the model's base scene in {d}: the model never simulated that "
                           "(--other-scene)" for d in other_physics]
    source = _answered_by(model)
    if args.json:
        print(json.dumps({**result.as_dict(), "answered_by": source}, indent=2))
        return 0
    shown = ", ".join(f"{k} {display.format(VARIABLES[k], v)}" for k, v in result.values.items() if k in model.ranges)
    print(f"at {shown}:")
    interval = (f" (95 % interval {result.interval[0]:.2f}-{result.interval[1]:.2f}, the model's own uncertainty)"
                if result.interval is not None else "")
    print(f"  P(bridge) = {result.probability:.2f}{interval}: {result.verdict}")
    print(f"  bridge: {result.bridge_means}")
    print(f"  for {_volume_text(result.pumped_volume_m3, model)}")
    least = result.least_loading_p90
    loading = VARIABLES["loading"]
    print("  least loading for P >= 0.9 here: " + (f"{display.value(loading, least):.3g} {display.unit(loading)}"
                                                   if least is not None else "not reached within the training range"))
    for run in result.nearest_runs:
        shown_values = ", ".join(f"{k} {run[k]}" for k in model.ranges if k in run)
        print(f"  nearest run {run['run']}: {run['outcome']} at {shown_values} (distance {run['distance']:.2f})")
    print(f"  ({source})")
    for warning in result.warnings:  # on stderr, as every warning (in the JSON: its "warnings")
        log.warning("%s", warning)
    return 0


def _stage(args, scene, volume):
    """The stage the options describe (``--stage-rate``, ``--entrances``, ``--split``), or None."""
    if args.stage_rate is None:
        for name in ("entrances", "split", "at_least"):
            if getattr(args, name) is not None:
                raise InputError(f"--{name.replace('_', '-')}", "given with --stage-rate (a stage's total rate)",
                                 getattr(args, name))
        return None
    from .stage import Stage

    if args.rate is not None:
        raise InputError("--rate", "left out with --stage-rate (the stage sets each entrance's rate)", args.rate)
    if args.entrances is None:
        raise InputError("--entrances", "the number of open entrances that share --stage-rate", None)
    rate = VARIABLES["rate"].to_si(args.stage_rate, "--stage-rate", _rate_density(args, scene))
    split = ()
    if args.split is not None:
        try:
            split = tuple(float(w) for w in args.split.split(","))
        except ValueError:
            raise InputError("--split", "comma-separated numbers, one per entrance", args.split) from None
    return Stage(rate, args.entrances, split, volume)


def _print_stage(model, values: dict, stage, labels: dict, args, other_physics, display) -> int:
    """``check`` for a stage: each entrance's rate and P, and P(at least k bridge), in ``display``'s units."""
    import numpy as np

    from .stage import check_stage

    result = check_stage(model, values, stage, runs=model.run_columns, labels=labels, display=display)
    warnings = [f"the scene differs from the model's base scene in {d}: the model never simulated that "
                "(--other-scene)" for d in other_physics]
    warnings += list(dict.fromkeys(w for check in result.checks for w in check.warnings))
    n = stage.entrances
    ks = sorted({k for k in (args.at_least or (1, max(1, n // 4), max(1, n // 2), max(1, 3 * n // 4), n))})
    for k in ks:
        if not 1 <= k <= n:
            raise InputError("--at-least", f"whole numbers in [1, {n}] (the entrances)", k)
    if args.json:
        print(json.dumps({**result.as_dict(), "bridge_means": result.checks[0].bridge_means, "warnings": warnings,
                          "answered_by": _answered_by(model)}, indent=2))
        return 0
    first = result.checks[0]
    shown = ", ".join(f"{k} {display.format(VARIABLES[k], v)}" for k, v in first.values.items()
                      if k in model.ranges and k != "rate")
    split = "uniform split" if not stage.split else "split as given"
    print(f"a stage of {display.format(VARIABLES['rate'], stage.rate)} over {n} entrances ({split}), at {shown}:")
    print(f"  bridge: {first.bridge_means}")
    shares = stage.shares
    for share in dict.fromkeys(float(s) for s in shares):
        i = int(np.flatnonzero(shares == share)[0])
        count = int(np.sum(shares == share))
        low, high = result.intervals[i]
        volume = (f", {_volume_text(stage.volume * share, model)}" if stage.volume is not None else
                  f", {_volume_text(model.pumped_volume, model)}")
        print(f"  {count} entrance{'s' if count > 1 else ''} at {display.format(VARIABLES['rate'], result.rates[i])} each"
              f"{volume}: P(bridge) = {result.probabilities[i]:.3f} (95 % interval {low:.3f}-{high:.3f})")
    print(f"  P(at least k of {n} entrances bridge), with the 95 % interval over the model's refits:")
    for k in ks:
        low, high = result.at_least_intervals[k - 1]
        print(f"    k = {k:>4}: {result.at_least[k - 1]:.3f} ({low:.3f}-{high:.3f})")
    print(f"  ({_answered_by(model)})")
    for warning in warnings:
        log.warning("%s", warning)
    return 0


def cmd_sensitivity(args) -> int:
    from fiberdesign.outputs import check_file, write_atomic

    from .model import resolve_fast
    from .sensitivity import plot_sensitivity, sobol_sensitivity

    out = Path(args.out)
    csv, png = out.with_suffix(".csv"), out.with_suffix(".png")
    for path in (csv, png):
        check_file(path, overwrite=args.overwrite, where="--out")
    model = resolve_fast(args.model, exact=args.exact)
    result = sobol_sensitivity(model, n=args.n, seed=args.seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(csv, result.table.to_csv(index=False))
    plot_sensitivity(result, png)
    if args.json:
        print(json.dumps({**result.as_dict(), "files": [str(csv), str(png)], "answered_by": _answered_by(model)},
                         indent=2))
        return 0
    print(f"Sobol indices of P(bridge) over the training box ({result.evaluations} evaluations, Var(P) = "
          f"{result.variance:.3f}; 95 % bootstrap intervals):")
    print(f"  {'variable':<10} {'S1':>14} {'ST':>14} {'effect of +5 %':>15}  Table 3")
    for r in result.table.itertuples():
        agrees = "agrees" if r.sign_agrees else "DISAGREES"
        sign = {1: "+", -1: "-", 0: "0"}[int(r.table3_sign)]
        print(f"  {r.variable:<10} {r.S1:6.3f} ± {r.S1_conf:5.3f} {r.ST:6.3f} ± {r.ST_conf:5.3f} "
              f"{r.mean_effect_per_5_percent:+15.4f}  {sign} ({agrees})")
    print(f"  ({_answered_by(model)})")
    print(f"wrote {csv} and {png}")
    return 0


def cmd_table(args) -> int:
    from fiberdesign.version import __version__
    from fiberdesign.outputs import check_file

    from .model import write_table
    from .table import table_path

    check_file(table_path(args.model), overwrite=args.overwrite, where="MODEL")
    table = write_table(args.model, made_by={"command": cli_command(args.argv),
                                            "fiberdesign_version": __version__})
    error = table.error
    within = "within" if error["within_tolerance"] else "NOT within"
    print(f"wrote {table_path(args.model)}: {error['nodes_per_axis']} nodes per axis, largest |dP| from the model "
          f"{error['max_abs']:.3g} over {error['probes']} points (with float32 round-off at most {error['bound']:.3g})" + (f", its 95 % band {error['band_max_abs']:.3g}"
                                                                     if "band_max_abs" in error else "")
          + f" ({within} {error['tolerance']}" + (f" and {error['band_tolerance']})" if "band_tolerance" in error
                                                   else ")"))
    return 0


def _answered_by(model) -> str:
    card = model.card
    what = f"model {card.get('candidate')} on {card.get('runs')} runs, CV balanced accuracy " \
           f"{card.get('cv', {}).get('balanced_accuracy', float('nan')):.2f}"
    if hasattr(model, "error"):
        band = (f", its 95 % band within {model.error['band_max_abs']:.3f}" if "band_max_abs" in model.error else "")
        within = model.error.get("bound", model.error["max_abs"])
        return (f"{what}; fast table, within {within:.3g} of the model{band} (--exact: the model itself)")
    return what


def _campaign_summary(folders) -> dict:
    from collections import Counter

    outcomes, failures = Counter(), []
    for folder in folders:
        if (folder / "result.json").exists():
            outcomes[json.loads((folder / "result.json").read_text())["outcome"]] += 1
        elif (folder / "failed.json").exists():
            outcomes["failed"] += 1
            failures.append(f"{folder.name}: {json.loads((folder / 'failed.json').read_text()).get('reason', '')}")
        else:
            outcomes["not run"] += 1
    return {"runs": len(folders), "outcomes": dict(outcomes), "failures": failures}


def add_commands(sub) -> None:
    """Add the surrogate's subcommands to the ``fiberdesign`` parser."""
    _add_sample(sub)
    _add_sensitivity(sub)
    _add_table(sub)
    _add_train(sub)
    _add_envelope(sub)
    _add_check(sub)


def _add_sample(sub) -> None:
    """The ``sample`` command and its options."""
    p = sub.add_parser("sample", help="run a campaign from a sampling plan (resumable; local processes or Dask)")
    p.add_argument("plan", help="sampling plan TOML")
    p.add_argument("--out", required=True, help="campaign folder (runs go to OUT/runs/)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786): run on that cluster instead")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs recorded as failed")
    p.add_argument("--dry-run", action="store_true", help="print the runs to do and their estimated core-hours; "
                   "run nothing")
    p.add_argument("--adaptive", type=int, metavar="N",
                   help="propose N new scenes where --model is least certain, run them and retrain")
    p.add_argument("--model", help="model file for --adaptive")
    p.add_argument("--model-out", help="where --adaptive writes the retrained model (default: --model, retrained "
                   "in place)")
    p.add_argument("--overwrite", action="store_true", help="replace model files at --model-out")
    p.add_argument("--replicates", type=int, default=1,
                   help="seeds per proposed point with --adaptive (5 measures how far seeds disagree)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sample)


def _add_sensitivity(sub) -> None:
    """The ``sensitivity`` command and its options."""
    p = sub.add_parser("sensitivity", help="Sobol indices of P(bridge) over the training box (SALib): first and "
                                           "total order with 95 %% intervals, a table and a bar chart")
    p.add_argument("--model", help=MODEL_HELP)
    p.add_argument("--n", type=int, default=4096, help="Sobol base points, a power of 2 (default 4096)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample and of the bootstrap (default 0)")
    p.add_argument("--out", default="out/sensitivity", help="writes OUT.csv and OUT.png (default out/sensitivity)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT.csv and OUT.png")
    p.add_argument("--exact", action="store_true", help=EXACT_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sensitivity)


def _add_table(sub) -> None:
    """The ``table`` command and its options."""
    p = sub.add_parser("table", help="write a model's fast table (MODEL.table.npz, used by check and envelope) "
                                     "again from the model file")
    p.add_argument("model", help="model file (.skops)")
    p.add_argument("--overwrite", action="store_true", help="replace the table that is there")
    p.set_defaults(func=cmd_table)


def _add_train(sub) -> None:
    """The ``train`` command and its options."""
    p = sub.add_parser("train", help="train the bridging surrogate from run folders (compares candidates by CV)")
    p.add_argument("runs", nargs="+", help="campaign folders, folders of runs, or run folders; the first one's "
                   "scene is the model's base: runs of other physics are left out, each difference named")
    p.add_argument("--out", required=True, help="model file to write (.skops; card, dataset and plots beside it)")
    p.add_argument("--accept-numerics", action="store_true", help="train on runs whose numerics (time-step "
                   "safety, drag interval, ...) differ from the base's too (they are named; refused without this)")
    p.add_argument("--leave-out-other-rules", action="store_true", help="leave out (and name) runs labelled by "
                   "another outcome rule than new runs use (refused without this)")
    p.add_argument("--repeats", type=int, default=3, help="repeats of the 5-fold cross-validation (default 3)")
    p.add_argument("--bootstrap", type=int, default=200, help="refits on resampled design points, the interval "
                   "of every answer (default 200; 0: none)")
    p.add_argument("--overwrite", action="store_true", help="replace the model files there")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_train)


def _add_envelope(sub) -> None:
    """The ``envelope`` command and its options."""
    p = sub.add_parser("envelope", help="draw a bridging envelope (probability map, p = 0.5 boundary) from a model")
    p.add_argument("--x", default="loading", help="variable on the x axis (default loading)")
    p.add_argument("--y", default="rate", help="variable on the y axis (default rate)")
    p.add_argument("--fix", nargs="*", action="extend", default=[], metavar="NAME=VALUE",
                   help="other variables, with units (viscosity=60cP stiffness=3.7MPa); others: the base scene")
    p.add_argument("--n", type=int, default=100, help="grid points per axis (default 100)")
    p.add_argument("--model", help=MODEL_HELP)
    p.add_argument("--out", default="out/envelope", help="output folder (default out/envelope)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier envelope folder there")
    p.add_argument("--exact", action="store_true", help=EXACT_HELP)
    p.add_argument("--pumped-volume", metavar="VOLUME", help=PUMPED_HELP)
    p.add_argument("--units", choices=UNIT_SYSTEMS, default="lab", help=UNITS_HELP)
    p.add_argument("--entrances", type=int, metavar="N",
                   help="a stage split evenly over N entrances: the rate axis (or --fix rate) and --pumped-volume are "
                        "the stage's, and P is per entrance")
    p.add_argument("--at-least", type=int, metavar="K", help="with --entrances: P that at least K of them bridge")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_envelope)


def _add_check(sub) -> None:
    """The ``check`` command and its options."""
    p = sub.add_parser("check", help="will this design bridge? probability, verdict, least loading for P >= 0.9")
    p.add_argument("scene", nargs="?", help="scene TOML (its design variables; an option below replaces the "
                   "scene's value, with a note)")
    for name, var in VARIABLES.items():
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, metavar="VALUE",
                       help=f"{var.label} with a unit (e.g. {EXAMPLES.get(name, var.unit)})")
    p.add_argument("--model", help=MODEL_HELP)
    p.add_argument("--exact", action="store_true", help=EXACT_HELP)
    p.add_argument("--other-scene", action="store_true",
                   help="answer for a scene whose physics differs from the model's base scene in fields other than "
                        "the design variables (each named in a warning; default: refused)")
    p.add_argument("--pumped-volume", metavar="VOLUME", help=PUMPED_HELP + "; for a stage, the stage's volume")
    p.add_argument("--units", choices=UNIT_SYSTEMS, default="lab", help=UNITS_HELP)
    stage = p.add_argument_group("a stage over its entrances (each perforation or fracture entrance takes its "
                                 "share of the rate and volume)")
    stage.add_argument("--stage-rate", metavar="VALUE", help="the stage's total rate, mass or volume "
                       "(e.g. 40bpm, 25kg/s); replaces --rate")
    stage.add_argument("--entrances", type=int, metavar="N", help="open perforations or entrances sharing it")
    stage.add_argument("--split", metavar="W,W,...", help="relative share of each entrance (default: uniform)")
    stage.add_argument("--at-least", type=int, nargs="+", metavar="K",
                       help="print P(at least K entrances bridge) for these K (default: 1, n/4, n/2, 3n/4, n)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check)


MODEL_HELP = "model file (default: the shipped data/bridging_model.skops)"
EXACT_HELP = ("use the scikit-learn model itself, not its fast table (same answer within the table's measured "
              "error, printed by train; about 1.5 s more start-up)")
EXAMPLES = {"loading": "12g/L or 100ppt", "stiffness": "3.7MPa", "rate": "0.8kg/s or 12gpm", "viscosity": "60cP",
            "cohesion": "50J/m**2", "fiber_length": "15mm", "restriction_diameter": "0.25in"}

