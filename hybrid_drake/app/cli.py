"""The `hybrid-drake` command line (DESIGN.md, CLI contract).

Exit codes mean one thing each: 0 ok, 1 an `expect` check failed, 2 bad input (one line
naming the file, the key and what is allowed; no traceback), 3 an internal error (one line;
the traceback goes to error.log in the output folder, or to a temporary file).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import traceback
from pathlib import Path

from hybrid_drake.config.exit_codes import EXIT_BAD_INPUT, EXIT_EXPECT_FAILED, EXIT_INTERNAL
from hybrid_drake.config.typed_yaml import ConfigError


def _cmd_run(args: argparse.Namespace) -> int:
    from hybrid_drake.app.run import run_scenario

    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}")
    result = run_scenario(args.scenario, args.out, args.set, progress=not args.quiet, meshcat=meshcat)
    mt = result.metrics
    print(f"{mt['scenario']}: fell={mt['fell']} distance={_num(mt['distance_m'])} m "
          f"realtime={_num(mt['realtime_factor'])}x")
    print(f"outputs in {result.out_dir}/ (metrics.json, log.npz, plots.png, replay.html)")
    if result.failures:
        for line in result.failures:
            print(f"FAILED {line}", file=sys.stderr)
        return EXIT_EXPECT_FAILED
    return 0


def _num(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def _cmd_view(args: argparse.Namespace) -> int:
    from hybrid_drake.app.view import view_scenario

    return view_scenario(args.scenario, args.set, duration=args.duration, record=args.record)


def _cmd_diagram(args: argparse.Namespace) -> int:
    from hybrid_drake.app.run import prepare
    from hybrid_drake.diagrams.simulation import build_simulation

    p = prepare(args.scenario, args.set)
    sim = build_simulation(p.scenario, p.robot, p.config)
    out = Path(args.out or f"out/{p.scenario.name}/diagram.svg")
    out.parent.mkdir(parents=True, exist_ok=True)
    import pydot

    graphs = pydot.graph_from_dot_data(sim.diagram.GetGraphvizString(max_depth=2))
    try:
        out.write_bytes(graphs[0].create_svg())
    except FileNotFoundError:  # Graphviz's `dot` binary is not installed: keep the source
        out = out.with_suffix(".dot")
        out.write_text(sim.diagram.GetGraphvizString(max_depth=2))
        print("Graphviz `dot` not found (apt-get install graphviz); wrote the DOT source instead")
    print(f"diagram written to {out}")
    return 0


def _cmd_hardware(args: argparse.Namespace) -> int:
    if args.latency_check is not None:
        from hybrid_drake.hardware.timing.latency import run_latency_check

        return run_latency_check(args.config, args.latency_check, args.with_load)
    if args.with_load:
        print("error: --with-load: only with --latency-check S (the load of the machine's floor check)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        from hybrid_drake.app.hardware_run import run_hardware
    except ImportError as err:
        print(f"hardware support is not available: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return run_hardware(args.config, args.bus, args.duration, args.commands)


def _cmd_bench(args: argparse.Namespace) -> int:
    from hybrid_drake.app.bench import run_benchmarks  # BLAS is pinned by importing hybrid_drake

    return run_benchmarks(quick=args.quick, out=args.out, history=None if args.no_history else args.history)


def _cmd_plot_model(args: argparse.Namespace) -> int:
    from hybrid_drake.app.model_plot import plot_model

    folder = plot_model(args.scenario, args.out, args.set)
    print(f"time-varying model (Figure 6.6) in {folder}/ (model.png, model.json)")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from hybrid_drake.app.sweep import cli_sweep

    return cli_sweep(args.sweep, args.out, args.scheduler, args.workers, args.samples, args.retry_failed,
                     progress=not args.quiet)


def _cmd_compare(args: argparse.Namespace) -> int:
    from hybrid_drake.app.compare import cli_compare

    return cli_compare(args.scenarios, args.set, args.variant, args.out, progress=not args.quiet)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hybrid-drake", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write metrics, logs, plots, replay")
    run.add_argument("scenario", help="scenario YAML file (or the name of a bundled scenario)")
    run.add_argument("--out", help="output folder (default out/<scenario name>/)")
    run.add_argument("--meshcat", action="store_true", help="also show the run live in Meshcat")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario field, e.g. --set duration=3 --set plant.friction=0.6")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    view = sub.add_parser("view", help="a live session in Meshcat: the scenario's timeline, then browser "
                                       "controls until Ctrl-C or --duration")
    view.add_argument("scenario", help="scenario YAML file (or the name of a bundled scenario)")
    view.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    view.add_argument("--duration", type=float, default=None, help="stop after S simulated seconds")
    view.add_argument("--record", metavar="DIR", default=None,
                      help="afterwards write what `run` writes, plus session.yaml that `hybrid-drake run` replays")
    view.set_defaults(func=_cmd_view)

    hw = sub.add_parser("hardware", help="run the controller on the robot over CAN")
    hw.add_argument("config", help="hardware/<robot>.yaml")
    hw.add_argument("--bus", choices=["virtual", "virtual-lockstep"], default=None,
                    help="run against a simulated robot: `virtual` in its own process over CAN (udp_multicast "
                         "or vcan), on the robot's clock; `virtual-lockstep` in this process, stepped with the "
                         "loop (deterministic, for tests)")
    hw.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    hw.add_argument("--commands", metavar="FILE", default=None,
                    help="a run's timeline: `commands:` (scenario format) and optionally `locomotion:`, "
                         "`mpc_execution:`, `controller:` and `estimator:` (as a scenario's), replacing the "
                         "config's; e.g. hardware/trot_then_drive.yaml")
    hw.add_argument("--latency-check", type=float, metavar="S", default=None,
                    help="no robot: run an empty loop for S seconds at the config's rate and real-time "
                         "scheduling and print the machine's floor (wake-up lateness, deadline misses)")
    hw.add_argument("--with-load", action="store_true",
                    help="with --latency-check: the loop spins a tick's CPU time in each slot, beside the "
                         "virtual robot's and the MPC worker's load at their priorities (a --bus virtual "
                         "run's load shape, nothing of the controller)")
    hw.set_defaults(func=_cmd_hardware)

    diagram = sub.add_parser("diagram", help="write the assembled diagram as a Graphviz SVG")
    diagram.add_argument("scenario")
    diagram.add_argument("--out")
    diagram.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    diagram.set_defaults(func=_cmd_diagram)

    model = sub.add_parser("plot-model", help="plot the MPC's time-varying model over one gait cycle "
                                              "for trot, bound, pronk and pace (thesis Figure 6.6)")
    model.add_argument("scenario", help="scenario YAML file (or the name of a bundled scenario): robot and controller")
    model.add_argument("--out", help="output folder (default out/<scenario name>/)")
    model.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario field, e.g. --set controller.mpc.horizon_steps=16")
    model.set_defaults(func=_cmd_plot_model)

    sweep = sub.add_parser("sweep", help="run a sweep (many scenario runs over parameters) on Dask; "
                                         "resumable; writes table.parquet, summary.json and plots")
    sweep.add_argument("sweep", help="sweep YAML file (or the name of a bundled sweep)")
    sweep.add_argument("--out", help="output folder (default out/sweeps/<sweep name>/); an earlier one resumes")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                                                              "(default: a LocalCluster on this machine)")
    sweep.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core)")
    sweep.add_argument("--samples", type=int, help="replace the sweep's `samples`")
    sweep.add_argument("--retry-failed", action="store_true", help="run again the runs that crashed, "
                                                                   "timed out or raised")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep)

    compare = sub.add_parser("compare", help="run every scenario as it is and with --variant overrides; say "
                                             "whether each keeps its result (fell, distance, swings, RMSEs, "
                                             "expect) and the CPU time of both")
    compare.add_argument("--variant", action="append", default=[], metavar="KEY=VALUE", required=True,
                         help="override applied to the variant runs only, e.g. --variant plant.time_step=0.002")
    compare.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                         help="override applied to both runs, e.g. --set duration=1")
    compare.add_argument("--scenarios", nargs="+", metavar="NAME", default=None,
                         help="scenario names or files (default: every scenario in scenarios/)")
    compare.add_argument("--out", default="out/compare", help="output folder: compare.json, compare.md and "
                                                              "each run's metrics.json and log.npz")
    compare.add_argument("--quiet", action="store_true", help="no line per finished scenario")
    compare.set_defaults(func=_cmd_compare)

    bench = sub.add_parser("bench", help="benchmarks: realtime factor, per-block tick times")
    bench.add_argument("--quick", action="store_true", help="shorter runs")
    bench.add_argument("--out", default="out/bench.json", help="where to write the figures (JSON)")
    bench.add_argument("--history", default="bench/history.jsonl",
                       help="JSON-lines file the run's figures are appended to, with the commit")
    bench.add_argument("--no-history", action="store_true", help="do not append to the history")
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # anything else is our bug: one line here, the traceback in a file
        from hybrid_drake.app.outputs import RunFailedError

        if isinstance(err, RunFailedError):
            cause, log = err.cause, str(err.log)
        else:
            cause, log = err, _write_traceback()
        text = " ".join(str(cause).split())[:300]
        print(f"error: internal error: {type(cause).__name__}: {text} (traceback in {log})", file=sys.stderr)
        return EXIT_INTERNAL


def _write_traceback() -> str:
    """The current exception's traceback in a new temporary file; returns its path."""
    with tempfile.NamedTemporaryFile("w", prefix="hybrid-drake-error-", suffix=".log", delete=False) as f:
        f.write(traceback.format_exc())
    return f.name


if __name__ == "__main__":
    sys.exit(main())
