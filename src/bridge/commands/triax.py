"""Triaxial compression of a cubic specimen between rigid smooth walls (paper section 3).

    dembc triax --model spheres --sigma-c 50e3,200e3,500e3 --preset quick -o runs/triax

One folder per confining pressure (``sc<kPa>k``), written by the DEM scenario
(dem.scenarios.triaxial.run_triaxial): history.csv (eps1, eps_v, sigma1, sigma3, ...;
compression positive, eps_v dilation positive) and stats.json with E, nu, phi_max, eps1 at
the peak, psi and phi_res (dem.triax_measures).  Finished pressures are skipped and only read
(bridge.triax.read_stats: a folder from before the scenario measured its own runs, or with
results of older measures, is measured in memory; the folder is never rewritten).  A
figure of sigma1 and eps_v against eps1 (like the paper's Fig. 3) goes to triax.png in the
output folder.
"""
from __future__ import annotations

import os

HELP = "triaxial calibration test (DEM): E, nu, phi_max, psi, phi_res per sigma_c"


def add_arguments(p):
    p.add_argument("--model", choices=("clumps", "spheres"), default=None,
                   help="particle model (default: the config's, else spheres)")
    p.add_argument("--sigma-c", default="200e3", help="comma-separated confining pressures [Pa]")
    p.add_argument("--preset", default="quick", help="paper | quick | tiny")
    p.add_argument("--config", help="TOML file of triaxial parameters")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--quiet", action="store_true")


#: resolution of the figure triax.png [dots per inch]
FIGURE_DPI = 110


def folder_for(root, sigma_c) -> str:
    """The run folder of one confining pressure: ``sc<sigma_c in kPa>k``
    (:func:`bridge.triax.run_folder_name`)."""
    from bridge.triax import run_folder_name

    return os.path.join(root, run_folder_name(sigma_c))


def run(args) -> int:
    from bridge import triax
    from dem.scenarios.triaxial import make_config, run_triaxial

    from ._options import float_list, overrides

    sig = float_list(args.sigma_c, "--sigma-c")
    if any(s <= 0 for s in sig):
        raise ValueError(f"--sigma-c {args.sigma_c}: confining pressures must be > 0 Pa")
    ov = overrides(args.config, args.set)
    cfgs = [make_config(args.preset, args.model, s, ov) for s in sig]  # validate all first
    log = (lambda *a: None) if args.quiet else print
    rows = []
    for cfg in cfgs:
        folder = folder_for(args.output, cfg.sigma_c)
        if triax.is_finished(folder):
            st = triax.read_stats(folder, log=log)      # read only: the folder is the scenario's
            log(f"{folder}: finished, skipped")
        else:
            log(f"{folder}: triaxial test, {cfg.model}, sigma_c = {cfg.sigma_c / 1e3:g} kPa")
            st = run_triaxial(cfg, folder, log=log, progress=not args.quiet)
        rows.append((folder, st))
    print(table(rows))
    try:
        figure(rows, os.path.join(args.output, "triax.png"))
    except ImportError:
        pass
    return 0


def table(rows) -> str:
    from bridge.reference import TRIAX_SPHERES_200K as P

    out = [f"{'sigma_c [kPa]':>13} {'e0':>6} {'core':>6} {'E [MPa]':>8} {'nu':>6} {'phi_max':>8} {'eps1_pk %':>9} "
           f"{'psi':>6} {'phi_res':>8} {'time s':>7}"]
    for folder, st in rows:
        r, c = st["results"], st["config"]

        def f(k, scale=1.0, fmt=".1f"):
            v = r.get(k)
            return "-" if v is None else format(v * scale, fmt)

        core = "-" if c.get("e0_core") is None else format(c["e0_core"], ".3f")
        out.append(f"{c['sigma_c'] / 1e3:13g} {c['e0']:6.3f} {core:>6} {f('E', 1e-6):>8} {f('nu', 1, '.3f'):>6} "
                   f"{f('phi_max_deg'):>8} {f('eps1_peak', 100):>9} {f('psi_deg'):>6} {f('phi_res_deg'):>8} "
                   f"{st['run']['wall_clock_s']:7.0f}")
    out.append(f"paper (spheres with contact moments, 200 kPa, Fig. 5): E {P['E'] / 1e6:g} MPa, "
               f"nu {P['nu']}, phi_max {P['phi_max_deg']} deg, psi {P['psi_deg']} deg\n"
               "(e0: the whole cube; core: 1 d50 off the walls)")
    return "\n".join(out)


def figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bridge import triax
    from dembc_common.files import atomic_output

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for folder, st in rows:
        h = triax.read_history(os.path.join(folder, "history.csv"))
        lab = f"{st['config']['sigma_c'] / 1e3:g} kPa"
        a1.plot(h.eps1 * 100, h.sigma1 / 1e3, label=lab)
        a2.plot(h.eps1 * 100, h.eps_v * 100, label=lab)
    a1.set(xlabel="axial strain eps1 [%]", ylabel="sigma1 [kPa]")
    a2.set(xlabel="axial strain eps1 [%]", ylabel="volumetric strain eps_v [%] (dilation +)")
    a1.legend()
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=FIGURE_DPI)
    plt.close(fig)
