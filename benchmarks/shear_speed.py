"""Speed of the shear scenario itself (issue 19, item 2): steps/s and member-sphere-steps/s
of a shear case after preparation, the time spent outside the step loop (history rows,
VTU snapshots, residual samples, checkpoints), and the projected wall time of a full case.

    python benchmarks/shear_speed.py --preset quick --model spheres --rn 1 --steps 3000 -o /tmp/ss
    python benchmarks/shear_speed.py --specimen runs/quick_rn1 --steps 3000 -o /tmp/ss   # reuse a specimen
    python benchmarks/shear_speed.py ... --paper-members 316000 --paper-steps 7e5  # project the paper case

It shears for ``--steps`` steps (after preparing the specimen, or loading ``--specimen``)
with the phase timers on, then times one of each per-event task.  The projection of a full
case is: steps x (loop time per step) + rows x t_row + snapshots x t_snapshot + samples x
t_sample + checkpoints x t_checkpoint, with the counts of the preset (u_max / (v dt) steps,
u_max / history_du rows, ...).  The paper projection scales the loop time per
member-sphere-step measured here (the same arithmetic as issue 19's 12-15 h) and assumes
the same share outside the loop.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--model", default="spheres", choices=("spheres", "clumps"))
    ap.add_argument("--rn", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--specimen", help="a run folder with specimen.npz/specimen.json to start from")
    ap.add_argument("--paper-members", type=float, default=316000.0,
                    help="member spheres of the paper case to project (clumps: 80 000 x 4 = 316 000)")
    ap.add_argument("--paper-steps", type=float, default=7e5, help="steps of the paper case")
    ap.add_argument("-o", "--output", required=True, help="work folder (snapshots, checkpoints)")
    a = ap.parse_args(argv)
    if a.steps < 100:
        print(f"--steps {a.steps}: at least 100 steps are needed to time the loop", file=sys.stderr)
        return 2

    from dem.profile import StepProfile
    from dem.scenarios.shear_box import make_config
    from dem.scenarios.shear_output import write_snapshot
    from dem.scenarios.shear_prep import load_specimen, prepare
    from dem.scenarios.shear_run import ShearRun

    os.makedirs(a.output, exist_ok=True)
    if a.specimen:
        stored = json.load(open(os.path.join(a.specimen, "specimen.json")))["config"]
        cfg = make_config(a.preset, overrides={**stored, "threads": a.threads})
        sp = load_specimen(a.specimen, cfg)
        t_prep = float("nan")
    else:
        cfg = make_config(a.preset, a.rn, a.model, {"threads": a.threads})
        t0 = time.perf_counter()
        sp = prepare(cfg, log=lambda *x: None)
        t_prep = time.perf_counter() - t0
    s = sp.system
    run = ShearRun(sp)
    run.start()
    s.run(10)                                           # compiled code loaded, lists built
    prof = StepProfile()
    rows, t_rows = 0, 0.0
    hist = max(1, int(round(cfg.history_du / (cfg.shear_velocity * s.dt))))
    done = 0
    while done < a.steps:
        n = min(hist, a.steps - done)
        s.run(n, profile=prof)
        done += n
        t0 = time.perf_counter()
        run.global_row()
        t_rows += time.perf_counter() - t0
        rows += 1
    t_row = t_rows / rows
    t0 = time.perf_counter()
    write_snapshot(sp, a.output, 0)
    t_snap = time.perf_counter() - t0
    t0 = time.perf_counter()
    run.interface_sample()
    s.save(os.path.join(a.output, "residual_probe.npz"), extra={"X0": run.X0})
    t_sample = time.perf_counter() - t0
    t0 = time.perf_counter()
    s.save(os.path.join(a.output, "checkpoint_probe.npz"), extra=run.checkpoint_arrays())
    t_ckpt = time.perf_counter() - t0
    b = prof.breakdown()
    per_step = b["run_s"] / b["steps"]
    members = s.n_members
    steps_full = cfg.u_max / (cfg.shear_velocity * s.dt)
    n_rows = cfg.u_max / cfg.history_du
    n_snaps = cfg.u_max / cfg.snapshot_du + 1
    loop_full = steps_full * per_step
    outside = n_rows * t_row + n_snaps * t_snap + cfg.residual_snapshots * t_sample
    n_ckpt = (loop_full + outside) / cfg.checkpoint_s
    outside += n_ckpt * t_ckpt
    total = loop_full + outside
    paper_h = a.paper_steps * a.paper_members * (per_step / members) / (1 - outside / total) / 3600
    print(f"{cfg.model} R_n={cfg.Rn:g} preset {a.preset}: {s.n_bodies} grains, {members} member "
          f"spheres, threads {s.threads}, dt {s.dt:.4g} s, preparation {t_prep:.0f} s")
    print(f"step loop: {b['steps']} steps in {b['run_s']:.2f} s = {1 / per_step:.0f} steps/s, "
          f"{members / per_step:.4g} member-sphere-steps/s")
    for k, v in b["share"].items():
        print(f"  {k:15s} {100 * v:5.1f} %")
    print(f"per event: history row {t_row * 1e3:.1f} ms, snapshot {t_snap * 1e3:.0f} ms, "
          f"residual sample + state {t_sample * 1e3:.0f} ms, checkpoint {t_ckpt * 1e3:.0f} ms")
    print(f"full case ({cfg.u_max * 1e3:g} mm): {steps_full:.4g} steps, {n_rows:.0f} rows, "
          f"{n_snaps:.0f} snapshots, {cfg.residual_snapshots} samples, {n_ckpt:.0f} checkpoints")
    print(f"projected wall time {total / 60:.1f} min, outside the step loop "
          f"{100 * outside / total:.1f} %")
    print(f"paper case ({a.paper_members:.4g} member spheres, {a.paper_steps:.3g} steps) "
          f"projected on {s.threads} threads: {paper_h:.1f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
