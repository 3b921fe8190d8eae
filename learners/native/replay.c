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
#include <stddef.h>
#include <stdint.h>

#if !defined(NA) || !defined(ND) || !defined(POINTS) || !defined(NF) || !defined(PMAX) || !defined(PLAST)
#error "compile with -DNA -DND -DPOINTS -DNF -DPMAX -DPLAST"
#endif
#define NREST (NF / PLAST)
#ifndef STRIDE
#define STRIDE PLAST
#endif
/* theta rows and phi are laid out (NREST, STRIDE): the last axis zero-padded to STRIDE >= PLAST when that
 * gives whole vectors (11 -> 12 for the pendulum), so phi is stored and read back in the same aligned pieces */
#define NFS (NREST * STRIDE)
#define NV ((PMAX + 3) / 4) /* vectors of 4 doubles per axis */

typedef double v4d __attribute__((vector_size(32)));

static const int P[ND] = {POINTS};

typedef struct {
    const double *x, *x_next, *r;
    const int64_t *u_index, *u_next_index;
    const uint8_t *terminal;
    const double *low, *spacing, *kappa;
    double alpha, gamma;
    int sarsa;
    double table[ND][PMAX * NV * 4]; /* [a][i0][i] = exp(-kappa_a (i - i0)^2), 0 beyond P[a]: filled here */
} replay_data;

static void fill_table(replay_data *d) {
    for (int a = 0; a < ND; a++)
        for (int i0 = 0; i0 < PMAX; i0++)
            for (int i = 0; i < NV * 4; i++) {
                double m = (double)(i - i0);
                d->table[a][i0 * NV * 4 + i] = i < P[a] ? exp(-d->kappa[a] * m * m) : 0.0;
            }
}

/* Unnormalised Gaussians of one axis, g_i = exp(-kappa (z - i)^2) up to a factor common to all i (which the
 * normalisation removes). With i0 the nearest centre and d = z - i0 in [-1/2, 1/2]:
 *     g_i  ∝  R^i · exp(-kappa (i - i0)^2),   R = exp(2 kappa d),
 * so one exponential per axis, the powers of R as vectors (R^0..3, then times R^4), and the second factor a
 * row of a table made once per stage. Everything stays in vector registers: no scalar stores that vector
 * loads would then have to wait for (the store-forwarding stalls an element-wise version runs into), and no
 * branch on the data (random replay would mispredict it). Lanes beyond the axis' points are zero. */
static inline double axis_gaussians(double xd, double low, double spacing, int p, double kappa,
                                    const double *restrict table, v4d *restrict out) {
    double z = (xd - low) / spacing;
    int i0 = (int)floor(z + 0.5);
    i0 = i0 < 0 ? 0 : (i0 > p - 1 ? p - 1 : i0);
    double r = exp(2.0 * kappa * (z - i0));
    double r2 = r * r;
    double r4 = r2 * r2;
    v4d powers = {1.0, r, r2, r2 * r};
    v4d total = {0.0, 0.0, 0.0, 0.0};
    const double *row = table + i0 * NV * 4;
    for (int v = 0; v < NV; v++) {
        v4d t;
        __builtin_memcpy(&t, row + 4 * v, 32);
        out[v] = powers * t;
        total += out[v];
        powers *= r4;
    }
    return (total[0] + total[1]) + (total[2] + total[3]);
}

/* Every axis' Gaussians of x into f; returns the product of their normalisers. */
static inline double all_axes(const replay_data *d, const double *x, v4d f[ND][NV]) {
    double norm = 1.0;
    for (int a = 0; a < ND; a++)
        norm *= axis_gaussians(x[a], d->low[a], d->spacing[a], P[a], d->kappa[a], d->table[a], f[a]);
    return norm;
}

/* The outer product of all axes but the last, scaled by 1 / (product of the axis normalisers): the
 * normalisers are separable, so phi = w (x) last exactly, first axis slowest. Built axis by axis into a
 * fresh buffer (in place, every store would wait on a load it may alias). */
static inline void rest_weights(const v4d f[ND][NV], double scale, double *restrict w) {
    double tmp[NREST];
    double *cur = ND % 2 ? w : tmp, *next = ND % 2 ? tmp : w;
    cur[0] = scale;
    int size = 1;
    for (int a = 0; a < ND - 1; a++) {
        const double *fa = (const double *)f[a];
        for (int j = 0; j < size; j++)
            for (int i = 0; i < P[a]; i++) next[j * P[a] + i] = cur[j] * fa[i];
        size *= P[a];
        double *swap = cur;
        cur = next;
        next = swap;
    }
}

#if STRIDE % 4 == 0
/* Rows of whole vectors: phi is never formed. theta_u^T phi = sum_j w_j (theta_u[j, :] . last), computed as
 * (sum_j w_j theta_u[j, :]) . last, and the update adds (alpha delta w_j) last to each row: the same
 * multiply-adds as dense dot products, without writing and re-reading the 132 (or so) products. */
#define NVS (STRIDE / 4)
typedef struct {
    double w[NREST];
    v4d last[NVS];
} fvec;

static inline void features(const replay_data *d, const double *x, fvec *restrict out) {
    v4d f[ND][NV];
    double norm = all_axes(d, x, f);
    rest_weights(f, 1.0 / norm, out->w);
    for (int v = 0; v < NVS; v++) out->last[v] = f[ND - 1][v];
}

static inline double q_value(const double *restrict th, const fvec *restrict phi) {
    v4d even[NVS], odd[NVS];
    for (int v = 0; v < NVS; v++) even[v] = odd[v] = (v4d){0.0, 0.0, 0.0, 0.0};
    int j = 0;
    for (; j + 2 <= NREST; j += 2) /* two sets of accumulators: half the FMA-latency chain */
        for (int v = 0; v < NVS; v++) {
            v4d a, b;
            __builtin_memcpy(&a, th + j * STRIDE + 4 * v, 32);
            __builtin_memcpy(&b, th + (j + 1) * STRIDE + 4 * v, 32);
            even[v] += phi->w[j] * a;
            odd[v] += phi->w[j + 1] * b;
        }
    for (; j < NREST; j++)
        for (int v = 0; v < NVS; v++) {
            v4d a;
            __builtin_memcpy(&a, th + j * STRIDE + 4 * v, 32);
            even[v] += phi->w[j] * a;
        }
    v4d sum = {0.0, 0.0, 0.0, 0.0};
    for (int v = 0; v < NVS; v++) sum += (even[v] + odd[v]) * phi->last[v];
    return (sum[0] + sum[1]) + (sum[2] + sum[3]);
}

static inline void add_scaled(double *restrict th, double step, const fvec *restrict phi) {
    for (int j = 0; j < NREST; j++) {
        double c = step * phi->w[j];
        for (int v = 0; v < NVS; v++) {
            v4d a;
            __builtin_memcpy(&a, th + j * STRIDE + 4 * v, 32);
            a += c * phi->last[v];
            __builtin_memcpy(th + j * STRIDE + 4 * v, &a, 32);
        }
    }
}
#else
/* Rows that are not whole vectors (the manipulator's 5): phi formed densely, dot products over it. */
typedef struct {
    double phi[NFS] __attribute__((aligned(32)));
} fvec;

static inline void features(const replay_data *d, const double *x, fvec *restrict out) {
    v4d f[ND][NV];
    double norm = all_axes(d, x, f);
    double w[NREST];
    rest_weights(f, 1.0 / norm, w);
    const double *last = (const double *)f[ND - 1]; /* zero beyond PLAST */
    for (int j = 0; j < NREST; j++)
        for (int k = 0; k < STRIDE; k++) out->phi[j * STRIDE + k] = w[j] * last[k];
}

/* Four independent vector accumulators: one would make the loop wait on the FMA latency, not throughput. */
static inline double q_value(const double *restrict a, const fvec *restrict phi) {
    const double *b = phi->phi;
    v4d s0 = {0.0, 0.0, 0.0, 0.0}, s1 = s0, s2 = s0, s3 = s0;
    int j = 0;
    for (; j + 16 <= NFS; j += 16) {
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
    for (; j < NFS; j++) total += a[j] * b[j];
    return total;
}

static inline void add_scaled(double *restrict th, double step, const fvec *restrict phi) {
    for (int j = 0; j < NFS; j++) th[j] += step * phi->phi[j];
}
#endif

/* The temporal difference of eq. (9) on sample s, given phi(x_s) and phi(x'_s) (NULL when s is terminal). */
static inline double temporal_difference(const double *restrict theta, int64_t s, const replay_data *d,
                                         const fvec *restrict phi_next, const fvec *restrict phi_now) {
    double target = d->r[s];
    if (phi_next != NULL) {
        if (d->sarsa) {
            target += d->gamma * q_value(theta + d->u_next_index[s] * NFS, phi_next);
        } else {
            double best = q_value(theta, phi_next);
            for (int a = 1; a < NA; a++) {
                double q = q_value(theta + a * NFS, phi_next);
                if (q > best) best = q;
            }
            target += d->gamma * best;
        }
    }
    return target - q_value(theta + d->u_index[s] * NFS, phi_now);
}

/* One update of eq. (9) on sample s with step size alpha; returns delta. */
static inline double update_step(double *restrict theta, int64_t s, const replay_data *d,
                                 const fvec *restrict phi_next, const fvec *restrict phi_now, double alpha) {
    double delta = temporal_difference(theta, s, d, phi_next, phi_now);
    add_scaled(theta + d->u_index[s] * NFS, alpha * delta, phi_now);
    return delta;
}

static inline double update(double *restrict theta, int64_t s, const replay_data *d, const fvec *restrict phi_next,
                            const fvec *restrict phi_now) {
    return update_step(theta, s, d, phi_next, phi_now, d->alpha);
}

/* Along a trajectory x_{s+1} is x'_s (the same stored bits): then phi(x'_s) is phi(x_{s+1}). */
static inline int64_t successor(const replay_data *d, int64_t s, int64_t n_samples) {
    if (d->terminal[s] || s + 1 >= n_samples) return -1;
    return __builtin_memcmp(d->x_next + s * ND, d->x + (s + 1) * ND, ND * sizeof(double)) == 0 ? s + 1 : -1;
}

/* How many updates ahead random replay asks for its data: enough to hide a trip to memory. */
#define PREFETCH 16

static inline void prefetch_fvec(const fvec *f) {
    for (size_t line = 0; line < sizeof(fvec); line += 64) __builtin_prefetch((const char *)f + line);
}

/* Size of one feature vector in doubles, for callers that allocate a cache. */
int64_t erlab_fvec_doubles(void) { return (int64_t)(sizeof(fvec) / sizeof(double)); }

/* phi(x_s) of every stored state into cache[s], and next[s] = the sample whose state is x'_s (or -1):
 * built once per stage, so random replay reads features instead of forming two per update. */
void erlab_build_cache(int64_t n, replay_data *d, fvec *cache, int64_t *next) {
    fill_table(d);
    for (int64_t s = 0; s < n; s++) {
        features(d, d->x + s * ND, &cache[s]);
        next[s] = successor(d, s, n);
    }
}

/* Algorithm 2: one update per entry of order. Returns the sum of |delta|. With a cache (erlab_build_cache)
 * the features are read, else formed. */
double erlab_replay_samples(double *theta, const int64_t *order, int64_t n, replay_data *d, const fvec *cache,
                            const int64_t *next) {
    fill_table(d);
    fvec own_next, own_now;
    double total = 0.0;
    for (int64_t j = 0; j < n; j++) {
        if (j + PREFETCH < n) {
            int64_t ahead = order[j + PREFETCH];
            if (cache != NULL) {
                prefetch_fvec(&cache[ahead]);
                int64_t after = next[ahead];
                if (after >= 0) prefetch_fvec(&cache[after]);
            } else {
                __builtin_prefetch(d->x + ahead * ND);
                __builtin_prefetch(d->x_next + ahead * ND);
            }
        }
        int64_t s = order[j];
        const fvec *now = &own_now, *after = NULL;
        if (cache != NULL) {
            now = &cache[s];
        } else {
            features(d, d->x + s * ND, &own_now);
        }
        if (!d->terminal[s]) {
            if (cache != NULL && next[s] >= 0) {
                after = &cache[next[s]];
            } else {
                features(d, d->x_next + s * ND, &own_next);
                after = &own_next;
            }
        }
        total += fabs(update(theta, s, d, after, now));
    }
    return total;
}

/* Algorithm 3: each trajectory of traj_order in causal order, or from its last sample to its first
 * (backward). Returns the sum of |delta|. Without a cache, phi(x'_s), formed for the target of update s,
 * serves as phi(x_{s+1}) of update s + 1 (backward: phi(x_s) of update s serves as phi(x'_{s-1}) of update
 * s - 1): one feature vector per update instead of two, with the same result. */
double erlab_replay_trajectories(double *theta, const int64_t *traj_order, int64_t n, const int64_t *start,
                                 const int64_t *length, replay_data *d, const fvec *cache, const int64_t *next,
                                 int backward) {
    fill_table(d);
    fvec buf_a, buf_b;
    double total = 0.0;
    for (int64_t j = 0; j < n; j++) {
        int64_t t = traj_order[j], first = start[t], end = start[t] + length[t];
        if (cache != NULL) {
            for (int64_t i = first; i < end; i++) {
                int64_t s = backward ? first + end - 1 - i : i;
                const fvec *after = NULL;
                if (!d->terminal[s]) {
                    if (next[s] >= 0) {
                        after = &cache[next[s]];
                    } else {
                        features(d, d->x_next + s * ND, &buf_b);
                        after = &buf_b;
                    }
                }
                total += fabs(update(theta, s, d, after, &cache[s]));
            }
            continue;
        }
        if (backward) {
            /* phi(x_s) of this update is phi(x'_{s-1}) of the next one when the samples chain */
            fvec *now = &buf_a, *spare = &buf_b;
            int have_next = 0;
            for (int64_t s = end - 1; s >= first; s--) {
                const fvec *after = NULL;
                if (!d->terminal[s]) {
                    if (!have_next) features(d, d->x_next + s * ND, spare);
                    after = spare;
                }
                features(d, d->x + s * ND, now);
                total += fabs(update(theta, s, d, after, now));
                have_next = s - 1 >= first && successor(d, s - 1, end) == s;
                fvec *swap = spare;
                spare = now;
                now = swap;
            }
            continue;
        }
        fvec *now = &buf_a, *spare = &buf_b;
        if (first < end) features(d, d->x + first * ND, now);
        for (int64_t s = first; s < end; s++) {
            fvec *after = NULL;
            if (!d->terminal[s]) {
                features(d, d->x_next + s * ND, spare);
                after = spare;
            }
            total += fabs(update(theta, s, d, after, now));
            if (s + 1 < end) {
                if (after != NULL && successor(d, s, end) == s + 1) {
                    spare = now;
                    now = after;
                } else {
                    features(d, d->x + (s + 1) * ND, now);
                }
            }
        }
    }
    return total;
}

/* Prioritized replay: the sum and min trees of learners._replay (leaves from cap, root at 1). */
static inline void set_priority(double *sums, double *mins, int64_t cap, int64_t s, double value) {
    int64_t i = cap + s;
    sums[i] = mins[i] = value;
    for (i /= 2; i >= 1; i /= 2) {
        sums[i] = sums[2 * i] + sums[2 * i + 1];
        mins[i] = mins[2 * i] < mins[2 * i + 1] ? mins[2 * i] : mins[2 * i + 1];
    }
}

static inline int64_t draw(const double *sums, int64_t cap, double u) {
    double target = u * sums[1];
    int64_t i = 1;
    while (i < cap) {
        int64_t left = 2 * i;
        if (target < sums[left] || sums[left + 1] <= 0.0) {
            i = left;
        } else {
            target -= sums[left];
            i = left + 1;
        }
    }
    return i - cap;
}

static inline const fvec *features_of(const replay_data *d, const double *x, const fvec *cache, int64_t s,
                                      fvec *own) {
    if (cache != NULL) return &cache[s];
    features(d, x, own);
    return own;
}

/* The features of x'_s: the cached successor's, or formed. NULL when s is terminal. */
static inline const fvec *next_features(const replay_data *d, int64_t s, const fvec *cache, const int64_t *next,
                                        fvec *own) {
    if (d->terminal[s]) return NULL;
    if (cache != NULL && next[s] >= 0) return &cache[next[s]];
    features(d, d->x_next + s * ND, own);
    return own;
}

/* Prioritized replay with importance correction and, with sweep, the predecessor update: the same as
 * learners._replay.replay_prioritized (its docstring has the rule). Returns the sum of |delta|. */
double erlab_replay_prioritized(double *theta, const double *draws, int64_t n, double *sums, double *mins,
                                int64_t cap, int64_t n_samples, replay_data *d, const fvec *cache,
                                const int64_t *next, double exponent, double correction, double floor_,
                                int sweep) {
    fill_table(d);
    fvec own_now, own_next;
    double total = 0.0;
    for (int64_t j = 0; j < n; j++) {
        int64_t s = draw(sums, cap, draws[j]);
        double weight = pow(mins[1] / sums[cap + s], correction);
        const fvec *now = features_of(d, d->x + s * ND, cache, s, &own_now);
        const fvec *after = next_features(d, s, cache, next, &own_next);
        double delta = update_step(theta, s, d, after, now, d->alpha * weight);
        total += fabs(delta);
        set_priority(sums, mins, cap, s, pow(fabs(delta) + floor_, exponent));
        if (sweep && s > 0 && successor(d, s - 1, n_samples) == s) {
            /* x'_{s-1} is x_s: its features are still in now */
            const fvec *before = features_of(d, d->x + (s - 1) * ND, cache, s - 1, &own_next);
            double back = temporal_difference(theta, s - 1, d, now, before);
            set_priority(sums, mins, cap, s - 1, pow(fabs(back) + floor_, exponent));
        }
    }
    return total;
}

/* (|delta_s| + floor)^exponent of every stored sample under theta into out: a prioritized stage's start. */
void erlab_priorities(const double *theta, int64_t n, replay_data *d, const fvec *cache, const int64_t *next,
                      double exponent, double floor_, double *out) {
    fill_table(d);
    fvec own_now, own_next;
    for (int64_t s = 0; s < n; s++) {
        const fvec *now = features_of(d, d->x + s * ND, cache, s, &own_now);
        const fvec *after = next_features(d, s, cache, next, &own_next);
        out[s] = pow(fabs(temporal_difference(theta, s, d, after, now)) + floor_, exponent);
    }
}
