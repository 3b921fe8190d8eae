/* ER replay kernels (Algorithms 2 and 3 of the paper) for one fixed approximator shape.
 *
 * The sizes are compile-time constants (-DNA=3 -DND=2 -DPOINTS=11,11 -DNF=121 -DPMAX=11
 * -DPLAST=11): the dot products
 * over the NF = prod(POINTS) state features then unroll and vectorise completely, which is what makes this
 * kernel several times faster than the generic numba one (learners/_replay.py) it must equal to rounding.
 *
 * theta is the canonical (NA, NF) parameter array, row-major; features are rebuilt from the stored state with
 * one exponential per axis (the ratio recurrence of learners.rbf.axis_factors, same order of operations).
 */
#include <math.h>
#include <stdint.h>

#if !defined(NA) || !defined(ND) || !defined(POINTS) || !defined(NF) || !defined(PMAX) || !defined(PLAST)
#error "compile with -DNA -DND -DPOINTS -DNF -DPMAX -DPLAST"
#endif
#define NREST (NF / PLAST)

static const int P[ND] = {POINTS};

typedef struct {
    const double *x, *x_next, *r;
    const int64_t *u_index, *u_next_index;
    const uint8_t *terminal;
    const double *low, *spacing, *kappa;
    double alpha, gamma;
    int sarsa;
} replay_data;

/* Unnormalised Gaussians exp(-kappa (z - i)^2 + kappa (z - i0)^2) of one axis (1 at the nearest centre
 * i0), by the ratio recurrence g_{i+1}/g_i = exp(kappa (2(z - i) - 1)): one exponential per axis. Returns
 * their sum, the axis' normaliser. */
static inline double axis_gaussians(double xd, double low, double spacing, int p, double kappa, double *out) {
    double z = (xd - low) / spacing;
    int i0 = (int)floor(z + 0.5);
    if (i0 < 0) i0 = 0;
    if (i0 > p - 1) i0 = p - 1;
    double step = kappa == 1.0 ? exp(-2.0) : exp(-2.0 * kappa);
    double ratio_up = exp(kappa * (2.0 * (z - i0) - 1.0));
    double total = 1.0, g = 1.0, ratio = ratio_up;
    out[i0] = 1.0;
    for (int i = i0 + 1; i < p; i++) {
        g *= ratio;
        out[i] = g;
        total += g;
        ratio *= step;
    }
    g = 1.0;
    ratio = step / ratio_up;
    for (int i = i0 - 1; i >= 0; i--) {
        g *= ratio;
        out[i] = g;
        total += g;
        ratio *= step;
    }
    return total;
}

/* phi = f_0 (x) f_1 (x) ... (x) f_{ND-1} / (product of the axis normalisers), first axis slowest: the
 * normalisers are separable, so one scale applied to the outer product of all but the last axis is exact. */
static inline void features(const replay_data *d, const double *x, double *restrict phi) {
    double f[ND][PMAX];
    double norm = 1.0;
    for (int a = 0; a < ND; a++) norm *= axis_gaussians(x[a], d->low[a], d->spacing[a], P[a], d->kappa[a], f[a]);
    double scale = 1.0 / norm;
    double w[NREST];
    for (int j = 0; j < NREST; j++) {
        double v = scale;
        int rest = j;
        for (int a = ND - 2; a >= 0; a--) {
            v *= f[a][rest % P[a]];
            rest /= P[a];
        }
        w[j] = v;
    }
    const double *last = f[ND - 1];
    for (int j = 0; j < NREST; j++)
        for (int k = 0; k < PLAST; k++) phi[j * PLAST + k] = w[j] * last[k];
}

/* Four independent vector accumulators: one would make the loop wait on the FMA latency, not throughput. */
typedef double v4d __attribute__((vector_size(32)));

static inline double dot(const double *restrict a, const double *restrict b) {
    v4d s0 = {0.0, 0.0, 0.0, 0.0}, s1 = s0, s2 = s0, s3 = s0;
    int j = 0;
    for (; j + 16 <= NF; j += 16) {
        v4d a0, a1, a2, a3, b0, b1, b2, b3;
        __builtin_memcpy(&a0, a + j, 32);
        __builtin_memcpy(&a1, a + j + 4, 32);
        __builtin_memcpy(&a2, a + j + 8, 32);
        __builtin_memcpy(&a3, a + j + 12, 32);
        __builtin_memcpy(&b0, b + j, 32);
        __builtin_memcpy(&b1, b + j + 4, 32);
        __builtin_memcpy(&b2, b + j + 8, 32);
        __builtin_memcpy(&b3, b + j + 12, 32);
        s0 += a0 * b0;
        s1 += a1 * b1;
        s2 += a2 * b2;
        s3 += a3 * b3;
    }
    v4d s = (s0 + s1) + (s2 + s3);
    double total = (s[0] + s[1]) + (s[2] + s[3]);
    for (; j < NF; j++) total += a[j] * b[j];
    return total;
}

static inline double update(double *restrict theta, int64_t s, const replay_data *d) {
    double phi[NF];
    double target = d->r[s];
    if (!d->terminal[s]) {
        features(d, d->x_next + s * ND, phi);
        if (d->sarsa) {
            target += d->gamma * dot(theta + d->u_next_index[s] * NF, phi);
        } else {
            double best = dot(theta, phi);
            for (int a = 1; a < NA; a++) {
                double q = dot(theta + a * NF, phi);
                if (q > best) best = q;
            }
            target += d->gamma * best;
        }
    }
    features(d, d->x + s * ND, phi);
    double *restrict row = theta + d->u_index[s] * NF;
    double delta = target - dot(row, phi);
    double step = d->alpha * delta;
    for (int j = 0; j < NF; j++) row[j] += step * phi[j];
    return delta;
}

/* Algorithm 2: one update per entry of order. Returns the sum of |delta|. */
double erlab_replay_samples(double *theta, const int64_t *order, int64_t n, const replay_data *d) {
    double total = 0.0;
    for (int64_t j = 0; j < n; j++) {
        if (j + 8 < n) {
            int64_t ahead = order[j + 8];
            __builtin_prefetch(d->x + ahead * ND);
            __builtin_prefetch(d->x_next + ahead * ND);
        }
        total += fabs(update(theta, order[j], d));
    }
    return total;
}

/* Algorithm 3: each trajectory of traj_order in causal order. Returns the sum of |delta|. */
double erlab_replay_trajectories(double *theta, const int64_t *traj_order, int64_t n, const int64_t *start,
                                 const int64_t *length, const replay_data *d) {
    double total = 0.0;
    for (int64_t j = 0; j < n; j++) {
        int64_t t = traj_order[j];
        for (int64_t s = start[t]; s < start[t] + length[t]; s++) total += fabs(update(theta, s, d));
    }
    return total;
}
