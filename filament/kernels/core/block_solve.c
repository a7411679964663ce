/* The block-banded solve of one time step's coupled position-tension system; for the
 * step itself (filament_step_solve) each interior row is built (rows.h) just before the
 * sweep eliminates it, so the rows are never assembled in full.
 *
 * The unknowns are interleaved node by node, block i = (x_i, tau_(i-1)) with tau_j the
 * tension of segment j (block 0's tension is a dummy), so the matrix is block
 * pentadiagonal (bending) or block tridiagonal (no bending) with blocks of size
 * b = d + 1 (3 or 4).  The arrays are C-ordered:
 *
 *   blk[n][5][b][b]   blk[i][t] is the block at (i, i + t - 2)      (destroyed)
 *   rhs[n][b][3]      three right-hand sides, the first ncol solved (the solution
 *                     replaces them; the others are not touched)
 *
 * Block Gaussian elimination without pivoting between blocks (the node rows are
 * dominated by c0 I + E/(eta h^4) M).  Each diagonal block is a saddle block
 * [[A, g], [c, s]] (a constraint row has no tension entry of its own): it is inverted
 * through A^-1 and the Schur complement sigma = s - c A^-1 g, which needs no pivoting.
 * Elimination by blocks keeps the band (no fill outside it).
 *
 * From the last row up is the cheaper direction in this pairing: a motion row reaches
 * only positions left of its diagonal and a constraint row nothing to its right, so
 * the rows are normalised to [L2, L1, I | y] and substituted from the first row down.
 * A system whose last row has no tension entry (a pinned head), or one whose last
 * row's tension weight far outweighs its constraint's (a sphere near depletion), is
 * eliminated from the first row down instead ([I, U1, U2 | y], back substitution from
 * the last row): see sweep_from_tail.
 *
 * The block size and the number of right-hand sides are compile-time constants of each
 * solver (the functions below are inlined into the six of DEFINE_SOLVER), so the
 * compiler unrolls the block loops and keeps the small blocks in registers; the
 * pointers do not alias.
 */
#include <math.h>
#include <stddef.h>

#include "rows.h"

/* A Schur complement this small against those of the rows before it is rounding of
 * an exact zero: the system is singular (some 5000 units in the last place). */
#define SINGULAR 1e-12
/* A head row's tension coupling this many times its segment's constraint: swept from
 * the tail (see sweep_from_tail). */
#define STRONG_END 20.0

#if defined(__GNUC__)
#define INLINE static inline __attribute__((always_inline))
#else
#define INLINE static inline
#endif

/* On x86-64 each solver is compiled twice, for the baseline and for x86-64-v3 (AVX2
 * and fused multiply-adds), and the loader picks the one the machine runs: a wheel
 * built anywhere runs everywhere, at full speed where it can. */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__)
#define SOLVER static __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define SOLVER static
#endif

#define BLK(i, t) (blk + ((size_t)(i) * 5 + (size_t)(t)) * (size_t)b * (size_t)b)
#define RHS(i) (rhs + (size_t)(i) * (size_t)b * NC)

/* Whether the system is eliminated from the first row down: when the last row's motion
 * rows have no tension entry (a pinned head's), or one more than STRONG_END times its
 * constraint row's e/h (a sphere far smaller than the segment's drag can balance, near
 * depletion: its row then all but fixes the end tension, a small difference of two
 * segment tensions, which the substitution from the tail would leave to rounding; a
 * free end's weight is 6 times, an interior row's at most 2).  Small systems (n < 4)
 * always. */
int filament_sweep_from_tail(const double *blk, long n, long b)
{
    if (n < 4)
        return 1;
    const long d = b - 1;
    double own = 0.0, head = 0.0;
    const double *C = BLK(n - 1, 2);
    for (long c = 0; c < d; c++)
        own = fmax(own, fabs(C[d * b + c]));
    for (long t = 0; t < 3; t++) {
        const double *T = BLK(n - 1, t);
        for (long r = 0; r < d; r++)
            head = fmax(head, fabs(T[r * b + d]));
    }
    return head == 0.0 || head > STRONG_END * own;
}

/* Replace the blocks in slots s0, s1 of row i (-1: none; their first xcols columns, the
 * others being zero) and its right-hand side by C^-1 times them, C the diagonal block.  Returns a relative measure of the smaller of
 * det A and sigma (0: singular) and stores |sigma| in *sig. */
INLINE double normalize_row(double *restrict blk, double *restrict rhs, long i, long ncol,
                            long s0, long s1, long xcols, const long b, double *sig)
{
    const long d = b - 1;
    const double *C = BLK(i, 2);
    double i00, i01, i02 = 0.0, i10, i11, i12 = 0.0, i20 = 0.0, i21 = 0.0, i22 = 0.0;
    double rel;
    if (d == 2) {
        const double a00 = C[0], a01 = C[1], a10 = C[b], a11 = C[b + 1];
        const double det = a00 * a11 - a01 * a10;
        const double big = fmax(fmax(fabs(a00), fabs(a01)), fmax(fabs(a10), fabs(a11)));
        rel = big > 0.0 ? fabs(det) / (big * big) : 0.0;
        if (rel == 0.0 || rel != rel)
            return 0.0;
        const double idet = 1.0 / det;
        i00 = a11 * idet;
        i01 = -a01 * idet;
        i10 = -a10 * idet;
        i11 = a00 * idet;
    } else {
        const double a00 = C[0], a01 = C[1], a02 = C[2];
        const double a10 = C[b], a11 = C[b + 1], a12 = C[b + 2];
        const double a20 = C[2 * b], a21 = C[2 * b + 1], a22 = C[2 * b + 2];
        const double c00 = a11 * a22 - a12 * a21;
        const double c01 = a02 * a21 - a01 * a22;
        const double c02 = a01 * a12 - a02 * a11;
        const double det = a00 * c00 + a10 * c01 + a20 * c02;
        double big = fmax(fmax(fabs(a00), fabs(a11)), fmax(fabs(a22), fabs(a01)));
        big = fmax(big, fmax(fmax(fabs(a02), fabs(a10)), fmax(fabs(a12), fabs(a20))));
        big = fmax(big, fabs(a21));
        rel = big > 0.0 ? fabs(det) / (big * big * big) : 0.0;
        if (rel == 0.0 || rel != rel)
            return 0.0;
        const double idet = 1.0 / det;
        i00 = c00 * idet;
        i01 = c01 * idet;
        i02 = c02 * idet;
        i10 = (a12 * a20 - a10 * a22) * idet;
        i11 = (a00 * a22 - a02 * a20) * idet;
        i12 = (a02 * a10 - a00 * a12) * idet;
        i20 = (a10 * a21 - a11 * a20) * idet;
        i21 = (a01 * a20 - a00 * a21) * idet;
        i22 = (a00 * a11 - a01 * a10) * idet;
    }
    const double g0 = C[d], g1 = C[b + d], g2 = d == 3 ? C[2 * b + d] : 0.0;
    const double k0 = C[d * b], k1 = C[d * b + 1], k2 = d == 3 ? C[d * b + 2] : 0.0;
    const double s = C[d * b + d];
    const double w0 = i00 * g0 + i01 * g1 + i02 * g2;
    const double w1 = i10 * g0 + i11 * g1 + i12 * g2;
    const double w2 = i20 * g0 + i21 * g1 + i22 * g2;
    const double v0 = k0 * i00 + k1 * i10 + k2 * i20;
    const double v1 = k0 * i01 + k1 * i11 + k2 * i21;
    const double v2 = k0 * i02 + k1 * i12 + k2 * i22;
    const double sigma = s - (k0 * w0 + k1 * w1 + k2 * w2);
    const double scale = fabs(s) + fabs(k0 * w0) + fabs(k1 * w1) + fabs(k2 * w2);
    const double srel = scale > 0.0 ? fabs(sigma) / scale : 0.0;
    if (srel == 0.0 || srel != srel)
        return 0.0;
    const double isg = 1.0 / sigma;
    /* Y = C^-1 X column by column: y_b = (x_b - v.x_t) / sigma, y_t = A^-1 x_t - w y_b */
    for (int u = 0; u < 2; u++) {
        const long t = u == 0 ? s0 : s1;
        if (t < 0)
            continue;
        double *Xp = BLK(i, t), X[16];
        for (long r = 0; r < b; r++)
            for (long c = 0; c < xcols; c++)
                X[r * b + c] = Xp[r * b + c];
        for (long c = 0; c < xcols; c++) {
            const double x0 = X[c], x1 = X[b + c], x2 = d == 3 ? X[2 * b + c] : 0.0;
            const double yb = (X[d * b + c] - (v0 * x0 + v1 * x1 + v2 * x2)) * isg;
            X[c] = i00 * x0 + i01 * x1 + i02 * x2 - w0 * yb;
            X[b + c] = i10 * x0 + i11 * x1 + i12 * x2 - w1 * yb;
            if (d == 3)
                X[2 * b + c] = i20 * x0 + i21 * x1 + i22 * x2 - w2 * yb;
            X[d * b + c] = yb;
        }
        for (long r = 0; r < b; r++)
            for (long c = 0; c < xcols; c++)
                Xp[r * b + c] = X[r * b + c];
    }
    double *Rp = RHS(i), R[12];
    for (long r = 0; r < b; r++)
        for (long c = 0; c < ncol; c++)
            R[r * NC + c] = Rp[r * NC + c];
    for (long c = 0; c < ncol; c++) {
        const double x0 = R[c], x1 = R[NC + c], x2 = d == 3 ? R[2 * NC + c] : 0.0;
        const double yb = (R[d * NC + c] - (v0 * x0 + v1 * x1 + v2 * x2)) * isg;
        R[c] = i00 * x0 + i01 * x1 + i02 * x2 - w0 * yb;
        R[NC + c] = i10 * x0 + i11 * x1 + i12 * x2 - w1 * yb;
        if (d == 3)
            R[2 * NC + c] = i20 * x0 + i21 * x1 + i22 * x2 - w2 * yb;
        R[d * NC + c] = yb;
    }
    for (long r = 0; r < b; r++)
        for (long c = 0; c < ncol; c++)
            Rp[r * NC + c] = R[r * NC + c];
    *sig = fabs(sigma);
    return fmin(rel, srel);
}

/* The small dense operations on blocks work on local copies: the blocks of one array
 * may alias each other as far as the compiler knows, so each operation loads its
 * operands once into locals (registers, the sizes being constants) and stores its
 * result once.
 *
 * T -= A F over rows r < m and columns c < nc of T and the inner index k < kk (the
 * entries outside are known zeros of A or F, or of no use), with the row strides ts,
 * as, fs of T, A and F: b for a block, NC for right-hand sides.  Only those entries are
 * loaded, all of them before any is stored. */
INLINE void dense_update(double *T, long ts, const double *A, long as, const double *F, long fs,
                         long m, long kk, long nc)
{
    double a[16], f[16], t[16];
    for (long r = 0; r < m; r++)
        for (long k = 0; k < kk; k++)
            a[r * as + k] = A[r * as + k];
    for (long k = 0; k < kk; k++)
        for (long c = 0; c < nc; c++)
            f[k * fs + c] = F[k * fs + c];
    for (long r = 0; r < m; r++)
        for (long c = 0; c < nc; c++)
            t[r * ts + c] = T[r * ts + c];
    for (long r = 0; r < m; r++)
        for (long k = 0; k < kk; k++)
            for (long c = 0; c < nc; c++)
                t[r * ts + c] -= a[r * as + k] * f[k * fs + c];
    for (long r = 0; r < m; r++)
        for (long c = 0; c < nc; c++)
            T[r * ts + c] = t[r * ts + c];
}

/* T -= A F for b x b blocks (see dense_update) */
INLINE void block_update(double *T, const double *A, const double *F, long m, long kk, long nc,
                         const long b)
{
    dense_update(T, b, A, b, F, b, m, kk, nc);
}

/* R -= A S for the right-hand sides (rows r < m, k < kk, ncol columns) */
INLINE void rhs_update(double *R, const double *A, const double *S, long m, long kk, long ncol,
                       const long b)
{
    dense_update(R, NC, A, b, S, NC, m, kk, ncol);
}

/* R -= A X, each entry's products summed first (rows r < b, columns c < nc of A) */
INLINE void rhs_subtract_product(double *R, const double *A, const double *X, long nc, long ncol,
                                 const long b)
{
    double a[16], xv[12], rv[12];
    for (long r = 0; r < b; r++)
        for (long c = 0; c < nc; c++)
            a[r * b + c] = A[r * b + c];
    for (long c = 0; c < nc; c++)
        for (long q = 0; q < ncol; q++)
            xv[c * NC + q] = X[c * NC + q];
    for (long r = 0; r < b; r++)
        for (long q = 0; q < ncol; q++)
            rv[r * NC + q] = R[r * NC + q];
    for (long r = 0; r < b; r++)
        for (long q = 0; q < ncol; q++) {
            double acc = 0.0;
            for (long c = 0; c < nc; c++)
                acc += a[r * b + c] * xv[c * NC + q];
            rv[r * NC + q] -= acc;
        }
    for (long r = 0; r < b; r++)
        for (long q = 0; q < ncol; q++)
            R[r * NC + q] = rv[r * NC + q];
}

/* Row i -= blk[i][t] x (the finished row src): zeroes block t of row i.  The blocks of
 * src in slots from0, from1 land on row i's slots to0, to1. */
INLINE void subtract_row(double *restrict blk, double *restrict rhs, long i, long t, long src,
                         long from0, long to0, long from1, long to1, long ncol, const long b)
{
    const double *A = BLK(i, t);
    block_update(BLK(i, to0), A, BLK(src, from0), b, b, b, b);
    block_update(BLK(i, to1), A, BLK(src, from1), b, b, b, b);
    rhs_update(RHS(i), A, RHS(src), b, b, ncol, b);
}

/* x_i = y_i - L1 x_(i-1) - L2 x_(i-2), over the first nc columns of L (the others zero) */
INLINE void substitute_row(const double *restrict blk, double *restrict rhs, long i, long ncol,
                           long nc, const long b)
{
    for (int u = 0; u < 2; u++) {
        const long j = i - 1 - u;
        if (j < 0)
            break;
        rhs_subtract_product(RHS(i), BLK(i, 1 - u), RHS(j), nc, ncol, b);
    }
}

/* Row i -= blk[i][t_from] x (normalized row src = [I, U1, U2]), which zeroes that block;
 * src's U blocks land on row i's blocks t_from+1 .. t_from+upper.  Only the leading
 * m x m part of the eliminated block may be nonzero (m = d for the block two to the
 * left: motion rows on positions; elimination never fills it). */
INLINE void eliminate_down(double *restrict blk, double *restrict rhs, long i, long src,
                           long t_from, long m, long ncol, long upper, const long b)
{
    const double *A = BLK(i, t_from);
    for (long u = 0; u < upper; u++) {
        const long t = t_from + 1 + u;
        if (t > 4)
            break;
        /* U2 (u = 1) has no tension column except in row 0 (the tail's end row reaches
         * the second segment): two blocks to the right is the tension of a segment the
         * row's node does not touch */
        block_update(BLK(i, t), A, BLK(src, 3 + u), m, m, (u == 0 || src == 0) ? b : b - 1, b);
    }
    rhs_update(RHS(i), A, RHS(src), m, m, ncol, b);
}

/* x_i = y_i - U1 x_(i+1) - U2 x_(i+2) */
INLINE void backsubstitute_row(const double *restrict blk, double *restrict rhs, long i, long n,
                               long ncol, long upper, const long b)
{
    for (long u = 0; u < upper; u++) {
        const long j = i + 1 + u;
        if (j >= n)
            break;
        rhs_subtract_product(RHS(i), BLK(i, 3 + u), RHS(j), (u == 0 || i == 0) ? b : b - 1,
                             ncol, b);
    }
}

/* Row i of rows 2 .. n-4 from the last row up, where the rows are alike (the head's
 * end tension out of reach; the tail's row, which reaches two blocks to the right, read
 * by none of them): its constraint row has nothing to the right, so it is never
 * updated; the finished rows' [L2, L1] have no tension column; the block two to the
 * right holds positions only (and is zero without bending).  The general row's
 * arithmetic without the products of those zeros. */
INLINE double interior_row_upward(double *restrict blk, double *restrict rhs, long i, long ncol,
                                  long bend, const long b, double *sig)
{
    const long d = b - 1;
    if (bend) {
        const double *A = BLK(i, 4);
        block_update(BLK(i, 2), A, BLK(i + 2, 0), d, d, d, b);
        block_update(BLK(i, 3), A, BLK(i + 2, 1), d, d, d, b);
        rhs_update(RHS(i), A, RHS(i + 2), d, d, ncol, b);
    }
    const double *A = BLK(i, 3);
    block_update(BLK(i, 1), A, BLK(i + 1, 0), d, b, d, b);
    block_update(BLK(i, 2), A, BLK(i + 1, 1), d, b, d, b);
    rhs_update(RHS(i), A, RHS(i + 1), d, b, ncol, b);
    return normalize_row(blk, rhs, i, ncol, 0, 1, d, b, sig);
}

/* From the last row up: [L2, L1, I | y], then substitution from the first row down. */
INLINE double solve_upward(double *restrict blk, double *restrict rhs, long n, long ncol,
                           long lower, long upper, long alike, const struct step_rows *g,
                           const long b)
{
    double smallest = INFINITY, sig_ref = 0.0, sig = 0.0;
    const long first = alike ? 2 : n, last = n - 4;
    for (long i = n - 1; i >= 0; i--) {
        double p;
        if (g != NULL && 0 < i && i < n - 1) {   /* the row, just before it is eliminated */
            motion_row(blk, rhs, i, n, b - 1, g);
            constraint_row(blk, rhs, i, b - 1, g);
        }
        if (first <= i && i <= last) {
            p = interior_row_upward(blk, rhs, i, ncol, lower == 2, b, &sig);
        } else {
            /* row i + 2 first (its [L2, L1] change row i's block to the right), then i + 1 */
            if (upper == 2 && i + 2 < n)
                subtract_row(blk, rhs, i, 4, i + 2, 0, 2, 1, 3, ncol, b);
            if (i + 1 < n)
                subtract_row(blk, rhs, i, 3, i + 1, 0, 1, 1, 2, ncol, b);
            p = normalize_row(blk, rhs, i, ncol, 0, 1, b, b, &sig);
        }
        if (p == 0.0)
            return 0.0;
        /* a Schur complement that is rounding against those of the rows before it: the
         * system is singular (row 0's is the dummy tension's, 1; the head's has the scale
         * of its end condition, a small sphere's large mobility) */
        if (0 < i && i < n - 1) {
            if (sig < SINGULAR * sig_ref)
                return 0.0;
            sig_ref = fmax(sig_ref, sig);
        }
        smallest = fmin(smallest, p);
    }
    for (long i = 1; i < n; i++)
        substitute_row(blk, rhs, i, ncol, (first <= i && i <= last) ? b - 1 : b, b);
    return smallest;
}

/* From the first row down: [I, U1, U2 | y], then back substitution from the last row. */
INLINE double solve_downward(double *restrict blk, double *restrict rhs, long n, long ncol,
                             long lower, long upper, const struct step_rows *g, const long b)
{
    double smallest = INFINITY, sig_ref = 0.0, sig = 0.0;
    for (long i = 0; i < n; i++) {
        if (g != NULL && 0 < i && i < n - 1) {   /* the row, just before it is eliminated */
            motion_row(blk, rhs, i, n, b - 1, g);
            constraint_row(blk, rhs, i, b - 1, g);
        }
        if (lower == 2 && i >= 2)
            eliminate_down(blk, rhs, i, i - 2, 0, b - 1, ncol, upper, b);
        if (i >= 1)
            eliminate_down(blk, rhs, i, i - 1, 1, b, ncol, upper, b);
        const double p = normalize_row(blk, rhs, i, ncol, i + 1 < n ? 3 : -1,
                                       (upper == 2 && i + 2 < n) ? 4 : -1, b, b, &sig);
        if (p == 0.0)
            return 0.0;
        /* a straight thread whose ends fix its length leaves an exact zero here, which
         * fused multiply-adds turn into a residue of rounding (row 0's is the dummy
         * tension's, 1) */
        if (sig < SINGULAR * sig_ref)
            return 0.0;
        if (i > 0)
            sig_ref = fmax(sig_ref, sig);
        smallest = fmin(smallest, p);
    }
    for (long i = n - 2; i >= 0; i--)
        backsubstitute_row(blk, rhs, i, n, ncol, upper, b);
    return smallest;
}

/* One solver per block size and number of right-hand sides, each with its sizes as
 * constants (so that the local copies of blocks and right-hand sides live in registers).
 * g: the step's rows to build in the sweep (NULL: the system is assembled). */
#define DEFINE_SOLVER(B, NCOL)                                                              \
    SOLVER double solve_b##B##_c##NCOL(double *restrict blk, double *restrict rhs, long n,   \
                                       long lower, long upper, long alike,                   \
                                       const struct step_rows *g)                            \
    {                                                                                       \
        if (g != NULL) {   /* the end blocks' constraint rows: the sweep's direction reads */ \
            constraint_row(blk, rhs, 0, B - 1, g);                                          \
            constraint_row(blk, rhs, n - 1, B - 1, g);                                      \
        }                                                                                   \
        if (filament_sweep_from_tail(blk, n, B))                                            \
            return solve_downward(blk, rhs, n, NCOL, lower, upper, g, B);                   \
        return solve_upward(blk, rhs, n, NCOL, lower, upper, alike, g, B);                  \
    }
DEFINE_SOLVER(3, 1)
DEFINE_SOLVER(3, 2)
DEFINE_SOLVER(3, 3)
DEFINE_SOLVER(4, 1)
DEFINE_SOLVER(4, 2)
DEFINE_SOLVER(4, 3)

static double solve(double *blk, double *rhs, long n, long b, long ncol, long lower, long upper,
                    long alike, const struct step_rows *g)
{
    if (b == 3)
        return ncol == 1 ? solve_b3_c1(blk, rhs, n, lower, upper, alike, g)
             : ncol == 2 ? solve_b3_c2(blk, rhs, n, lower, upper, alike, g)
                         : solve_b3_c3(blk, rhs, n, lower, upper, alike, g);
    if (b == 4)
        return ncol == 1 ? solve_b4_c1(blk, rhs, n, lower, upper, alike, g)
             : ncol == 2 ? solve_b4_c2(blk, rhs, n, lower, upper, alike, g)
                         : solve_b4_c3(blk, rhs, n, lower, upper, alike, g);
    return -1.0;
}

/* Solve the block-banded system in place (see the top of this file); lower / upper are
 * the bandwidths in blocks below and above the diagonal (1 or 2 each; elimination never
 * widens the band).  Rows 2 .. n-4 are taken to have the step's structure (see
 * interior_row_upward) where the interior rows reach `lower` blocks to either side:
 * always in the step's system, whose first row alone reaches two blocks to the right
 * without bending; in general where lower == upper.  Returns a relative measure of the
 * smallest pivot met; 0 when the system is singular (rhs is then garbage), -1 for a
 * block size other than 3 or 4. */
double filament_block_solve(double *blk, double *rhs, long n, long b, long ncol, long lower,
                            long upper, long alike)
{
    return solve(blk, rhs, n, b, ncol, lower, upper, alike, NULL);
}

/* The step's system: its end rows (rows 0 .. d-1 of blocks 0 and n-1) are in blk / rhs;
 * the interior nodes' motion rows and every block's constraint row are built here, each
 * just before the sweep reaches it (rows.h), then the system is solved as
 * filament_block_solve's with the step's structure.  The bandwidth is 2 with bending
 * (q > 0), else 1, on either side of the interior rows; the first row reaches two blocks
 * to the right either way.  swap: the head's peel-speed column is solved in slot 1. */
double filament_step_solve(double *blk, double *rhs, long n, long d, long ncol,
                           const double *seg, const double *tang, const double *stiff,
                           const double *wstar, const double *sigma, const double *hist,
                           const double *u3, double c0, double q, double iso, double anis,
                           double h, double h_c, double h_t, double h_h, long swap)
{
    const struct step_rows g = {seg, tang, stiff, wstar, sigma, hist, u3, c0, q, iso, anis,
                                h, h_c, h_t, h_h, swap};
    return solve(blk, rhs, n, d + 1, ncol, q > 0.0 ? 2 : 1, 2, 1, &g);
}

/* The rows filament_step_solve builds, written into blk / rhs without solving (for tests
 * and profiles: the assembled system). */
void filament_step_rows(double *blk, double *rhs, long n, long d, const double *seg,
                        const double *tang, const double *stiff, const double *wstar,
                        const double *sigma, const double *hist, const double *u3, double c0,
                        double q, double iso, double anis, double h, double h_c, double h_t,
                        double h_h, long swap)
{
    const struct step_rows g = {seg, tang, stiff, wstar, sigma, hist, u3, c0, q, iso, anis,
                                h, h_c, h_t, h_h, swap};
    for (long i = 0; i < n; i++) {
        if (0 < i && i < n - 1) {
            if (d == 2)
                motion_row(blk, rhs, i, n, 2, &g);
            else
                motion_row(blk, rhs, i, n, 3, &g);
        }
        if (d == 2)
            constraint_row(blk, rhs, i, 2, &g);
        else
            constraint_row(blk, rhs, i, 3, &g);
    }
}

/* D4 at node i with the end conditions' ghost nodes (rows.h), for the numba kernels that
 * need the bending force on its own (the nonlocal operator's force density). */
void filament_bending_stencil_at(long i, long n, double *c4)
{
    bending_stencil(i, n, c4);
}
