/* The rows of the coupled position-tension system that the compiled core builds: the
 * equation of motion at the interior nodes and the inextensibility of every segment (the
 * end rows are the numba kernels', filament/kernels/ends.py).  Included by block_solve.c,
 * which builds each row just before it eliminates it, with d a constant.
 *
 * The rows, written for block i = (x_i, tau_(i-1))
 * (see block_solve.c for the layout: blk[i][t] is the block at (i, i + t - 2), rhs[i]
 * holds three right-hand sides: the particular one and the responses to unit peel speeds
 * at the tail and the head).
 *
 * The equation of motion at the interior nodes (local slender-body theory, SPEC section
 * 1), on the rescaled grid, divided by eta = 8 pi mu delta and written for the grid
 * velocity X_t = x_t + w x_s:
 *
 *     X_t = u + M (tau x_s)_s - (E/eta) M x_ssss + w x_s,   M = (1+2d) I + (1-2d) s s
 *
 * with tau = T/eta on the segments.  At node i, in the unknowns of t^(n+1):
 *
 *     c0 x_i - M_i (tau_i e_i - tau_(i-1) e_(i-1)) / h               tension, implicit in tau
 *            - (k_i (x_(i+1) - x_i) - k_(i-1) (x_i - x_(i-1))) / h^2 its stiffness, implicit in x
 *            - w*_i (x_(i+1) - x_(i-1)) / (2h)                     label advection
 *            + (E/eta) M_i D4 x_i                                  bending
 *       = history + u_i - (k_i e_i - k_(i-1) e_(i-1)) / h + (w_i(V) - w*_i) s_i
 *
 * e_j is the unit direction of segment j and s_i the unit tangent at node i, both of the
 * extrapolated shape; k_j = (1+2d) max(tau*_j, 0) the extrapolated tension where it
 * pulls.  T x_s is linearised as T^(n+1) e* + T* (x_s^(n+1) - e*): the first term alone
 * is second order, the second (which vanishes for the exact solution to O(dt^2)) makes a
 * taut thread's transverse stiffness implicit, and is dropped where the thread is
 * compressed, since implicit anti-diffusion would amplify without bound; bending keeps
 * compression stable at short wavelengths.  M turns with the tangent: on the tension's
 * tangential force F = s . (tau x_s)_s that adds the sideways (1-2d) F (s^(n+1) - s*),
 * implicit as (1-2d) F* P (x_(i+1) - x_(i-1)) / (2h) with P = I - s* s* (O(dt^2) for the
 * exact solution, zero on a straight thread; faded out as |F* h| / (|F* h| + E/(eta h^2))
 * where bending holds the tangent, as at a free end, ends.py); left to the frozen s* it
 * is an explicit sideways advection at the speed (1-2d) F*, unstable where dt F* / h is
 * large (a taut thread's free tail on a fine grid).  The advection speed is frozen at the
 * extrapolated peel speeds w* and corrected explicitly by the unknown ones (each a
 * right-hand-side column).
 *
 * Inextensibility at the new time level, one row per segment: segment j must have length
 * h(V) = L^(n+1) / (N - 1).  Linearised about the extrapolated shape, |d_j| ~ e*_j . d_j
 * (d_j = x_(j+1) - x_j), which leaves the linear row
 *
 *     e*_j . (x_(j+1) - x_j) / h* = h(V) / h*
 *
 * exact up to |d_j| (1 - cos angle(d_j, e*_j)): O(dt^4) per step for a smooth motion,
 * whatever the curvature.  The constraint is absolute, so an error made in one step is
 * removed in the next: no drift, no penalty.  The constraint of segment i - 1 is the last
 * row of block i; block 0's is the dummy tension's, tau_(-1) = 0.  With this pairing every
 * diagonal block is invertible before elimination, whatever the ends: a pinned tail's
 * first block is the identity, and each later one a saddle point
 * [[c0 I + ..., M e/h], [e/h, 0]]; a pinned head's last block gets its tension entry from
 * the elimination of the node before it.  (The pairing (x_i, tau_i) fails at a pinned
 * tail: that block has no tension entry.)
 */
#ifndef FILAMENT_ROWS_H
#define FILAMENT_ROWS_H

#include <math.h>
#include <stddef.h>

#if defined(__GNUC__)
#define ROWS_INLINE static inline __attribute__((always_inline))
#else
#define ROWS_INLINE static inline
#endif

#define NC 3   /* right-hand-side columns stored per row */

/* What the rows of one step read: the geometry of the extrapolated shape and the frozen
 * coefficients, all arrays C-ordered with N rows. */
struct step_rows {
    const double *seg;    /* (N, d) unit direction e*_j of segment j (row N-1 unused) */
    const double *tang;   /* (N, d) unit tangent s*_i at node i */
    const double *stiff;  /* (N) k_j = (1+2 delta) max(tau*_j, 0) */
    const double *wstar;  /* (N) label advection speed at the extrapolated peel speeds */
    const double *sigma;  /* (N) the rescaled coordinate of node i */
    const double *hist;   /* (N, d) BDF history */
    const double *u3;     /* (N, 3) the flow at the nodes */
    double c0;            /* the BDF coefficient of x^(n+1) */
    double q;             /* E / (eta h^4) */
    double iso, anis;     /* the mobility 1 + 2 delta, 1 - 2 delta */
    double h;             /* the segment length the operator uses */
    double h_c, h_t, h_h; /* the new segment length h(V) = h_c + h_t V_tail + h_h V_head */
    long swap;            /* 1: the head's peel-speed column in slot 1, the tail's in 2 */
};


/* D4 at node i on offsets -2..2, with the ghost nodes of the end conditions.  Every end
 * has x_ss = 0: x_-1 = 2 x_0 - x_1; a free end also has x_sss = 0:
 * x_-2 = x_2 - 4 x_1 + 4 x_0 (only the row of node 0 reaches it, and only a free end has
 * a motion row there).  The head is mirrored.  Unit spacing; the caller scales by 1/h^4. */
ROWS_INLINE void bending_stencil(long i, long n, double *c4)
{
    c4[0] = 1.0;
    c4[1] = -4.0;
    c4[2] = 6.0;
    c4[3] = -4.0;
    c4[4] = 1.0;
    for (long t = 0; t < 5; t++) {
        const long j = i + t - 2;
        if (0 <= j && j <= n - 1)
            continue;
        const double cb = c4[t];
        c4[t] = 0.0;
        if (j == -1) {
            c4[2 - i] += 2.0 * cb;
            c4[3 - i] -= cb;
        } else if (j == -2) {
            c4[2 - i] += 4.0 * cb;
            c4[3 - i] -= 4.0 * cb;
            c4[4 - i] += cb;
        } else if (j == n) {
            const long o = n - 1 - i;
            c4[2 + o] += 2.0 * cb;
            c4[1 + o] -= cb;
        } else {
            const long o = n - 1 - i;
            c4[2 + o] += 4.0 * cb;
            c4[1 + o] -= 4.0 * cb;
            c4[o] += cb;
        }
    }
}

/* Row d (the last) of block i: the constraint of segment i - 1 (block 0: the dummy
 * tension's row). */
ROWS_INLINE void constraint_row(double *blk, double *rhs, long i, const long d,
                                const struct step_rows *g)
{
    const long b = d + 1;
    double *B = blk + (size_t)i * 5 * b * b;
    double *R = rhs + (size_t)i * b * NC;
    for (long t = 0; t < 5; t++)
        for (long c = 0; c < b; c++)
            B[(t * b + d) * b + c] = 0.0;
    if (i == 0) {
        B[(2 * b + d) * b + d] = 1.0;
        R[d * NC] = R[d * NC + 1] = R[d * NC + 2] = 0.0;
        return;
    }
    const double ih = 1.0 / g->h;
    const double *e = g->seg + (size_t)(i - 1) * d;
    for (long a = 0; a < d; a++) {
        B[(1 * b + d) * b + a] = -e[a] * ih;
        B[(2 * b + d) * b + a] = e[a] * ih;
    }
    R[d * NC] = g->h_c * ih;
    R[d * NC + (g->swap ? 2 : 1)] = g->h_t * ih;
    R[d * NC + (g->swap ? 1 : 2)] = g->h_h * ih;
}

/* The motion rows (rows 0 .. d-1 of its five blocks) of interior node i. */
ROWS_INLINE void motion_row(double *restrict blk, double *restrict rhs, long i, long n,
                            const long d, const struct step_rows *restrict g)
{
    const long b = d + 1;
    double *restrict B = blk + (size_t)i * 5 * b * b;
    double *restrict R = rhs + (size_t)i * b * NC;
    /* every input in locals first: the stores into B and R then force no reloads */
    double s[3], ep[3], em[3], hi[3], u[3];
    for (long a = 0; a < d; a++) {
        s[a] = g->tang[(size_t)i * d + a];
        ep[a] = g->seg[(size_t)i * d + a];
        em[a] = g->seg[(size_t)(i - 1) * d + a];
        hi[a] = g->hist[(size_t)i * d + a];
        u[a] = g->u3[(size_t)i * 3 + a];
    }
    double c4[5] = {1.0, -4.0, 6.0, -4.0, 1.0};
    if (i < 2 || i > n - 3)   /* the stencil reaches a ghost node */
        bending_stencil(i, n, c4);
    const double ih = 1.0 / g->h, ih2 = ih * ih, i2h = 0.5 * ih;
    const double q = g->q, iso = g->iso, anis = g->anis;
    const double km = g->stiff[i - 1], kp = g->stiff[i], w = g->wstar[i], sg = g->sigma[i];
    const double cmm = -km * ih2 + w * i2h;
    const double cm0 = g->c0 + (km + kp) * ih2;
    const double cmp = -kp * ih2 - w * i2h;
    double sdp = 0.0, sdm = 0.0;
    for (long a = 0; a < d; a++) {
        sdp += s[a] * ep[a];
        sdm += s[a] * em[a];
    }
    /* the tension force's tangential part F* = s . (k_i e_i - k_(i-1) e_(i-1)) / ((1+2d) h)
     * and the turn of the mobility with the tangent, (1-2d) F* P (x_(i+1) - x_(i-1)) / (2h)
     * (faded out where bending is stiffer at the grid scale, as at a free end) */
    const double fh = (kp * sdp - km * sdm) / iso;
    const double fr = fh != 0.0 ? anis * fh * ih * i2h * fabs(fh) / (fabs(fh) + q / ih2) : 0.0;
    for (long t = 0; t < 5; t++) {
        const double cm = t == 1 ? cmm : (t == 2 ? cm0 : (t == 3 ? cmp : 0.0));
        const double cb = q * c4[t];
        const double ca = cb * anis;
        const double cd = cm + cb * iso;
        const double cr = t == 1 ? fr : (t == 3 ? -fr : 0.0);
        double *T = B + t * b * b;
        for (long a = 0; a < d; a++) {
            const double ta = ca * s[a];
            for (long c = 0; c < d; c++) {
                double v = (ta - cr * s[a]) * s[c];
                if (c == a)
                    v += cd + cr;
                T[a * b + c] = v;
            }
            T[a * b + d] = 0.0;
        }
    }
    const long tail = g->swap ? 2 : 1, head = g->swap ? 1 : 2;
    for (long a = 0; a < d; a++) {
        const double ta = s[a];
        const double mep = iso * ep[a] + anis * sdp * ta;
        const double mem = iso * em[a] + anis * sdm * ta;
        B[(3 * b + a) * b + d] = -mep * ih;   /* tau_i lives in block i + 1 */
        B[(2 * b + a) * b + d] = mem * ih;    /* tau_(i-1) in block i */
        R[a * NC] = hi[a] + u[a] - (kp * ep[a] - km * em[a]) * ih - w * ta;
        R[a * NC + tail] = -(1.0 - sg) * ta;
        R[a * NC + head] = sg * ta;
    }
}

#endif
