"""Run one direct interface shear test (paper section 4.1) into a run folder.

    dembc shear --rn 0.5 --model clumps --preset quick -o runs/rn0.5
    dembc shear --rn 1 --preset paper --set inertial_number=2.5e-4 -o runs/rate_check
    dembc shear ... -o runs/rn0.5 --resume          # continue an interrupted run
    dembc shear ... --threads 2 --specimen-from runs/rn0.5 -o runs/rn0.5_2t
                                                    # the same specimen again (round-off only)
    dembc shear ... --set facet_double_edge=true --specimen-from runs/rn0.5 -o runs/rn0.5_yadeedge
                                                    # ... with YADE's double ridge contacts

The folder gets config.json, specimen.npz, history.csv, particles.pvd (+ VTU files for
ParaView), profiles.csv and, at the end, stats.json (read by ``dembc fit``).
"""
from __future__ import annotations

HELP = "run one DEM interface shear test (one R_n, one particle model)"


def add_arguments(p):
    p.add_argument("--rn", type=float, required=True, help="normalized roughness R_n = h_g/d50 (>= 0)")
    p.add_argument("--model", choices=("clumps", "spheres"), default="spheres")
    p.add_argument("--preset", default="quick", help="paper | quick | tiny (default quick)")
    p.add_argument("--config", help="TOML file of shear-test parameters (see docs/shear_box.md)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one parameter (repeatable), e.g. --set height=0.012")
    p.add_argument("-o", "--output", required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in the folder")
    p.add_argument("--threads", type=int, default=0, help="numba threads (default: all cores)")
    p.add_argument("--specimen-from", metavar="RUN",
                   help="shear the specimen of run folder RUN instead of preparing one; the "
                        "settings must be RUN's but for --threads (a rerun that differs by "
                        "round-off: the case's chaotic spread) and facet_double_edge (YADE's "
                        "wall convention on the same specimen)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from ._options import overrides

    ov = overrides(args.config, args.set)
    if args.threads:
        if "threads" in ov and ov["threads"] != args.threads:
            from dembc_common.validate import ConfigError

            raise ConfigError(f"--set threads={ov['threads']} (or threads in --config) conflicts "
                              f"with --threads {args.threads}: give threads once")
        ov["threads"] = args.threads
    from dem.scenarios.shear_box import make_config, run_shear

    cfg = make_config(args.preset, args.rn, args.model, ov)
    if args.specimen_from:
        from dem.scenarios.shear_run import specimen_source_check

        specimen_source_check(cfg, args.specimen_from)
    stats = run_shear(cfg, args.output, resume=args.resume, progress=not args.quiet,
                      log=(lambda *a: None) if args.quiet else print,
                      specimen_folder=args.specimen_from)
    print(summary_line(stats, args.output))
    return 0


def _err_max(r: dict) -> str:
    v = r.get("sigma_n_err_max")      # absent in stats of before 2026-12-17
    return "" if v is None else f"|sigma_n err|max={100 * v:.1f}% "


def summary_line(stats: dict, folder) -> str:
    r, c = stats["results"], stats["config"]

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    return (f"{folder}: {c['model']} R_n={c['Rn']:g} e0={c['e0']:.3f} phi_peak={f(r['phi_peak_deg'], '.1f')} "
            f"phi_res={f(r['phi_res_deg'], '.1f')} deg eps_v_res={r['eps_v_res'] * 100:.2f}% "
            f"B={f(r['B'], '.2f')} A={f(r['A'], '.3f')} C={f(r['C'], '.2f')} "
            f"t_s={f(r['t_s_d50'], '.1f')} d50 I_max={r['inertial_number_max']:.3g} "
            f"{_err_max(r)}"
            f"({stats['run']['wall_clock_s']:.0f} s)")
