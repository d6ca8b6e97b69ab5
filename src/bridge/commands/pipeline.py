"""The whole chain, resumable: DEM triaxial tests -> FE material -> DEM shear sweep -> fit
A, B, C -> FE layers with that material -> report.md.

    dembc pipeline --preset quick -o out/    # about 25 min, 2 cores, + the triax stage
                                             # (3 tests and the calibration: 3-6 min, estimate)
    dembc pipeline --preset quick --model clumps,spheres --rn 2,1,0.75,0.5,0.25,0.1,0.01 -o out/
    dembc pipeline --preset paper -o paper/ --jobs 2             # the paper's box (days)
    dembc pipeline --dem out/dem5 --model clumps,spheres --rn 1,0.5,0.25,0.1,0.01 -o out5/
                                                   # fit, FE and report of an earlier sweep
    dembc pipeline --preset paper -o /shared/paper --scheduler tcp://head:8786 \\
                   --threads-per-case 16           # the DEM cases on a dask cluster
    dembc pipeline --preset quick --seeds 1,2,3 -o out3/   # 3 replicates per R_n; the laws
                                                   # are fitted to the means, 1/s.e.^2 weights
    dembc pipeline --preset quick --fe-material S0 -o out_s0/   # the generic FE sand set S0
                                                   # instead of the calibrated material

Stages (each skipped when its output is up to date; rerun the same command after an
interruption and it carries on where it stopped):

  0. triax OUT/triax/<model>/sc<kPa>k/  a DEM triaxial test per model at 50, 200, 500 kPa
                                     (like dembc triax; the triax preset of the same name as
                                     --preset, else quick; the sand's --set keys apply;
                                     in the worker pool as the DEM cases, --jobs at a time)
     calibrate OUT/material_<model>.toml  the Cosserat material fitted to them (like dembc
                                     calibrate, at sigma_ref = the DEM's sigma_n), with
                                     calibrate_<model>.txt and .json (the record);
                                     both only with --fe-material calibrated (the default)
  1. DEM   OUT/dem/<model>_rn<R_n>/   one shear test per case (like dembc sweep);
                                     --seeds: one per seed, OUT/dem/<model>_rn<R_n>_seed<s>/,
                                     aggregated into OUT/aggregate.json and .csv (mean,
                                     sd, s.e. = sd/sqrt(n), n per model and R_n);
                                     unfinished cases resume from their checkpoint;
                                     --dem DIR reuses a sweep folder (OUT/dem links to it);
                                     --scheduler: one dask task per case (docs/cluster.md)
  2. fit   OUT/laws_<model>.json      from that model's finished runs (like dembc fit;
                                     replicates: their means, weighted by 1/s.e.^2);
                                     OUT/fit_<model>.json records the runs and the outcome;
                                     if the fit fails the FE uses eqs 7-9 (the report says so)
  3. FE    OUT/fe/<model>_rn<R_n>_<mode>/   dembc layer with those laws: fixed for
                                     R_n >= R_crit, else --fe-bc (kinematic, static or both);
                                     height, final displacement and sigma_n of the DEM preset;
                                     the material of --fe-material (result.json's
                                     material_source: its path and SHA-256, or S0)
  4. report OUT/report.md + OUT/report/*.png   (dembc report OUT)

Defaults per preset: quick = spheres at R_n 1, 0.5, 0.25, 0.01 (about 5-7 min per spheres
case on a 2-core machine; clumps take about 20 min per case, so the full 7 x 2 quick sweep
takes about 3-4 hours); paper = clumps and spheres at the seven R_n of the paper
(2, 1, 0.75, 0.5, 0.25, 0.1, 0.01; the paper's 100 x 5 x 20 mm box: days); tiny = spheres at
1, 0.5, 0.01 (a smoke test, under a minute; not physics).

The FE material (--fe-material): calibrated (default) is OUT/material_<model>.toml from
the triax and calibrate stages; when the calibration fails the model's FE cases fail (the
generic set is never put in its place).  --fe-material S0 uses the generic sand set S0,
--fe-material FILE a material TOML file; neither runs the triax and calibrate stages.
Exit status 0 when every stage succeeded, 1 when a case, a calibration or a fit failed
(the rest is done and reported), 2 for invalid input (one line, nothing written).
"""
from __future__ import annotations

HELP = ("DEM triax -> FE material, DEM sweep -> fit -> FE layers -> report, resumable "
        "(quick: ~30 min on 2 cores)")


def add_arguments(p):
    from ._options import add_distribution_options, add_seeds_option

    p.add_argument("--preset", default="quick",
                   help="DEM preset: quick (default), paper or tiny")
    p.add_argument("--model", default=None,
                   help="comma-separated clumps,spheres (default: spheres for quick/tiny, "
                        "clumps,spheres for paper)")
    p.add_argument("--rn", default=None,
                   help="comma-separated R_n (default: 1,0.5,0.25,0.01 for quick; "
                        "2,1,0.75,0.5,0.25,0.1,0.01 for paper; 1,0.5,0.01 for tiny)")
    add_seeds_option(p)
    add_distribution_options(p, "DEM and triax cases")
    p.add_argument("--config", help="TOML file of shear-test parameters (as dembc shear)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="DEM parameter override (repeatable), e.g. --set threads=1")
    p.add_argument("--fe-bc", default="kinematic", choices=("kinematic", "static", "both"),
                   help="FE wall mode for R_n < R_crit (fixed above; default kinematic)")
    p.add_argument("--fe-material", default="calibrated", metavar="calibrated|S0|FILE",
                   help="FE material: calibrated (default: from the pipeline's DEM triaxial "
                        "tests, OUT/material_<model>.toml), S0 (the generic sand set) or a "
                        "material TOML file (no triax, no calibration)")
    p.add_argument("--rn-crit", type=float, default=0.75, metavar="RN",
                   help="fully rough threshold of the fit (default 0.75, the paper's)")
    p.add_argument("--dem", default=None, metavar="DIR",
                   help="use the DEM cases of an existing sweep folder (dembc sweep -o DIR): "
                        "OUT/dem becomes a link to it; missing cases are run into it")
    p.add_argument("-o", "--output", required=True, help="output folder")


def run(args) -> int:
    from bridge.cases import with_threads
    from bridge.pipeline import make_settings, run_pipeline

    from ._options import explicit_options, float_list, model_list, overrides, seed_list

    rns = None if args.rn is None else float_list(args.rn, "--rn")
    models = None if args.model is None else model_list(args.model)
    seeds = seed_list(args.seeds)
    ov = overrides(args.config, args.set, explicit=explicit_options(seeds))
    ov = with_threads(ov, args.threads_per_case)
    s = make_settings(args.output, preset=args.preset, rns=rns, models=models, jobs=args.jobs,
                      overrides=ov, fe_bc=args.fe_bc, fe_material=args.fe_material,
                      rn_crit=args.rn_crit, dem=args.dem, scheduler=args.scheduler, seeds=seeds)
    print(f"dembc pipeline: preset {s.preset}, models {','.join(s.models)}, "
          f"R_n {','.join(f'{r:g}' for r in s.rns)}"
          + ("" if s.seeds is None else f", seeds {','.join(map(str, s.seeds))}")
          + (f", FE material calibrated from the {s.triax_preset} triax" if s.calibrates
             else f", FE material {s.fe_material}")
          + f" -> {s.out}", flush=True)
    summary = run_pipeline(s, log=lambda *a: print(*a, flush=True))
    print(f"open {s.root / 'report.md'}")
    return 1 if summary.failed else 0
