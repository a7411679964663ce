"""The step kernel's interface: what it reads, what it advances, where it works.

The engine assembles these once per run and hands them to every compiled call:

* :class:`Model`: the run's constants -- the parameter vector ``par`` (indices
  ``P_*``), the packed flow (``fam``, ``fpar``) and its time dependence (``tpar``,
  :func:`filament.flows.pack_time`), the boundary stencils ``W`` and the grid ``sigma``;
* :class:`State`: everything a step advances and a checkpoint saves;
* :class:`Work`: scratch arrays, allocated once and reused by every step.

numba compiles named tuples of arrays into plain structs: attribute access costs
nothing at run time, and a kernel takes four arguments instead of forty.  Handing the
tuples to a function with branches is not free (0.1-0.4 us a call, inlined or not: the
arrays' reference counts), so the step's phases are thin wrappers over functions on
arrays (:mod:`filament.kernels.step`).
"""
from collections import namedtuple

import numpy as np

# --- end kinds (``State.code``)
END_FREE = 0
END_PINNED = 1          # a pinned end, or a held bead
END_BEAD = 2            # a free sphere that does not peel
END_SKEIN = 3           # a free sphere that peels
END_SKEIN_PINNED = 4    # a held sphere that peels

# --- indices into the parameter vector ``Model.par``
P_MU, P_R, P_E, P_L0, P_DT, P_NEGTOL = 0, 1, 2, 3, 4, 5
P_ALPHA, P_M, P_R0, P_STORED = 6, 8, 10, 12   # each two entries: tail, head
P_LMAX = 14
P_ORDER1 = 15   # 1: backward Euler every step (the first-order integrator)
P_DT_RUN = 16   # the run's step, numerics.dt (P_DT is smaller while sub-stepping)
P_ADAPTIVE = 17  # 1: error-controlled steps (numerics.rtol)
P_RTOL, P_ATOL, P_DTMIN, P_DTMAX = 18, 19, 20, 21
P_SKEIN_FLOW = 22   # 1: every sphere's disturbance flow acts on the thread (hydrodynamics.skein_flow)
P_NONLOCAL = 23  # 1: the nonlocal slender-body operator (hydrodynamics.nonlocal)
P_NL_REG = 24    # its regularisation length, m (filament.kernels.nonlocal_sbt.REGULARISATION r)
P_OTHERS = 25    # 1: the other threads' flow (Work.ot_u) is added to the nodes' (kernels/interactions.py)
# the resolution monitor (filament.regrid): a new shape turning by more than P_MAX_TURN
# (rad) between neighbouring segments is not accepted; after an accepted step the grid is
# redrawn when the turn exceeds P_REFINE_TURN or the spacing P_REFINE_SPACING, or when
# both are below P_COARSEN_TURN and P_COARSEN_SPACING with more than P_NODES_MIN nodes
P_MAX_TURN, P_REFINE_TURN, P_COARSEN_TURN = 26, 27, 28
P_REFINE_SPACING, P_COARSEN_SPACING, P_NODES_MIN = 29, 30, 31
#: a new shape whose segments are off their length by more than this (relative) is not
#: accepted: the step is too long for the motion on this grid
P_MAX_DEFECT = 32
#: run.t_end: an error-controlled run's last step is shortened to land on it
P_TEND = 33
#: 1: steric contact (kernels/contact.py); the overlap it allows, relative to the contact
#: distance (contact.tolerance)
P_CONTACT, P_CONTACT_TOL = 34, 35
N_PAR = 36

# --- indices into the state scalars ``State.sc``
S_T, S_STEPS, S_FIRST, S_SUB = 0, 1, 2, 3   # S_SUB: 1 once sub-stepping to depletion
S_DTPREV = 4        # the last step's dt (0 before the first)
S_DTPREV2 = 5       # the one before
S_DTNEXT = 6        # the controller's next step
S_REJECTED = 7      # rejected steps so far
S_ERRPREV = 8       # the last accepted step's error (controller memory)
S_DTLO, S_DTHI = 9, 10   # smallest and largest accepted step
S_LIMIT = 11        # what forced the smallest step: 1 positions, 2 stored thread
N_SC = 12

# --- indices into the diagnostics ``State.diag``
D_MAXLENERR, D_MINT, D_MAXT, D_T50, D_TDEP0, D_TDEP1, D_CLAMPS, D_LENERR = 0, 1, 2, 3, 4, 5, 6, 7
D_BADNODE, D_BADQTY, D_DEFECT, D_BADVAL, D_PIVOT = 8, 9, 10, 11, 12
D_EXPLICIT = 13     # steps whose peel speed was taken explicitly (no admissible root)
D_TURN = 14         # the largest turn between neighbouring segments of the last accepted shape, rad
D_MAXTURN = 15      # ... of every accepted shape so far
D_TURNNODE = 16     # the node of D_TURN
D_REGRIDS = 17      # grids redrawn so far (filament.regrid)
D_NODES_MIN, D_NODES_MAX = 18, 19   # the fewest and most nodes the thread has had
D_COARSEN_AFTER = 20   # the grid is not coarsened before this step count (after a refused step)
# contact (kernels/contact.py): the last solved step's pairs within range and smallest
# surface gap (m; inf without pairs), and over the accepted steps the most pairs and the
# smallest gap
D_CONTACTS, D_MINGAP, D_CONTACTS_MAX, D_MINGAP_RUN = 21, 22, 23, 24
N_DIAG = 25

# --- step status
ST_OK, ST_DEPLETED, ST_BLOWUP, ST_ILLPOSED, ST_SINGULAR = 0, 1, 2, 3, 4
#: the grid must be redrawn before the run goes on: the last step was accepted and the
#: monitor asks for other nodes, or the step was not accepted because its shape turned by
#: more than P_MAX_TURN (D_BADVAL the turn, D_BADNODE where; the state is the last good one)
ST_REGRID = 5

# quantities named in a blow-up diagnostic (D_BADQTY)
BAD_TENSION, BAD_PEEL, BAD_POSITION, BAD_STEP = 1.0, 2.0, 3.0, 4.0
BAD_INTERACTION = 5.0   # the threads' flows on each other did not settle within a step
BAD_CONTACT = 6.0       # the contact pushes did not separate the threads within a step

#: right-hand-side columns of the coupled system: the particular solution and the
#: responses to unit peel speeds at the tail and the head
N_COLUMNS = 3

Model = namedtuple("Model", "par fam fpar tpar W sigma")
State = namedtuple("State", "X Xp Xpp tau taup V Vp lrem lremp lrempp sends sendsp code pin sc diag")
Work = namedtuple("Work", "Xs inv pts3 u3 J3 seg tang stiff wstar hist blk rhs "
                          "Xnew tau_new Xdot wvel T_out end_out ends stencil "
                          "nl_x nl_t nl_f nl_fp nl_v nl_off nl_h "
                          "ot_u ot_prev ot_x ot_tgt ot_f ot_fp ot_w ot_sph ot_probe ot_probe_u ot_probe_prev "
                          "ct_u")

#: per-step end scalars of the step, ``Work.ends`` (their slots are E_*; N_ENDS are used)
ENDS_SLOTS = 97
# slots of ``Work.ends`` (two entries each: tail, head)
E_VFIX, E_LNEXT, E_DEPL, E_TDEP, E_R, E_ZETA = 0, 4, 6, 8, 12, 14
E_A, E_V, E_KIND, E_ALPHA, E_MEXP, E_PRESCRIBED, E_VSTAR, E_PEEL = 16, 18, 20, 22, 24, 26, 28, 30
E_B = 32   # the 2 x 2 matrix B of the end tensions' dependence on the peel speeds
E_TCORR = 36
# what solve_step hands to commit_step
E_FIRST, E_ETA, E_HNEW, E_C0, E_HA, E_HB, E_W = 38, 39, 40, 41, 42, 43, 44
E_VEXPL = 45   # the explicit peel speeds (two entries), used where B[e, e] >= 0
E_NEXPL = 47   # how many ends took them this step
N_ENDS = 48
#: the spheres' scratch of hydrodynamics.skein_flow, ``Work.ends[E_SPH:E_SPH + SPH_SLOTS]``
#: (in the end slots' array, so that the workspace a step passes around does not grow):
#: per end the centre (3), the ambient flow (3) and its gradient (9) there, the sphere's
#: velocity (3) and its offset's velocity (3), each block for both ends in turn
E_SPH, SPH_SLOTS = 48, 42
#: a free end's transverse stiffness (two entries; see ends.free_end_stiffness), after the
#: spheres' scratch: written by every step before it is read
E_KFREE = 90
#: the new shape's smallest and largest squared segment length, from solve_step for the
#: length error that commit_step records
E_SEGMIN, E_SEGMAX = 92, 93
#: the new shape's largest turn between neighbouring segments (rad) and its node
E_TURN, E_TURNNODE = 94, 95
#: 1 when the step's backward-Euler prediction was far from the linear extrapolation
#: (a stiff jump): the next step is predicted too
E_PREDICT = 96


#: State fields a checkpoint saves
STATE_FIELDS = State._fields


#: ``Work.ot_sph[level, end, slot]``: a thread's spheres as the other threads see them
#: (kernels/interactions.py); levels: the last step's, the one before, the extrapolation
SPH_LATEST, SPH_BEFORE, SPH_NOW = 0, 1, 2
#: slots: centre (3), radius, slip (3), strain (9, row by row)
OT_C, OT_R, OT_SLIP, OT_STRAIN, OT_SLOTS = 0, 3, 4, 7, 16
#: ``Work.ot_probe[end]``: where the other threads' flow is sampled for a sphere, its centre
#: and the centre +- PROBE_STEP R along each axis (``ot_probe_u``: the flow there)
PROBES = 7
PROBE_STEP = 1e-2


def allocate_work(N: int, d: int, nonlocal_sbt: bool = False, others: bool = False,
                  contact: bool = False) -> Work:
    """Scratch for a thread of ``N`` nodes in ``d`` dimensions (nothing else is allocated).

    ``nonlocal_sbt``: the nonlocal operator's scratch (points, tangents, the extrapolated
    force and the force of the step before, the operator's output; one thread's offsets and
    spacing), empty without the effect.  ``others``: the scratch of a thread that feels the
    other threads of its scene and acts on them (their flow at its nodes; its points,
    targets, force density and spheres as a source), empty otherwise.  ``contact``: the
    contact velocities of its nodes (kernels/contact.py), empty otherwise."""
    b = d + 1
    nn = N if nonlocal_sbt else 0
    no = N if others else 0
    return Work(
        Xs=np.zeros((N, d)), inv=np.zeros(N), pts3=np.zeros((N, 3)), u3=np.zeros((N, 3)),
        J3=np.zeros((N, 3, 3)),
        seg=np.zeros((N, d)), tang=np.zeros((N, d)), stiff=np.zeros(N), wstar=np.zeros(N),
        hist=np.zeros((N, d)), blk=np.zeros((N, 5, b, b)), rhs=np.zeros((N, b, N_COLUMNS)),
        Xnew=np.zeros((N, d)), tau_new=np.zeros(N),
        Xdot=np.zeros((N, d)), wvel=np.zeros(N), T_out=np.zeros(N), end_out=np.zeros(4),
        ends=np.zeros(ENDS_SLOTS), stencil=np.zeros(5),
        nl_x=np.zeros((nn, 3)), nl_t=np.zeros((nn, 3)), nl_f=np.zeros((nn, 3)),
        nl_fp=np.zeros((nn, 3)), nl_v=np.zeros((nn, 3)),
        nl_off=np.array([0, nn], np.int64), nl_h=np.zeros(1),
        ot_u=np.zeros((no, 3)), ot_prev=np.zeros((no, 3)), ot_x=np.zeros((no, 3)), ot_tgt=np.zeros((no, 3)),
        ot_f=np.zeros((no, 3)), ot_fp=np.zeros((no, 3)), ot_w=np.zeros(no),
        ot_sph=np.zeros((3, 2, OT_SLOTS)),
        ot_probe=np.zeros((2, PROBES, 3)), ot_probe_u=np.zeros((2, PROBES, 3)),
        ot_probe_prev=np.zeros((2, PROBES, 3)),
        ct_u=np.zeros((N if contact else 0, 3)),
    )
