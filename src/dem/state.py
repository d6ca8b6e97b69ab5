"""Array containers handed to the compiled step loop (namedtuples of numpy arrays).

Structure of arrays, float64/int64, C-contiguous.  A sphere is a one-member rigid
body; clump members of body b are members first[b] .. first[b+1]-1.
"""
from collections import namedtuple

#: wall-contact history slots per member row (WallRows.key/rec): the most wall features
#: (faces, edges, vertices, planes) one member may touch at once; a member touching more
#: stops the run with a slot overflow (dem.engine.run), so the value only bounds memory.
SLOTS = 8

#: rigid bodies (Nb): position (wrapped in periodic directions), half-step velocity and
#: angular velocity (global), orientation quaternion (w, x, y, z; body -> global),
#: global angular momentum (aspherical bodies), mass, principal inertia, flags
#: (bit 0 aspherical, bit 1 kinematic), member CSR, accumulated rotation and unwrapped
#: displacement (integrals of w and v), last load (contact force and torque).
Bodies = namedtuple("Bodies", "x v q w L m I flag first theta u F T")

#: member spheres (Ns): global position (= body position + lever), lever R(q) p,
#: body-frame offset p, radius, owning body, material id, position at the last build,
#: velocity (V + W x lever of the body) and spin (W of the body).
Members = namedtuple("Members", "x lever pb rad body mat x0 v w")

#: Verlet half list (CSR rows by member i, sorted by j) with per-pair history.
Pairs = namedtuple("Pairs", "chunk_rows row_start pj state fs n mr")

#: static wall geometry (wall frame): planes, tiled triangles, base topology, grids.
Geometry = namedtuple("Geometry", "pl_p0 pl_n pl_wall tr_v tr_n tr_wall tr_base tb_edges tb_verts "
                                  "edge_t vd_start vd_dir tb_patch feat_wall "
                                  "tg_origin tg_size tg_n tg_off tg_cstart tg_tri")

#: wall motion and loads (Nw); force_sum accumulates the force of every step and n_sum[0]
#: counts the steps, so that callers can read averages over an interval.
WallState = namedtuple("WallState", "disp disp0 vel vel_presc mat radf origin force torque kn_sum "
                                    "ncontact servo_dir servo_target servo_gain servo_vmax "
                                    "force_sum n_sum")

#: member rows near walls, their candidate features and contact slots: key (rows, SLOTS) the
#: feature id of each slot (-1 free), rec (rows, SLOTS, kernels.walls.NSLOT) its history.
WallRows = namedtuple("WallRows", "chunk_r rows start feat key rec")

#: per-chunk scratch and reduction buffers of the wall loop.
WallScratch = namedtuple("WallScratch", "sc_key sc_int sc_geo sc_slot wf wt wk wn overflow")

#: material-pair tables and the contact-law switches.
Contact = namedtuple("Contact", "E nu tanphi roll_on roll_beta roll_eta stiff_mode kn ks reproject "
                                "has_roll double_edge")

#: scalars of the integrator.
#: alias: spheres only, member arrays x, v, w are the body arrays x, v, w.
#: sphere_q: integrate the orientation q of spherical bodies (nothing in the contact laws,
#: walls or measurements reads it: they use w and the accumulated rotation theta).
Scalars = namedtuple("Scalars", "skin dt period gravity damping mass_scale vmax alias sphere_q")

#: per-chunk force buffers and per-body flags.
Buffers = namedtuple("Buffers", "f t disp2 bad scratch slots inv_m inv_I c_lo c_hi")
#: (scratch, slots: the pair kernel's per-chunk batch block and its (pair, i, j) slots, also
#: the clumps' rotation batches of the integration;
#: inv_m, inv_I: 1/(m s) and 1/(I_1 s) per body, set by the step loop when it starts;
#: c_lo, c_hi: per member, the chunks of f/t that can hold its load, set at list builds)
