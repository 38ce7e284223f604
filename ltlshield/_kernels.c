/* Compiled solver kernels of ltlshield (optional: built by `pip install` when a C compiler is
 * present; every caller keeps a numpy path, see ltlshield/solve/native.py).
 *
 * The one thing numpy and scipy cannot fuse is the max over actions inside a sweep: a
 * Gauss-Seidel backup of state p needs max_a sum_j P(p, a, j) x_j with the x_j already
 * updated in this sweep.  `max_backup` does exactly that over the product's own CSR arrays
 * (rows p * n_actions + a, no copy, no column remap), in the order the caller gives.
 * The unbounded solver (solve/policy_chain.py) uses: `greedy` (its improvement step: Q of all
 * actions, the greedy choice keeping the policy on ties, the margin, switched rows copied
 * into the chain), `copy_rows`, `chain_sweeps` / `chain_residual` (the policy's rows, without
 * a diagonal), `bfs_layers`, `almost_sure` and `backup_all` (docs/solver.md, "Compiled
 * kernels").  Every row is summed from 0.0 in entry order, as scipy's csr_matvec does, so the
 * numpy paths give the same floats.  `product_rows` builds the whole product breadth-first
 * (product.build_product), numbered and laid out as its numpy path does; `normalize_rows`
 * the point estimate of sorted counts (mdp/estimate.py) in one pass; `ranked_keys` the
 * shield table's ranked allowed lists (shield/table.py) in one pass; `reach_rows` the
 * states reachable under the allowed rows (shield/reach.py), breadth-first.
 *
 * Only the Python buffer protocol is used (no numpy C API, so no build-time numpy).  Every
 * index is checked before it is used; the loops run without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>
#include <math.h>

#include "_buffers.h"
#include "_ranked.h"


/* The sweep: for k in order, best = max_a sum_{j in row(order[k], a)} prob_j x[succ_j];
 * in place (Gauss-Seidel, out NULL): x[p] = max(x[p], best); else out[k] = best.
 * Returns max_k (best - x[p]) (x before its update), -inf for an empty order; -1 and
 * *bad set to the offending position when an index is out of range. */
#if defined(__GNUC__) || defined(__clang__)
#define PREFETCH(addr) __builtin_prefetch(addr)
#else
#define PREFETCH(addr) ((void)0)
#endif
#define AHEAD 8 /* states ahead: their row pointers two steps before, entries one step */

#define SWEEP(NAME, PTR_T, IDX_T)                                                            \
    static int NAME(const Buf *order, const int64_t *ptr, const IDX_T *succ,              \
                    const double *prob, Py_ssize_t n_actions, double *x, Py_ssize_t n,      \
                    Py_ssize_t nnz, double *out, double *top, Py_ssize_t *bad) {            \
        double worst = -INFINITY;                                                           \
        Py_ssize_t m = order->view.len / order->view.itemsize;                              \
        for (Py_ssize_t k = 0; k < m; k++) {                                                \
            if (k + 2 * AHEAD < m) {                                                        \
                int64_t f = at(order, k + 2 * AHEAD);                                           \
                if (f >= 0 && f < n) PREFETCH(ptr + f * n_actions);                             \
            }                                                                               \
            if (k + AHEAD < m) {                                                            \
                int64_t f = at(order, k + AHEAD);                                               \
                if (f >= 0 && f < n) {                                                      \
                    int64_t lo = ptr[f * n_actions], hi = ptr[(f + 1) * n_actions];         \
                    if (lo >= 0 && lo <= hi && hi <= nnz) {                                 \
                        for (int64_t e = lo; e < hi; e += 8) {                              \
                            PREFETCH(succ + e);                                             \
                        }                                                                   \
                        for (int64_t e = lo; e < hi; e += 8) {                              \
                            PREFETCH(prob + e);                                             \
                        }                                                                   \
                    }                                                                       \
                }                                                                           \
            }                                                                               \
            int64_t p = at(order, k);                                                       \
            if (p < 0 || p >= n) {                                                          \
                *bad = k;                                                                   \
                return -1;                                                                  \
            }                                                                               \
            const int64_t *r = ptr + p * n_actions;                                         \
            double best = -INFINITY;                                                        \
            for (Py_ssize_t a = 0; a < n_actions; a++) {                                    \
                int64_t lo = r[a], hi = r[a + 1];                                           \
                if (lo < 0 || hi < lo || hi > nnz) {                                        \
                    *bad = k;                                                               \
                    return -1;                                                              \
                }                                                                           \
                double s = 0.0;                                                             \
                for (int64_t j = lo; j < hi; j++) {                                         \
                    int64_t c = (int64_t)succ[j];                                           \
                    if ((uint64_t)c >= (uint64_t)n) {                                       \
                        *bad = k;                                                           \
                        return -1;                                                          \
                    }                                                                       \
                    s += prob[j] * x[c];                                                    \
                }                                                                           \
                if (s > best) best = s;                                                     \
            }                                                                               \
            double change = best - x[p];                                                    \
            if (change > worst) worst = change;                                             \
            if (out) {                                                                      \
                out[k] = best;                                                              \
            } else if (best > x[p]) {                                                       \
                x[p] = best;                                                                \
            }                                                                               \
        }                                                                                   \
        *top = worst;                                                                       \
        return 0;                                                                           \
    }

SWEEP(sweep32, int64_t, int32_t)
SWEEP(sweep64, int64_t, int64_t)

static const char max_backup_doc[] =
    "max_backup(order, row_ptr, succ, prob, n_actions, x, out=None) -> float\n\n"
    "For each product state p = order[k] (in that order): best = max over its n_actions rows\n"
    "r = p * n_actions + a of sum(prob[j] * x[succ[j]] for j in row_ptr[r]:row_ptr[r+1]).\n"
    "Without out: x[p] = max(x[p], best) in place (a Gauss-Seidel sweep); with out:\n"
    "out[k] = best and x unchanged (a Jacobi backup).  Returns max_k (best - x[p]) with x[p]\n"
    "before its update (-inf when order is empty).  row_ptr int64, succ/order int32 or int64,\n"
    "prob/x/out float64; indices are range-checked (ValueError).";

static PyObject *max_backup(PyObject *self, PyObject *args, PyObject *kw) {
    static char *names[] = {"order", "row_ptr", "succ", "prob", "n_actions", "x", "out", NULL};
    PyObject *o_order, *o_ptr, *o_succ, *o_prob, *o_x, *o_out = Py_None;
    Py_ssize_t n_actions;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOnO|O", names, &o_order, &o_ptr, &o_succ,
                                     &o_prob, &n_actions, &o_x, &o_out))
        return NULL;
    Buf order = {0}, ptr = {0}, succ = {0}, prob = {0}, x = {0}, out = {0};
    PyObject *result = NULL;
    if (get(o_order, &order, 'i', 0, "order") || get(o_ptr, &ptr, 'i', 0, "row_ptr") ||
        get(o_succ, &succ, 'i', 0, "succ") || get(o_prob, &prob, 'd', 0, "prob") ||
        get(o_x, &x, 'd', 1, "x"))
        goto done;
    if (o_out != Py_None && get(o_out, &out, 'd', 1, "out")) goto done;
    Py_ssize_t n = x.view.len / 8, nnz = succ.view.len / succ.view.itemsize;
    Py_ssize_t m = order.view.len / order.view.itemsize;
    if (ptr.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "row_ptr: expected an int64 array");
        goto done;
    }
    if (n_actions < 1 || ptr.view.len / 8 != n * n_actions + 1) {
        PyErr_Format(PyExc_ValueError, "row_ptr: expected len(x) * n_actions + 1 = %zd entries",
                     n * (n_actions < 1 ? 1 : n_actions) + 1);
        goto done;
    }
    if (prob.view.len / 8 != nnz) {
        PyErr_SetString(PyExc_ValueError, "prob: expected as many entries as succ");
        goto done;
    }
    if (out.held && out.view.len / 8 < m) {
        PyErr_SetString(PyExc_ValueError, "out: expected at least len(order) entries");
        goto done;
    }
    double top = -INFINITY;
    Py_ssize_t bad = -1;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    if (succ.view.itemsize == 4)
        rc = sweep32(&order, (const int64_t *)ptr.view.buf, (const int32_t *)succ.view.buf,
                     (const double *)prob.view.buf, n_actions, (double *)x.view.buf, n, nnz,
                     out.held ? (double *)out.view.buf : NULL, &top, &bad);
    else
        rc = sweep64(&order, (const int64_t *)ptr.view.buf, (const int64_t *)succ.view.buf,
                     (const double *)prob.view.buf, n_actions, (double *)x.view.buf, n, nnz,
                     out.held ? (double *)out.view.buf : NULL, &top, &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "max_backup: index out of range at order[%zd]", bad);
        goto done;
    }
    result = PyFloat_FromDouble(top);
done:
    release(&order);
    release(&ptr);
    release(&succ);
    release(&prob);
    release(&x);
    release(&out);
    return result;
}


#define FAIL(k)     \
    do {            \
        *bad = (k); \
        return -1;  \
    } while (0)


/* ---- codes: a chain's weights as one byte each, into a palette of at most 256 floats ----- */

/* The chain's weights are read on every sweep; most models have few distinct probabilities,
 * so a chain may store code[j] (uint8) with the weight palette[code[j]] (the very float the
 * product holds: the same sums).  codes = (palette float64[256], slots int32[CODE_SLOTS],
 * fill int64[1]): a hash table over the floats' bits (open addressing), fill the palette's
 * entries in use.  A full palette makes the writing kernel report it; the caller then goes
 * on with float64 weights (PolicyChain.widen). */
#define CODE_SLOTS 1024
#define PALETTE_FULL (-2)

typedef struct {
    Buf pal, slot, fill;
} Codes;

static void release_codes(Codes *c) { release(&c->pal), release(&c->slot), release(&c->fill); }

/* Parses and checks codes (every slot -1 or below fill <= 256); 0, or -1 with an exception. */
static int get_codes(PyObject *o, Codes *c) {
    PyObject *p[3];
    if (!PyTuple_Check(o) || !PyArg_ParseTuple(o, "OOO", &p[0], &p[1], &p[2])) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "codes: expected a tuple");
        return -1;
    }
    if (get(p[0], &c->pal, 'd', 1, "palette") || get(p[1], &c->slot, 'i', 1, "slots") ||
        get(p[2], &c->fill, 'i', 1, "fill"))
        return -1;
    if (len_of(&c->pal) != 256 || len_of(&c->slot) != CODE_SLOTS ||
        c->slot.view.itemsize != 4 || len_of(&c->fill) != 1 || c->fill.view.itemsize != 8) {
        PyErr_SetString(PyExc_ValueError,
                        "codes: palette float64[256], slots int32[1024], fill int64[1]");
        return -1;
    }
    int64_t fill = *(int64_t *)c->fill.view.buf;
    const int32_t *slot = c->slot.view.buf;
    int ok = fill >= 0 && fill <= 256;
    for (int i = 0; i < CODE_SLOTS && ok; i++) ok = slot[i] >= -1 && slot[i] < fill;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "codes: fill in 0..256, slots in -1..fill-1");
        return -1;
    }
    return 0;
}

/* The code of v (inserted when new), or PALETTE_FULL. */
static inline int code_of(const Codes *c, double v) {
    uint64_t bits, have;
    memcpy(&bits, &v, sizeof bits);
    double *pal = c->pal.view.buf;
    int32_t *slot = c->slot.view.buf;
    int64_t *fill = c->fill.view.buf;
    for (uint64_t h = (bits * 0x9E3779B97F4A7C15ull) >> 54, k = 0; k < CODE_SLOTS;
         k++, h = (h + 1) & (CODE_SLOTS - 1)) {
        int32_t s = slot[h];
        if (s < 0) {
            if (*fill >= 256) return PALETTE_FULL;
            pal[*fill] = v;
            slot[h] = (int32_t)*fill;
            return (int)(*fill)++;
        }
        memcpy(&have, &pal[s], sizeof have);
        if (have == bits) return s;
    }
    return PALETTE_FULL; /* (unreachable: 256 entries never fill 1024 slots) */
}

/* ---- greedy: the improvement step of policy iteration ----------------------------------- */

typedef struct {
    Buf states, slots, ptr, succ, prob, x, sigma, best, margin;
    Buf cptr, cidx, cdata, colmap; /* the policy's chain (held when given) */
    Codes codes; /* held: cdata holds one-byte codes into codes' palette */
    int64_t pad, lead; /* the column of 0.0; entries before each row's (a diagonal) */
    int narrow; /* succ, colmap and the chain's indices are all int32 */
    Py_ssize_t n_actions;
} Greedy;

/* Row `row` of the product into the chain slot of internal state s (after its diagonal):
 * columns mapped by colmap, the rest of the slot padded; 0, or -1 if it does not fit. */
static int put_row(const Greedy *g, int64_t s, int64_t row) {
    int64_t f = at(&g->cptr, s) + g->lead, end = at(&g->cptr, s + 1);
    const int64_t *ptr = (const int64_t *)g->ptr.view.buf;
    int64_t lo = ptr[row], hi = ptr[row + 1];
    if (f < g->lead || end > len_of(&g->cidx) || hi - lo > end - f) return -1;
    const double *prob = (const double *)g->prob.view.buf;
    if (g->codes.pal.held) { /* weights as codes (a full palette: nothing of sigma changes) */
        unsigned char *code = g->cdata.view.buf;
        int zero = code_of(&g->codes, 0.0);
        if (zero < 0) return PALETTE_FULL;
        for (int64_t j = lo; j < hi; j++, f++) {
            int c = code_of(&g->codes, prob[j]);
            if (c < 0) return PALETTE_FULL;
            put(&g->cidx, f, at(&g->colmap, at(&g->succ, j)));
            code[f] = (unsigned char)c;
        }
        for (; f < end; f++) {
            put(&g->cidx, f, g->pad);
            code[f] = (unsigned char)zero;
        }
        return 0;
    }
    double *data = (double *)g->cdata.view.buf;
    if (g->narrow) { /* int32 successors, columns and indices: no dispatch per entry */
        const int32_t *succ = g->succ.view.buf, *colmap = g->colmap.view.buf;
        int32_t *idx = g->cidx.view.buf;
        for (int64_t j = lo; j < hi; j++, f++) {
            idx[f] = colmap[succ[j]];
            data[f] = prob[j];
        }
        for (; f < end; f++) {
            idx[f] = (int32_t)g->pad;
            data[f] = 0.0;
        }
        return 0;
    }
    for (int64_t j = lo; j < hi; j++, f++) {
        put(&g->cidx, f, at(&g->colmap, at(&g->succ, j)));
        data[f] = prob[j];
    }
    for (; f < end; f++) {
        put(&g->cidx, f, g->pad);
        data[f] = 0.0;
    }
    return 0;
}

/* Q_a of the states states[k0..k1) into q (n_actions per state, in that order): each row
 * summed in entry order from 0.0.  Few live variables and no branch per row (a row whose
 * pointers are out of order or out of range is clamped to read nothing and reported at the
 * end: -1) nor per entry unless the successors are not known to be in range (CHECKED), so
 * the row sums overlap as in a plain CSR mat-vec. */
#if defined(__GNUC__) || defined(__clang__)
#define NOINLINE __attribute__((noinline))
#else
#define NOINLINE
#endif

#define ROW_SUMS(NAME, IDX_T, CHECKED)                                                       \
    static NOINLINE int NAME(const Buf *states, Py_ssize_t k0, Py_ssize_t k1, const int64_t *ptr,   \
                    const IDX_T *restrict succ, const double *restrict prob,               \
                    const double *restrict x, uint64_t n, int64_t nnz, Py_ssize_t n_a,      \
                    double *restrict q) {                                                   \
        uint64_t bad = 0;                                                                   \
        Py_ssize_t m = len_of(states);                                                       \
        for (Py_ssize_t k = k0; k < k1; k++) {                                              \
            if (k + 2 * AHEAD < m) {                                                        \
                uint64_t f = (uint64_t)at(states, k + 2 * AHEAD);                           \
                if (f < n) PREFETCH(ptr + f * n_a);                                         \
            }                                                                               \
            if (k + AHEAD < m) {                                                            \
                uint64_t f = (uint64_t)at(states, k + AHEAD);                               \
                if (f < n) {                                                                \
                    int64_t lo = ptr[f * n_a], hi = ptr[(f + 1) * n_a];                     \
                    if (lo >= 0 && lo <= hi && hi <= nnz) {                                 \
                        for (int64_t e = lo; e < hi; e += 8) PREFETCH(succ + e);            \
                        for (int64_t e = lo; e < hi; e += 8) PREFETCH(prob + e);            \
                    }                                                                       \
                }                                                                           \
            }                                                                               \
            uint64_t p = (uint64_t)at(states, k);                                           \
            if (p >= n) return -1;                                                          \
            const int64_t *r = ptr + p * n_a;                                               \
            if (r[0] < 0 || r[n_a] > nnz) return -1;                                        \
            for (Py_ssize_t a = 0; a < n_a; a++) {                                          \
                int64_t lo = r[a], hi = r[a + 1];                                           \
                double sum = 0.0;                                                           \
                bad |= (uint64_t)(hi < lo) | (uint64_t)(hi > nnz) | (uint64_t)(lo < 0);     \
                lo = lo < 0 ? 0 : lo; /* clamped (no branch): a bad row reads nothing */    \
                hi = hi < nnz ? hi : nnz;                                                   \
                hi = hi > lo ? hi : lo;                                                     \
                for (int64_t j = lo; j < hi; j++) {                                         \
                    uint64_t c = (uint64_t)(int64_t)succ[j];                                \
                    if (CHECKED && c >= n) return -1;                                       \
                    sum += prob[j] * x[c];                                                  \
                }                                                                           \
                *q++ = sum;                                                                 \
            }                                                                               \
        }                                                                                   \
        return bad ? -1 : 0;                                                                \
    }

ROW_SUMS(row_sums32, int32_t, 1)
ROW_SUMS(row_sums64, int64_t, 1)
ROW_SUMS(row_sums32_valid, int32_t, 0) /* every successor is known to be in range */
ROW_SUMS(row_sums64_valid, int64_t, 0)

/* Are all successors in 0..n-1?  One vectorizable pass (cheaper than a test per entry when
 * most rows are summed): v | (n - 1 - v) has its sign bit set exactly when v is outside. */
static NOINLINE int all_below(const Buf *succ, int64_t n) {
    Py_ssize_t m = len_of(succ);
    if (n < 1) return m == 0;
    if (succ->view.itemsize == 4) {
        const int32_t *v = (const int32_t *)succ->view.buf;
        int32_t last = n > INT32_MAX ? INT32_MAX : (int32_t)(n - 1), acc = 0;
        for (Py_ssize_t j = 0; j < m; j++) acc |= v[j] | (last - v[j]);
        return acc >= 0;
    }
    const int64_t *v = (const int64_t *)succ->view.buf;
    int64_t acc = 0;
    for (Py_ssize_t j = 0; j < m; j++) acc |= v[j] | ((n - 1) - v[j]);
    return acc >= 0;
}

#define CHUNK 64 /* states whose Q are summed before their choices are made */

/* For k in 0..m-1 (p = states[k], s = slots[k]): best[s] = max_a Q_a; the choice is
 * sigma[s] if Q_sigma[s] == best (ties keep the policy; sigma -1, no row yet, counts as
 * action 0 here), else the last action reaching best; margin[s] (when held) = best -
 * max_{a != choice} Q_a (2.0 with one action); sigma[s] = the choice, and with a chain
 * the chosen row is copied into s's slot when the choice changed (*changed counts them).
 * Returns max_k (best - x[p]), -inf when m == 0; -1 and *bad = k on an index out of range.
 * q: room for CHUNK * n_actions doubles.  The choices are made without branches (the best
 * action is data-dependent: branches would mispredict). */
static int greedy_loop(const Greedy *g, double *q, double *top, Py_ssize_t *changed,
                       Py_ssize_t *bad) {
    const double *x = (const double *)g->x.view.buf;
    double *best = (double *)g->best.view.buf;
    double *margin = g->margin.held ? (double *)g->margin.view.buf : NULL;
    int64_t *sigma = (int64_t *)g->sigma.view.buf;
    Py_ssize_t switched = 0;
    uint64_t n = (uint64_t)(g->x.view.len / 8), n_out = (uint64_t)(g->best.view.len / 8);
    Py_ssize_t m = len_of(&g->states), n_a = g->n_actions;
    double worst = -INFINITY;
    int valid = (uint64_t)m * 4 >= n && all_below(&g->succ, (int64_t)n); /* large calls */
    for (Py_ssize_t k0 = 0; k0 < m; k0 += CHUNK) {
        Py_ssize_t k1 = k0 + CHUNK < m ? k0 + CHUNK : m;
        for (Py_ssize_t lo = k0, hi = k1; lo < k1;) { /* on an error: find its state */
            const void *ptr = g->ptr.view.buf, *succ = g->succ.view.buf;
            const double *prob = g->prob.view.buf;
            Py_ssize_t nnz = len_of(&g->succ);
            int wide = g->succ.view.itemsize == 8, rc;
            if (valid)
                rc = wide ? row_sums64_valid(&g->states, lo, hi, ptr, succ, prob, x, n, nnz, n_a, q)
                          : row_sums32_valid(&g->states, lo, hi, ptr, succ, prob, x, n, nnz, n_a, q);
            else
                rc = wide ? row_sums64(&g->states, lo, hi, ptr, succ, prob, x, n, nnz, n_a, q)
                          : row_sums32(&g->states, lo, hi, ptr, succ, prob, x, n, nnz, n_a, q);
            if (rc == 0 && hi == k1) break;
            if (rc != 0 && hi == lo + 1) FAIL(lo);
            if (rc != 0) hi = lo + 1;  /* the chunk failed: state by state */
            else lo = hi, hi = lo + 1; /* (lo's sums are lost, but an error follows) */
        }
        for (Py_ssize_t k = k0; k < k1; k++) {
            const double *qk = q + (k - k0) * n_a;
            uint64_t s = (uint64_t)at(&g->slots, k), p = (uint64_t)at(&g->states, k);
            if (s >= n_out) FAIL(k);
            double m1 = -INFINITY, m2 = -INFINITY; /* the best and the second best */
            int64_t arg = 0, keep = sigma[s];
            for (Py_ssize_t a = 0; a < n_a; a++) {
                double v = qk[a], low = v < m1 ? v : m1;
                arg += (a - arg) & -(int64_t)(v >= m1); /* the last action reaching the best */
                m2 = low > m2 ? low : m2;
                m1 = v > m1 ? v : m1;
            }
            /* a tie with the current choice keeps it (its rival is as good: margin 0) */
            int64_t held = (uint64_t)keep < (uint64_t)n_a ? keep : 0;
            int tie = qk[held] == m1;
            m2 = tie && held != arg ? m1 : m2;
            arg = tie ? held : arg;
            if (arg != keep) { /* (the row first: a full palette leaves sigma[s] as it was) */
                int put = g->cptr.held ? put_row(g, (int64_t)s, (int64_t)p * n_a + arg) : 0;
                if (put == PALETTE_FULL) {
                    *changed = switched;
                    return PALETTE_FULL;
                }
                if (put) FAIL(k);
                switched++;
                sigma[s] = arg;
            }
            best[s] = m1;
            if (margin) margin[s] = n_a == 1 ? 2.0 : m1 - m2;
            double up = m1 - x[p];
            worst = up > worst ? up : worst;
        }
    }
    *top = worst;
    *changed = switched;
    return 0;
}

static const char greedy_doc[] =
    "greedy(states, slots, row_ptr, succ, prob, n_actions, x, sigma, best, margin=None,\n"
    "       chain=None) -> (top, changed)\n\n"
    "The improvement step of policy iteration (Jacobi: x is only read).  For k, with\n"
    "p = states[k] and s = slots[k]: Q_a = sum(prob[j] * x[succ[j]]) over the row\n"
    "p * n_actions + a (summed in entry order from 0.0, as scipy's csr_matvec); best[s] =\n"
    "max_a Q_a; the choice is sigma[s] when Q_sigma[s] == best[s] (ties keep the policy;\n"
    "sigma[s] == -1, no row yet, counts as action 0 for ties), else the last action reaching\n"
    "best[s]; sigma[s] = the choice; margin[s] = best[s] - max over the other actions (2.0\n"
    "with one action).  chain = (ptr, indices, data, colmap, pad, lead): the policy's rows;\n"
    "a state whose choice changed gets its new row copied into indices/data[ptr[s] + lead :\n"
    "ptr[s + 1]] (columns colmap[succ[j]], the rest pad / 0.0).  A 7th chain item codes =\n"
    "(palette float64[256], slots int32[1024], fill int64[1]): data is uint8, weight\n"
    "palette[data[j]] (new floats are added); when the palette is full the call returns\n"
    "None (the states before the full one are done).  Returns top = max_k\n"
    "(best[s] - x[p]) (-inf when states is empty) and the number of changed choices.\n"
    "row_ptr/sigma int64, other integer arrays int32 or int64, floats float64; indices are\n"
    "range-checked (ValueError).";

/* The chain's arrays, checked against the rest (0, or -1 with an exception set). */
static int get_chain(PyObject *chain, Greedy *g, Py_ssize_t n, Py_ssize_t n_out) {
    PyObject *o[4], *o_codes = Py_None;
    long long pad, lead;
    if (!PyTuple_Check(chain)) {
        PyErr_SetString(PyExc_TypeError, "chain: a tuple of arrays and integers");
        return -1;
    }
    if (!PyArg_ParseTuple(chain, "OOOOLL|O", &o[0], &o[1], &o[2], &o[3], &pad, &lead, &o_codes))
        return -1;
    int coded = o_codes != Py_None;
    if (coded && get_codes(o_codes, &g->codes)) return -1;
    if (lead < 0 || lead > 1) {
        PyErr_SetString(PyExc_ValueError, "greedy: chain lead must be 0 or 1");
        return -1;
    }
    g->lead = (int64_t)lead;
    if (get(o[0], &g->cptr, 'i', 0, "chain ptr") || get(o[1], &g->cidx, 'i', 1, "chain indices") ||
        get(o[2], &g->cdata, coded ? 'b' : 'd', 1, "chain data") ||
        get(o[3], &g->colmap, 'i', 0, "colmap"))
        return -1;
    g->pad = (int64_t)pad;
    g->narrow = g->succ.view.itemsize == 4 && g->colmap.view.itemsize == 4 &&
                g->cidx.view.itemsize == 4;
    if (len_of(&g->cptr) != n_out + 1 || len_of(&g->cdata) != len_of(&g->cidx) ||
        len_of(&g->colmap) != n ||
        (g->cidx.view.itemsize == 4 && (pad < INT32_MIN || pad > INT32_MAX))) {
        PyErr_SetString(PyExc_ValueError,
                        "greedy: chain ptr needs len(best) + 1 entries, data as many as "
                        "indices, colmap len(x)");
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) { /* (the copied columns need no check later) */
        int64_t c = at(&g->colmap, i);
        if (g->cidx.view.itemsize == 4 && (c < INT32_MIN || c > INT32_MAX)) {
            PyErr_SetString(PyExc_ValueError, "greedy: colmap entry too large for indices");
            return -1;
        }
    }
    return 0;
}

static PyObject *greedy(PyObject *self, PyObject *args, PyObject *kw) {
    static char *names[] = {"states", "slots", "row_ptr", "succ", "prob", "n_actions", "x",
                            "sigma", "best", "margin", "chain", NULL};
    PyObject *o[9], *o_margin = Py_None, *o_chain = Py_None;
    Greedy g;
    memset(&g, 0, sizeof g);
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOOnOOO|OO", names, &o[0], &o[1], &o[2],
                                     &o[3], &o[4], &g.n_actions, &o[5], &o[6], &o[7],
                                     &o_margin, &o_chain))
        return NULL;
    PyObject *result = NULL;
    double *q = NULL;
    if (get(o[0], &g.states, 'i', 0, "states") || get(o[1], &g.slots, 'i', 0, "slots") ||
        get(o[2], &g.ptr, 'i', 0, "row_ptr") || get(o[3], &g.succ, 'i', 0, "succ") ||
        get(o[4], &g.prob, 'd', 0, "prob") || get(o[5], &g.x, 'd', 0, "x") ||
        get(o[6], &g.sigma, 'i', 1, "sigma") || get(o[7], &g.best, 'd', 1, "best"))
        goto done;
    if (o_margin != Py_None && get(o_margin, &g.margin, 'd', 1, "margin")) goto done;
    Py_ssize_t n = g.x.view.len / 8, n_out = g.best.view.len / 8;
    if (g.ptr.view.itemsize != 8 || g.sigma.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "row_ptr, sigma: expected int64 arrays");
        goto done;
    }
    if (g.n_actions < 1 || len_of(&g.ptr) != n * g.n_actions + 1) {
        PyErr_SetString(PyExc_ValueError, "row_ptr: expected len(x) * n_actions + 1 entries");
        goto done;
    }
    if (len_of(&g.prob) != len_of(&g.succ) || len_of(&g.slots) != len_of(&g.states) ||
        len_of(&g.sigma) != n_out || (g.margin.held && len_of(&g.margin) != n_out)) {
        PyErr_SetString(PyExc_ValueError,
                        "greedy: prob/succ, slots/states and sigma/best/margin must have "
                        "equal lengths");
        goto done;
    }
    if (o_chain != Py_None && get_chain(o_chain, &g, n, n_out)) goto done;
    q = PyMem_RawMalloc((size_t)g.n_actions * CHUNK * sizeof(double));
    if (!q) {
        PyErr_NoMemory();
        goto done;
    }
    double top = -INFINITY;
    Py_ssize_t bad = -1, changed = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = greedy_loop(&g, q, &top, &changed, &bad);
    Py_END_ALLOW_THREADS
    if (rc == PALETTE_FULL) {
        Py_INCREF(Py_None);
        result = Py_None;
        goto done;
    }
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError,
                     "greedy: index out of range or row longer than its slot at states[%zd]",
                     bad);
        goto done;
    }
    result = Py_BuildValue("(dn)", top, changed);
done:
    PyMem_RawFree(q);
    release(&g.states), release(&g.slots), release(&g.ptr), release(&g.succ);
    release(&g.prob), release(&g.x), release(&g.sigma), release(&g.best);
    release(&g.margin), release(&g.cptr), release(&g.cidx), release(&g.cdata);
    release(&g.colmap);
    release_codes(&g.codes);
    return result;
}

/* ---- copy_rows: product rows into the padded slots of a policy's chain ------------------ */

/* For k: the entries of product row rows[k] go to out_idx/out_data at first[k] ..,
 * columns mapped by colmap; the rest of the slot (room[k] entries) gets pad / 0.0. */
static int copy_loop(const Buf *rows, const Buf *first, const Buf *room, const Buf *ptr,
                     const Buf *succ, const double *prob, const Buf *colmap, int64_t pad,
                     const Buf *out_idx, void *out_data, const Codes *codes, Py_ssize_t *bad) {
    Py_ssize_t m = len_of(rows), n_rows = len_of(ptr) - 1, nnz = len_of(succ);
    Py_ssize_t n_cols = len_of(colmap), n_out = len_of(out_idx);
    double *weight = codes ? NULL : out_data;
    unsigned char *code = codes ? out_data : NULL;
    int zero = codes ? code_of(codes, 0.0) : 0;
    if (zero < 0) return PALETTE_FULL;
    for (Py_ssize_t k = 0; k < m; k++) {
        int64_t r = at(rows, k), f = at(first, k), w = at(room, k);
        if (r < 0 || r >= n_rows || f < 0 || w < 0 || f > n_out - w) FAIL(k);
        int64_t lo = at(ptr, r), hi = at(ptr, r + 1);
        if (lo < 0 || hi < lo || hi > nnz || hi - lo > w) FAIL(k);
        for (int64_t j = lo; j < hi; j++, f++, w--) {
            int64_t c = at(succ, j);
            if (c < 0 || c >= n_cols) FAIL(k);
            put(out_idx, f, at(colmap, c));
            if (codes) {
                int e = code_of(codes, prob[j]);
                if (e < 0) return PALETTE_FULL;
                code[f] = (unsigned char)e;
            } else {
                weight[f] = prob[j];
            }
        }
        for (; w > 0; w--, f++) {
            put(out_idx, f, pad);
            if (codes)
                code[f] = (unsigned char)zero;
            else
                weight[f] = 0.0;
        }
    }
    return 0;
}

/* copy_loop for the usual dtypes (row_ptr, rows, first, room int64; succ, colmap, out_idx
 * int32): no per-entry dtype dispatch. */
static int copy_loop32(const int64_t *rows, const int64_t *first, const int64_t *room,
                       Py_ssize_t m, const int64_t *ptr, Py_ssize_t n_rows,
                       const int32_t *restrict succ, Py_ssize_t nnz, const double *restrict prob,
                       const int32_t *restrict colmap, Py_ssize_t n_cols, int32_t pad,
                       int32_t *restrict out_idx, double *restrict out_data, Py_ssize_t n_out,
                       Py_ssize_t *bad) {
    for (Py_ssize_t k = 0; k < m; k++) {
        int64_t r = rows[k], f = first[k], w = room[k];
        if (r < 0 || r >= n_rows || f < 0 || w < 0 || f > n_out - w) FAIL(k);
        int64_t lo = ptr[r], hi = ptr[r + 1];
        if (lo < 0 || hi < lo || hi > nnz || hi - lo > w) FAIL(k);
        int32_t *oi = out_idx + f;
        double *od = out_data + f;
        for (int64_t j = lo; j < hi; j++) {
            uint32_t c = (uint32_t)succ[j];
            if (c >= (uint64_t)n_cols) FAIL(k);
            *oi++ = colmap[c];
            *od++ = prob[j];
        }
        for (int64_t e = hi - lo; e < w; e++) {
            *oi++ = pad;
            *od++ = 0.0;
        }
    }
    return 0;
}

static int all_wide(const Buf *b, int count) {
    for (int i = 0; i < count; i++)
        if (b[i].view.itemsize != 8) return 0;
    return 1;
}

static const char copy_rows_doc[] =
    "copy_rows(rows, first, room, row_ptr, succ, prob, colmap, pad, out_idx, out_data,\n"
    "          codes=None) -> bool\n\n"
    "For each k: the entries of CSR row rows[k] (row_ptr, succ, prob) are written to\n"
    "out_idx[first[k]:] (colmap[succ[j]]) and out_data[first[k]:] (prob[j]), in entry order;\n"
    "the rest of the room[k] slots gets pad and 0.0.  A row longer than its room, or any\n"
    "index out of range, is a ValueError (nothing after that row is written).  Integer\n"
    "arrays int32 or int64, prob/out_data float64.  With codes = (palette float64[256],\n"
    "slots int32[1024], fill int64[1]) out_data is uint8 codes into the palette (see\n"
    "greedy); returns False if the palette ran full (rows partly written), else True.";

static PyObject *copy_rows(PyObject *self, PyObject *args) {
    PyObject *o[10], *o_codes = Py_None;
    long long pad;
    if (!PyArg_ParseTuple(args, "OOOOOOOLOO|O", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &pad, &o[7], &o[8], &o_codes))
        return NULL;
    Buf b[9];
    memset(b, 0, sizeof b);
    Codes codes;
    memset(&codes, 0, sizeof codes);
    int coded = o_codes != Py_None;
    static const char *what[] = {"rows", "first", "room", "row_ptr", "succ", "prob", "colmap",
                                 "out_idx", "out_data"};
    PyObject *result = NULL;
    for (int i = 0; i < 9; i++) {
        char kind = i == 5 || (i == 8 && !coded) ? 'd' : i == 8 ? 'b' : 'i';
        if (get(o[i], &b[i], kind, i >= 7, what[i])) goto done;
    }
    if (len_of(&b[1]) != len_of(&b[0]) || len_of(&b[2]) != len_of(&b[0]) ||
        len_of(&b[5]) != len_of(&b[4]) || len_of(&b[8]) != len_of(&b[7]) || len_of(&b[3]) < 1) {
        PyErr_SetString(PyExc_ValueError,
                        "copy_rows: rows/first/room, succ/prob and out_idx/out_data must have "
                        "equal lengths (row_ptr at least one entry)");
        goto done;
    }
    if (coded && get_codes(o_codes, &codes)) goto done;
    Py_ssize_t bad = -1;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    if (!coded && all_wide(b, 4) && b[4].view.itemsize == 4 && b[6].view.itemsize == 4 &&
        b[7].view.itemsize == 4 && pad >= INT32_MIN && pad <= INT32_MAX)
        rc = copy_loop32(b[0].view.buf, b[1].view.buf, b[2].view.buf, len_of(&b[0]),
                         b[3].view.buf, len_of(&b[3]) - 1, b[4].view.buf, len_of(&b[4]),
                         b[5].view.buf, b[6].view.buf, len_of(&b[6]), (int32_t)pad,
                         b[7].view.buf, b[8].view.buf, len_of(&b[7]), &bad);
    else
        rc = copy_loop(&b[0], &b[1], &b[2], &b[3], &b[4], (const double *)b[5].view.buf, &b[6],
                       (int64_t)pad, &b[7], b[8].view.buf, coded ? &codes : NULL, &bad);
    Py_END_ALLOW_THREADS
    if (rc == PALETTE_FULL) {
        Py_INCREF(Py_False);
        result = Py_False;
        goto done;
    }
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError,
                     "copy_rows: index out of range or row longer than its room at rows[%zd]",
                     bad);
        goto done;
    }
    Py_INCREF(Py_True);
    result = Py_True;
done:
    for (int i = 0; i < 9; i++) release(&b[i]);
    release_codes(&codes);
    return result;
}

/* ---- bfs_layers: BFS layers backwards over a reverse graph ------------------------------ */

/* The search; seen: n bytes (a compact visited set: the random reads stay in cache), the
 * queue's next lists prefetched (the search jumps around the reverse graph). */
static int bfs_loop(const Buf *rptr, const Buf *rrows, Py_ssize_t n_actions, int64_t *layer,
                    Py_ssize_t n, int64_t *queue, unsigned char *seen, Py_ssize_t *bad) {
    Py_ssize_t head = 0, tail = 0, nnz = len_of(rrows);
    double inverse = 1.0 / (double)n_actions; /* r / n_actions by a multiplication (+ fix) */
    for (Py_ssize_t s = 0; s < n; s++) {
        seen[s] = layer[s] == 0;
        if (layer[s] == 0)
            queue[tail++] = s;
        else if (layer[s] != -1)
            FAIL(s);
    }
    while (head < tail) {
        if (head + 2 * AHEAD < tail) /* the list's bounds two steps ahead, its rows one */
            PREFETCH((const char *)rptr->view.buf + queue[head + 2 * AHEAD] * rptr->view.itemsize);
        if (head + AHEAD < tail) {
            int64_t f = queue[head + AHEAD], lo = at(rptr, f);
            if (lo >= 0 && lo < nnz)
                PREFETCH((const char *)rrows->view.buf + lo * rrows->view.itemsize);
        }
        int64_t s = queue[head++], next = layer[s] + 1;
        int64_t lo = at(rptr, s), hi = at(rptr, s + 1);
        if (lo < 0 || hi < lo || hi > nnz) FAIL(s);
        for (int64_t j = lo; j < hi; j++) {
            int64_t r = at(rrows, j);
            int64_t p = (int64_t)((double)r * inverse);
            p -= p * n_actions > r;
            p += (p + 1) * n_actions <= r;
            if (r >= ((int64_t)1 << 52)) p = r / n_actions; /* beyond a double's exact range */
            if (r < 0 || p >= n) FAIL(s);
            if (!seen[p]) {
                seen[p] = 1;
                layer[p] = next;
                queue[tail++] = p;
            }
        }
    }
    return 0;
}

static const char bfs_layers_doc[] =
    "bfs_layers(rev_ptr, rev_rows, n_actions, layer)\n\n"
    "Breadth-first layers backwards from the seeds: layer (int64, one entry per state) holds\n"
    "0 at the seeds and -1 elsewhere on entry; on return layer[p] = k when some row of p\n"
    "(rev_rows[j] // n_actions = p for a j in rev_ptr[s]:rev_ptr[s+1]) reaches a state s of\n"
    "layer k - 1, -1 for states that reach no seed.  Other entries or indices out of range:\n"
    "ValueError.";

static PyObject *bfs_layers(PyObject *self, PyObject *args) {
    PyObject *o_ptr, *o_rows, *o_layer;
    Py_ssize_t n_actions;
    if (!PyArg_ParseTuple(args, "OOnO", &o_ptr, &o_rows, &n_actions, &o_layer)) return NULL;
    Buf ptr = {0}, rows = {0}, layer = {0};
    PyObject *result = NULL;
    int64_t *queue = NULL;
    if (get(o_ptr, &ptr, 'i', 0, "rev_ptr") || get(o_rows, &rows, 'i', 0, "rev_rows") ||
        get(o_layer, &layer, 'i', 1, "layer"))
        goto done;
    Py_ssize_t n = len_of(&layer);
    if (layer.view.itemsize != 8 || n_actions < 1 || len_of(&ptr) != n + 1) {
        PyErr_SetString(PyExc_ValueError,
                        "bfs_layers: expected an int64 layer, n_actions >= 1 and "
                        "len(rev_ptr) == len(layer) + 1");
        goto done;
    }
    queue = PyMem_RawMalloc((size_t)(n > 0 ? n : 1) * (sizeof(int64_t) + 1));
    if (!queue) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t bad = -1;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = bfs_loop(&ptr, &rows, n_actions, (int64_t *)layer.view.buf, n, queue,
                  (unsigned char *)(queue + (n > 0 ? n : 1)), &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "bfs_layers: bad entry or index out of range at state %zd",
                     bad);
        goto done;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyMem_RawFree(queue);
    release(&ptr), release(&rows), release(&layer);
    return result;
}

/* ---- chain_sweeps / chain_residual: one policy's rows, swept in place ------------------ */

/* sweeps > 0: that many Gauss-Seidel sweeps x[i] = sum_j data[j] x[idx[j]] over the rows
 * i = 0..t-1 (each summed from 0.0 in entry order); the first sweep saves x[i] into
 * before[i] just before it overwrites it, the last one keeps max_i |x[i] - before[i]| in
 * *moved (no separate copy and max passes: the same floats).  sweeps == 0: out[i] = -x[i] +
 * sum_j (the residual, x unchanged).  Each column is tested as it is read (no separate
 * range-check pass over the indices).  W_T / WEIGHT: the weights as float64 (data[j]) or
 * as one-byte codes into a 256-entry palette (pal[data[j]]: a fifth of the bytes). */
#define CHAIN(NAME, IDX_T, W_T, WEIGHT)                                                      \
    static NOINLINE int NAME(const IDX_T *restrict ptr, const IDX_T *restrict idx,          \
                             const W_T *restrict data, const double *restrict pal,          \
                             Py_ssize_t t, double *x, uint64_t n_x, int sweeps,             \
                             double *out, double *before, double *moved, Py_ssize_t *bad) { \
        double most = 0.0;                                                                  \
        for (int k = 0; k < (sweeps ? sweeps : 1); k++) {                                   \
            for (Py_ssize_t i = 0; i < t; i++) {                                            \
                double sum = sweeps ? 0.0 : -x[i];                                          \
                for (int64_t j = (int64_t)ptr[i]; j < (int64_t)ptr[i + 1]; j++) {           \
                    uint64_t c = (uint64_t)(int64_t)idx[j];                                 \
                    if (c >= n_x) FAIL(i);                                                  \
                    sum += WEIGHT(j) * x[c];                                                \
                }                                                                           \
                if (!sweeps) {                                                              \
                    out[i] = sum;                                                           \
                    continue;                                                               \
                }                                                                           \
                if (k == 0) before[i] = x[i];                                               \
                if (k == sweeps - 1) {                                                      \
                    double d = fabs(sum - before[i]);                                       \
                    most = d > most ? d : most;                                             \
                }                                                                           \
                x[i] = sum;                                                                 \
            }                                                                               \
        }                                                                                   \
        if (moved) *moved = most;                                                           \
        return 0;                                                                           \
    }

#define PLAIN(j) data[j]
#define CODED(j) pal[data[j]]
CHAIN(chain32, int32_t, double, PLAIN)
CHAIN(chain64, int64_t, double, PLAIN)
CHAIN(chain32c, int32_t, unsigned char, CODED)
CHAIN(chain64c, int64_t, unsigned char, CODED)

/* The chain kernel for the index width and weight kind (one call: sweeps, or the residual). */
static int chain_run(const Buf *b, const double *pal, Py_ssize_t t, double *x, uint64_t n_x,
                     int sweeps, double *out, double *before, double *moved, Py_ssize_t *bad) {
    const void *ptr = b[0].view.buf, *idx = b[1].view.buf, *data = b[2].view.buf;
    if (b[0].view.itemsize == 8)
        return pal ? chain64c(ptr, idx, data, pal, t, x, n_x, sweeps, out, before, moved, bad)
                   : chain64(ptr, idx, data, pal, t, x, n_x, sweeps, out, before, moved, bad);
    return pal ? chain32c(ptr, idx, data, pal, t, x, n_x, sweeps, out, before, moved, bad)
               : chain32(ptr, idx, data, pal, t, x, n_x, sweeps, out, before, moved, bad);
}

/* The chain's arrays: ptr (t + 1, non-decreasing from 0, ptr[t] <= len(indices) ==
 * len(data)), indices of ptr's width; x at least t entries; data float64, or uint8 codes
 * when palette (float64[256]) is not None.  0, or -1 with an exception. */
static int get_rows(PyObject *const *o, Buf *b, Py_ssize_t *t, PyObject *palette, Buf *pal) {
    int coded = palette != Py_None;
    if (get(o[0], &b[0], 'i', 0, "ptr") || get(o[1], &b[1], 'i', 0, "indices") ||
        get(o[2], &b[2], coded ? 'b' : 'd', 0, "data") || get(o[3], &b[3], 'd', 1, "x") ||
        (coded && get(palette, pal, 'd', 0, "palette")))
        return -1;
    if (coded && len_of(pal) != 256) {
        PyErr_SetString(PyExc_ValueError, "chain: a palette has 256 entries");
        return -1;
    }
    *t = len_of(&b[0]) - 1;
    if (b[0].view.itemsize != b[1].view.itemsize || *t < 0 ||
        len_of(&b[1]) != len_of(&b[2]) || len_of(&b[3]) < *t) {
        PyErr_SetString(PyExc_ValueError,
                        "chain: ptr and indices of one integer width, data as long as "
                        "indices, len(x) >= len(ptr) - 1");
        return -1;
    }
    int64_t last = 0;
    for (Py_ssize_t i = 0; i <= *t; i++) {
        int64_t v = at(&b[0], i);
        if (v < last || (i == 0 && v != 0)) last = -1;
        if (last < 0) break;
        last = v;
    }
    if (last < 0 || last > len_of(&b[1])) {
        PyErr_SetString(PyExc_ValueError, "chain: ptr must rise from 0 to at most len(indices)");
        return -1;
    }
    return 0;
}

static const char chain_sweeps_doc[] =
    "chain_sweeps(ptr, indices, data, x, count, before, palette=None) -> float\n\n"
    "count Gauss-Seidel sweeps of one policy's rows in place: for i in 0..t-1 (t =\n"
    "len(ptr) - 1) x[i] = sum(data[j] * x[indices[j]] for j in ptr[i]:ptr[i+1]), summed from\n"
    "0.0 in entry order (the floats of solve/policy_chain's scipy sweep, whose rows start\n"
    "with a -1 diagonal).  before (float64, >= t entries) receives x[:t] as it was; returns\n"
    "max_i |x[i] - before[i]|.  ptr and indices int32 or int64 (one width), range-checked.\n"
    "palette (float64[256]): data is uint8, the weight of entry j is palette[data[j]].";

static PyObject *chain_sweeps(PyObject *self, PyObject *args) {
    PyObject *o[5], *palette = Py_None;
    int count;
    if (!PyArg_ParseTuple(args, "OOOOiO|O", &o[0], &o[1], &o[2], &o[3], &count, &o[4], &palette))
        return NULL;
    Buf b[6];
    memset(b, 0, sizeof b);
    PyObject *result = NULL;
    Py_ssize_t t, bad = -1;
    if (get_rows(o, b, &t, palette, &b[5]) || get(o[4], &b[4], 'd', 1, "before")) goto done;
    if (len_of(&b[4]) < t || count < 0) {
        PyErr_SetString(PyExc_ValueError, "chain_sweeps: before needs t entries, count >= 0");
        goto done;
    }
    double *x = b[3].view.buf, *before = b[4].view.buf, moved = 0.0;
    int rc = 0;
    Py_ssize_t n_x = len_of(&b[3]);
    const double *pal = b[5].held ? b[5].view.buf : NULL;
    Py_BEGIN_ALLOW_THREADS
    if (count == 0)
        memcpy(before, x, (size_t)t * sizeof(double)); /* (no sweep: moved 0) */
    else
        rc = chain_run(b, pal, t, x, n_x, count, NULL, before, &moved, &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "chain_sweeps: column out of range in row %zd", bad);
        goto done;
    }
    result = PyFloat_FromDouble(moved);
done:
    for (int i = 0; i < 6; i++) release(&b[i]);
    return result;
}

static const char chain_residual_doc[] =
    "chain_residual(ptr, indices, data, x, out, palette=None) -> None\n\n"
    "out[i] = -x[i] + sum(data[j] * x[indices[j]] for j in ptr[i]:ptr[i+1]) for i < t =\n"
    "len(ptr) - 1 (F_sigma(x) - x of one policy; x unchanged), summed in that order;\n"
    "palette as in chain_sweeps.";

static PyObject *chain_residual(PyObject *self, PyObject *args) {
    PyObject *o[5], *palette = Py_None;
    if (!PyArg_ParseTuple(args, "OOOOO|O", &o[0], &o[1], &o[2], &o[3], &o[4], &palette))
        return NULL;
    Buf b[6];
    memset(b, 0, sizeof b);
    PyObject *result = NULL;
    Py_ssize_t t, bad = -1;
    if (get_rows(o, b, &t, palette, &b[5]) || get(o[4], &b[4], 'd', 1, "out")) goto done;
    if (len_of(&b[4]) < t) {
        PyErr_SetString(PyExc_ValueError, "chain_residual: out needs len(ptr) - 1 entries");
        goto done;
    }
    int rc;
    const double *pal = b[5].held ? b[5].view.buf : NULL;
    Py_BEGIN_ALLOW_THREADS
    rc = chain_run(b, pal, t, b[3].view.buf, len_of(&b[3]), 0, b[4].view.buf, NULL, NULL, &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "chain_residual: column out of range in row %zd", bad);
        goto done;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    for (int i = 0; i < 6; i++) release(&b[i]);
    return result;
}

/* ---- almost_sure: the almost-sure-safe region by one worklist over the reverse graph ---- */

static int sure_loop(const Buf *rptr, const Buf *rrows, Py_ssize_t n_a, unsigned char *ok,
                     unsigned char *in_w, Py_ssize_t n, int32_t *alive, int64_t *queue,
                     Py_ssize_t *bad) {
    Py_ssize_t head = 0, tail = 0, nnz = len_of(rrows);
    for (Py_ssize_t s = 0; s < n; s++) {
        int32_t count = 0;
        for (Py_ssize_t a = 0; a < n_a; a++) count += ok[s * n_a + a] != 0;
        alive[s] = count;
        in_w[s] = count > 0;
        if (!count) queue[tail++] = s;
    }
    while (head < tail) { /* s has left W: every row that may reach it is struck */
        if (head + AHEAD < tail)
            PREFETCH((const char *)rptr->view.buf + queue[head + AHEAD] * rptr->view.itemsize);
        int64_t s = queue[head++], lo = at(rptr, s), hi = at(rptr, s + 1);
        if (lo < 0 || hi < lo || hi > nnz) FAIL(s);
        for (int64_t j = lo; j < hi; j++) {
            int64_t r = at(rrows, j);
            if (r < 0 || r >= n * n_a) FAIL(s);
            if (!ok[r]) continue;
            ok[r] = 0;
            int64_t p = r / n_a;
            if (--alive[p] == 0 && in_w[p]) {
                in_w[p] = 0;
                queue[tail++] = p;
            }
        }
    }
    return 0;
}

static const char almost_sure_doc[] =
    "almost_sure(rev_ptr, rev_rows, n_actions, ok, in_w) -> None\n\n"
    "The almost-sure-safe region W (greatest fixpoint of: some kept row whose successors all\n"
    "lie in W) by one worklist over the reverse graph (rev_rows: the rows entering each\n"
    "state).  ok (bool, one per row: the rows that do not violate) is updated in place to the\n"
    "kept rows (those of W's states that stay in W: qualitative.almost_sure_actions); in_w\n"
    "(bool, one per state) receives W.  Indices are range-checked (ValueError).";

static PyObject *almost_sure(PyObject *self, PyObject *args) {
    PyObject *o_ptr, *o_rows, *o_ok, *o_w;
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOnOO", &o_ptr, &o_rows, &n_a, &o_ok, &o_w)) return NULL;
    Buf ptr = {0}, rows = {0}, ok = {0}, w = {0};
    PyObject *result = NULL;
    void *work = NULL;
    if (get(o_ptr, &ptr, 'i', 0, "rev_ptr") || get(o_rows, &rows, 'i', 0, "rev_rows") ||
        get(o_ok, &ok, '?', 1, "ok") || get(o_w, &w, '?', 1, "in_w"))
        goto done;
    Py_ssize_t n = len_of(&w);
    if (n_a < 1 || len_of(&ptr) != n + 1 || len_of(&ok) != n * n_a) {
        PyErr_SetString(PyExc_ValueError,
                        "almost_sure: expected len(rev_ptr) == len(in_w) + 1 and len(ok) == "
                        "len(in_w) * n_actions");
        goto done;
    }
    work = PyMem_RawMalloc((size_t)(n > 0 ? n : 1) * (sizeof(int32_t) + sizeof(int64_t)));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    if (n_a > INT32_MAX) {
        PyErr_SetString(PyExc_ValueError, "almost_sure: too many actions");
        goto done;
    }
    Py_ssize_t bad = -1;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = sure_loop(&ptr, &rows, n_a, ok.view.buf, w.view.buf, n,
                   (int32_t *)((int64_t *)work + (n > 0 ? n : 1)), work, &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "almost_sure: index out of range at state %zd", bad);
        goto done;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    PyMem_RawFree(work);
    release(&ptr), release(&rows), release(&ok), release(&w);
    return result;
}

/* ---- backup_all: Q of every row and V = max over actions ------------------------------- */

static int backup_loop(const int64_t *ptr, const Buf *succ, const double *prob,
                       Py_ssize_t n_a, const double *x, Py_ssize_t n, double *q, double *v,
                       Py_ssize_t *bad) {
    Py_ssize_t nnz = len_of(succ);
    int wide = succ->view.itemsize == 8;
    const int32_t *s32 = succ->view.buf;
    const int64_t *s64 = succ->view.buf;
    for (Py_ssize_t p = 0; p < n; p++) {
        double top = -INFINITY;
        for (Py_ssize_t a = 0; a < n_a; a++) {
            int64_t r = p * n_a + a, lo = ptr[r], hi = ptr[r + 1];
            if (lo < 0 || hi < lo || hi > nnz) FAIL(p);
            double sum = 0.0;
            for (int64_t j = lo; j < hi; j++) {
                uint64_t c = wide ? (uint64_t)s64[j] : (uint64_t)(int64_t)s32[j];
                if (c >= (uint64_t)n) FAIL(p);
                sum += prob[j] * x[c];
            }
            q[r] = sum;
            top = sum > top ? sum : top;
        }
        v[p] = top;
    }
    return 0;
}

static const char backup_all_doc[] =
    "backup_all(row_ptr, succ, prob, n_actions, x, q, v) -> None\n\n"
    "q[r] = sum(prob[j] * x[succ[j]] for j in row_ptr[r]:row_ptr[r+1]) for every row r (from\n"
    "0.0 in entry order: scipy's csr_matvec floats) and v[p] = max over p's n_actions rows,\n"
    "in one pass.  row_ptr int64, succ int32 or int64, the rest float64; range-checked.";

static PyObject *backup_all(PyObject *self, PyObject *args) {
    PyObject *o[6];
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOOnOOO", &o[0], &o[1], &o[2], &n_a, &o[3], &o[4], &o[5]))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, x = {0}, q = {0}, v = {0};
    PyObject *result = NULL;
    if (get(o[0], &ptr, 'i', 0, "row_ptr") || get(o[1], &succ, 'i', 0, "succ") ||
        get(o[2], &prob, 'd', 0, "prob") || get(o[3], &x, 'd', 0, "x") ||
        get(o[4], &q, 'd', 1, "q") || get(o[5], &v, 'd', 1, "v"))
        goto done;
    Py_ssize_t n = len_of(&x);
    if (ptr.view.itemsize != 8 || n_a < 1 || len_of(&ptr) != n * n_a + 1 ||
        len_of(&prob) != len_of(&succ) || len_of(&q) != n * n_a || len_of(&v) != n) {
        PyErr_SetString(PyExc_ValueError,
                        "backup_all: expected int64 row_ptr of len(x) * n_actions + 1, prob as "
                        "long as succ, len(q) == len(x) * n_actions, len(v) == len(x)");
        goto done;
    }
    Py_ssize_t bad = -1;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = backup_loop(ptr.view.buf, &succ, prob.view.buf, n_a, x.view.buf, n, q.view.buf,
                     v.view.buf, &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "backup_all: index out of range at state %zd", bad);
        goto done;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    release(&ptr), release(&succ), release(&prob), release(&x), release(&q), release(&v);
    return result;
}

/* ---- row_widths: the longest action row of each state (a policy chain's slot widths) --- */

/* out[k] = lead + max_a (ptr[p * n_a + a + 1] - ptr[p * n_a + a]) for p = states[k] (p = k
 * when states is not held: every state, the pointers read in order); -1 and
 * *bad = k on a state out of range, row pointers out of order or a width out's type cannot
 * hold. */
static int widths_loop(const int64_t *ptr, Py_ssize_t n, Py_ssize_t n_a, const Buf *states,
                       int64_t lead, const Buf *out, Py_ssize_t *bad) {
    int64_t limit = out->view.itemsize == 4 ? INT32_MAX - 1 : INT64_MAX - 1;
    Py_ssize_t m = states->held ? len_of(states) : n;
    for (Py_ssize_t k = 0; k < m; k++) {
        uint64_t p = states->held ? (uint64_t)at(states, k) : (uint64_t)k;
        if (p >= (uint64_t)n) FAIL(k);
        const int64_t *r = ptr + p * n_a;
        int64_t most = 0;
        if (r[0] < 0) FAIL(k);
        for (Py_ssize_t a = 0; a < n_a; a++) {
            int64_t width = r[a + 1] - r[a];
            if (width < 0 || width > limit) FAIL(k);
            most = width > most ? width : most;
        }
        put(out, k, most + lead);
    }
    return 0;
}

static const char row_widths_doc[] =
    "row_widths(row_ptr, n_actions, states, lead, out) -> None\n\nout[k] = lead + the longest"
    " row (row_ptr[r + 1] - row_ptr[r]) of state p = states[k] (states None: p = k, every state"
    " in order), i.e. the slot widths of a policy chain (solve/policy_chain.py) in one pass."
    "  row_ptr int64 of n * n_actions + 1 entries, non-negative and non-decreasing along each"
    " state's rows; states (0..n-1) and out int32 or int64; lead 0 or 1.  Else ValueError.";

static PyObject *row_widths(PyObject *self, PyObject *args) {
    long long lead;
    Py_ssize_t n_a;
    PyObject *o[3], *result = NULL; /* row_ptr, states (or None), out */
    if (!PyArg_ParseTuple(args, "OnOLO", &o[0], &n_a, &o[1], &lead, &o[2])) return NULL;
    Buf ptr = {0}, states = {0}, out = {0};
    Arg arrays[] = {{o[0], &ptr, 'i', 0, "row_ptr"}, {o[2], &out, 'i', 1, "out"}};
    int given = o[1] != Py_None; /* (None: every state) */
    if (get_all(arrays, N_ARGS(arrays)) || (given && get(o[1], &states, 'i', 0, "states")))
        goto done;
    Py_ssize_t rows = len_of(&ptr) - 1;
    if (ptr.view.itemsize != 8 || n_a < 1 || rows < 0 || rows % n_a != 0 || lead < 0 || lead > 1 ||
        len_of(&out) != (states.held ? len_of(&states) : rows / n_a)) {
        PyErr_SetString(PyExc_ValueError,
                        "row_widths: expected an int64 row_ptr of n * n_actions + 1 entries, "
                        "n_actions >= 1, lead 0 or 1 and len(out) == len(states) (n: None)");
        goto done;
    }
    Py_ssize_t bad = -1;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = widths_loop(ptr.view.buf, rows / n_a, n_a, &states, (int64_t)lead, &out, &bad);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError,
                     "row_widths: state or row pointers out of range at states[%zd]", bad);
        goto done;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    release_all(arrays, N_ARGS(arrays));
    release(&states);
    return result;
}

/* ---- product_rows: the whole product's breadth-first construction ---------------------- */

/* Sorts keys ascending (insertion sort for short runs, else quicksort on the median of three;
 * the levels of a product search hold tens to thousands of keys). */
static void sort_keys(int64_t *a, Py_ssize_t n) {
    while (n > 24) {
        int64_t x = a[0], y = a[n / 2], z = a[n - 1];
        int64_t pivot = x < y ? (y < z ? y : (x < z ? z : x)) : (x < z ? x : (y < z ? z : y));
        Py_ssize_t i = 0, j = n - 1;
        for (;;) {
            while (a[i] < pivot) i++;
            while (a[j] > pivot) j--;
            if (i >= j) break;
            int64_t t = a[i];
            a[i++] = a[j];
            a[j--] = t;
        }
        /* [0, j] <= pivot <= [j + 1, n): recurse on the smaller part, loop on the larger */
        if (j + 1 < n - j - 1) {
            sort_keys(a, j + 1);
            a += j + 1, n -= j + 1;
        } else {
            sort_keys(a + j + 1, n - j - 1);
            n = j + 1;
        }
    }
    for (Py_ssize_t i = 1; i < n; i++) {
        int64_t v = a[i];
        Py_ssize_t k = i;
        for (; k > 0 && a[k - 1] > v; k--) a[k] = a[k - 1];
        a[k] = v;
    }
}

typedef struct {
    const int64_t *ptr;   /* the MDP: row_ptr (n_s * n_a + 1), succ, prob, known, label_of */
    const int32_t *succ, *label;
    const double *prob;
    const unsigned char *known;
    const int32_t *table; /* letter table, row q * n_labels + label, n_a columns */
    int64_t n_s, n_a, n_q, n_labels, n_letters, nnz, q0;
    int restarts;
    int32_t *index;       /* key s * n_q + q -> product index, -1 unseen (n_s * n_q) */
    int32_t *s_of, *q_of; /* product state -> (s, q), capacities below */
    int32_t *next_q, *out_succ;
    unsigned char *known_out;
    int64_t *out_ptr;
    double *out_prob;
    int64_t cap_states, cap_rows, cap_entries;
    int64_t *pending;     /* one level's newly met keys (capacity cap_pending) */
    int64_t cap_pending;
} Product;

/* A product state's letter row and MDP state, -1 when out of range. */
static int64_t letter_at(const Product *g, int64_t p, int64_t *s) {
    int64_t q = g->q_of[p];
    *s = g->s_of[p];
    if (*s < 0 || *s >= g->n_s || q < 0 || q >= g->n_q) return -1;
    int64_t lab = g->label[*s];
    if (lab < 0 || lab >= g->n_labels || q > g->n_letters / g->n_labels) return -1;
    int64_t letter = q * g->n_labels + lab; /* <= 2 n_letters: no overflow */
    return letter < g->n_letters ? letter : -1;
}

/* The entries of the level's live rows (*live) and of its known violating rows (*dead),
 * every row pointer and automaton successor checked. */
static int level_sizes(const Product *g, int64_t lo, int64_t hi, int64_t *live, int64_t *dead) {
    *live = *dead = 0;
    for (int64_t p = lo; p < hi; p++) {
        int64_t s, letter = letter_at(g, p, &s);
        if (letter < 0) return -1;
        for (int64_t a = 0; a < g->n_a; a++) {
            int64_t nq = g->table[letter * g->n_a + a], r = s * g->n_a + a;
            int64_t b = g->ptr[r], e = g->ptr[r + 1];
            if (nq < -1 || nq >= g->n_q || b < 0 || e < b || e > g->nnz) return -1;
            if (!g->known[r]) continue;
            if (nq != -1)
                *live += e - b;
            else
                *dead += e - b;
        }
    }
    return 0;
}

/* Meets the successors of the level's rows (mode 0: live rows, (s', q'); mode 1: known
 * violating rows, (s', q0)); the unseen keys are numbered from *n on in key order. */
static int meet_level(const Product *g, int64_t lo, int64_t hi, int mode, int64_t *n) {
    int64_t m = 0, n_a = g->n_a, n_q = g->n_q, n_s = g->n_s, cap = g->cap_pending;
    const int64_t *restrict ptr = g->ptr;
    const int32_t *restrict succ = g->succ, *restrict table = g->table;
    const unsigned char *restrict known = g->known;
    int32_t *restrict index = g->index;
    int64_t *restrict pending = g->pending;
    for (int64_t p = lo; p < hi; p++) {
        int64_t s, letter = letter_at(g, p, &s);
        for (int64_t a = 0; a < n_a; a++) {
            int64_t nq = table[letter * n_a + a], r = s * n_a + a;
            if (!known[r] || (mode == 0) != (nq != -1)) continue;
            int64_t q2 = mode == 0 ? nq : g->q0;
            for (int64_t j = ptr[r]; j < ptr[r + 1]; j++) {
                int64_t s2 = succ[j];
                if (s2 < 0 || s2 >= n_s || m >= cap) return -1;
                int64_t key = s2 * n_q + q2;
                if (index[key] != -1) continue;
                index[key] = -2; /* met: pending */
                pending[m++] = key;
            }
        }
    }
    sort_keys(g->pending, m);
    for (int64_t i = 0; i < m; i++, (*n)++) {
        if (*n >= g->cap_states) return -1; /* start states the index does not mark as met */
        int64_t key = g->pending[i];
        g->index[key] = (int32_t)*n;
        g->s_of[*n] = (int32_t)(key / g->n_q);
        g->q_of[*n] = (int32_t)(key % g->n_q);
    }
    return 0;
}

/* Writes the level's product rows (row p * n_a + a) from entry *nnz on. */
static int write_level(const Product *g, int64_t lo, int64_t hi, int64_t *nnz) {
    int64_t k = *nnz, n_a = g->n_a, n_q = g->n_q;
    const int64_t *restrict ptr = g->ptr;
    const int32_t *restrict succ = g->succ, *restrict table = g->table, *restrict index = g->index;
    const unsigned char *restrict known = g->known;
    const double *restrict prob = g->prob;
    int32_t *restrict out_succ = g->out_succ, *restrict next_q = g->next_q;
    double *restrict out_prob = g->out_prob;
    unsigned char *restrict known_out = g->known_out;
    int64_t *restrict out_ptr = g->out_ptr;
    for (int64_t p = lo; p < hi; p++) {
        int64_t s, letter = letter_at(g, p, &s);
        for (int64_t a = 0; a < n_a; a++) {
            int64_t nq = table[letter * n_a + a], r = s * n_a + a;
            int64_t row = p * n_a + a;
            next_q[row] = (int32_t)nq;
            known_out[row] = known[r] ? 1 : 0;
            if (known[r] && nq != -1) {
                for (int64_t j = ptr[r]; j < ptr[r + 1]; j++, k++) {
                    int32_t idx = index[succ[j] * n_q + nq];
                    if (idx < 0) return -1; /* an index entry the caller corrupted */
                    out_succ[k] = idx;
                    out_prob[k] = prob[j];
                }
            }
            out_ptr[row + 1] = k;
        }
    }
    *nnz = k;
    return 0;
}

/* The search from st = {done, level_end, n, nnz}; 0 finished, 1 an output is too small
 * (need[] = the capacities the next level wants, st where to resume), -1 out of range,
 * -2 out of memory. */
static int product_loop(Product *g, int64_t *st, int64_t *need) {
    while (st[0] < st[1]) {
        int64_t lo = st[0], hi = st[1], live, dead;
        if (level_sizes(g, lo, hi, &live, &dead)) return -1;
        if (!g->restarts) dead = 0;
        need[0] = st[2] + live + dead; /* at most every key once */
        if (need[0] > g->n_s * g->n_q) need[0] = g->n_s * g->n_q;
        need[1] = hi * g->n_a, need[2] = st[3] + live;
        if (need[0] > g->cap_states || need[1] > g->cap_rows || need[2] > g->cap_entries)
            return 1;
        if (live + dead > g->cap_pending) {
            int64_t cap = live + dead > 2 * g->cap_pending ? live + dead : 2 * g->cap_pending;
            int64_t *more = realloc(g->pending, (size_t)cap * sizeof(int64_t));
            if (!more) return -2;
            g->pending = more, g->cap_pending = cap;
        }
        if (meet_level(g, lo, hi, 0, &st[2])) return -1;
        if (g->restarts && meet_level(g, lo, hi, 1, &st[2])) return -1;
        if (write_level(g, lo, hi, &st[3])) return -1;
        st[0] = hi, st[1] = st[2];
    }
    return 0;
}

static const char product_rows_doc[] =
    "product_rows(row_ptr, succ, prob, known, label_of, table, n_labels, n_q, restarts, q0,\n"
    "             index, s_of, q_of, next_q, known_out, out_ptr, out_succ, out_prob, state)\n"
    "    -> bool\n\n"
    "The product's breadth-first construction of product.build_product, numbered as its\n"
    "numpy path numbers it: per level the unseen successor keys s' * n_q + q' in key order,\n"
    "then (restarts) the unseen (s', q0) after known violating rows in key order.  The MDP:\n"
    "row_ptr int64 (n_s * n_actions + 1), succ int32, prob float64, known bool, label_of\n"
    "int32 (n_s); table: the letter table (int32, row q * n_labels + label, n_actions\n"
    "columns, -1 = sink).  index (int32, n_s * n_q, writable): key -> product index, -1 unseen;\n"
    "s_of, q_of (int32), next_q (int32), known_out (bool), out_ptr (int64, out_ptr[0] = 0),\n"
    "out_succ (int32), out_prob (float64): the product's arrays, written in product order\n"
    "(their lengths are the capacities).  state (int64, 7, writable): done, level_end, n,\n"
    "nnz -- states expanded, end of the current level, states numbered, entries written;\n"
    "start with 0, k, k, 0 after numbering the k start states in index/s_of/q_of.  Returns\n"
    "True when the search is done, False when an output is too small: state[4:7] then hold\n"
    "the states, rows and entries the next level needs; grow the arrays (keeping their\n"
    "contents) and call again with the same state.  Indices out of range: ValueError.";

static PyObject *product_rows(PyObject *self, PyObject *args) {
    PyObject *o[19];
    Py_ssize_t n_labels, n_q, restarts, q0;
    if (!PyArg_ParseTuple(args, "OOOOOOnnnnOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &n_labels, &n_q, &restarts, &q0, &o[10], &o[11], &o[12],
                          &o[13], &o[14], &o[15], &o[16], &o[17], &o[18]))
        return NULL;
    static const char *what[] = {"row_ptr", "succ", "prob",      "known",   "label_of",
                                 "table",   "",     "",          "",        "",
                                 "index",   "s_of", "q_of",      "next_q",  "known_out",
                                 "out_ptr", "out_succ", "out_prob", "state"};
    static const char kinds[] = "iidbii____iiiibiidi";
    Buf b[19];
    memset(b, 0, sizeof b);
    PyObject *result = NULL;
    Product g;
    memset(&g, 0, sizeof g);
    for (int i = 0; i < 19; i++) {
        if (kinds[i] == '_') continue;
        if (get(o[i], &b[i], kinds[i], i >= 10, what[i])) goto done;
    }
    int wide[] = {0, 1, 4, 5, 10, 11, 12, 13, 15, 16, 18};
    int width[] = {8, 4, 4, 4, 4, 4, 4, 4, 8, 4, 8};
    for (int i = 0; i < 11; i++) {
        if (b[wide[i]].view.itemsize != width[i]) {
            PyErr_Format(PyExc_TypeError, "product_rows: %s must be int%d", what[wide[i]],
                         8 * width[i]);
            goto done;
        }
    }
    Py_ssize_t n_s = len_of(&b[4]), n_rows = len_of(&b[0]) - 1;
    int64_t *st = (int64_t *)b[18].view.buf;
    int64_t cap_states = len_of(&b[11]), cap_rows = len_of(&b[13]);
    if (n_q < 1 || n_labels < 1 || q0 < 0 || q0 >= n_q || n_rows < 0 || n_s < 1 ||
        n_rows % n_s != 0 || n_rows == 0 || len_of(&b[1]) != len_of(&b[2]) ||
        len_of(&b[3]) != n_rows || len_of(&b[5]) % (n_rows / n_s) != 0 ||
        n_s > INT32_MAX / n_q || len_of(&b[10]) != n_s * n_q || len_of(&b[12]) != cap_states ||
        len_of(&b[14]) != cap_rows || len_of(&b[15]) != cap_rows + 1 ||
        len_of(&b[16]) != len_of(&b[17]) || len_of(&b[18]) != 7) {
        PyErr_SetString(PyExc_ValueError, "product_rows: inconsistent array sizes or parameters");
        goto done;
    }
    g.n_a = n_rows / n_s;
    /* the state must describe a search in progress that fits the arrays it wrote */
    if (st[0] < 0 || st[1] < st[0] || st[2] < st[1] || st[2] > cap_states || st[3] < 0 ||
        st[3] > len_of(&b[16]) || st[0] > cap_rows / g.n_a ||
        ((int64_t *)b[15].view.buf)[st[0] * g.n_a] != st[3]) {
        PyErr_SetString(PyExc_ValueError, "product_rows: state does not fit the arrays");
        goto done;
    }
    g.ptr = (const int64_t *)b[0].view.buf;
    g.succ = (const int32_t *)b[1].view.buf, g.label = (const int32_t *)b[4].view.buf;
    g.table = (const int32_t *)b[5].view.buf;
    g.prob = (const double *)b[2].view.buf;
    g.known = (const unsigned char *)b[3].view.buf;
    g.n_s = n_s, g.n_q = n_q, g.n_labels = n_labels, g.q0 = q0, g.restarts = restarts != 0;
    g.n_letters = len_of(&b[5]) / g.n_a;
    g.nnz = len_of(&b[1]);
    g.index = (int32_t *)b[10].view.buf;
    g.s_of = (int32_t *)b[11].view.buf, g.q_of = (int32_t *)b[12].view.buf;
    g.next_q = (int32_t *)b[13].view.buf, g.known_out = (unsigned char *)b[14].view.buf;
    g.out_ptr = (int64_t *)b[15].view.buf, g.out_succ = (int32_t *)b[16].view.buf;
    g.out_prob = (double *)b[17].view.buf;
    g.cap_states = cap_states, g.cap_rows = cap_rows, g.cap_entries = len_of(&b[16]);
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = product_loop(&g, st, st + 4);
    Py_END_ALLOW_THREADS
    free(g.pending);
    if (rc == -2) {
        PyErr_NoMemory();
    } else if (rc < 0) {
        PyErr_SetString(PyExc_ValueError, "product_rows: index out of range");
    } else {
        result = Py_NewRef(rc == 0 ? Py_True : Py_False);
    }
done:
    for (int i = 0; i < 19; i++) release(&b[i]);
    return result;
}

/* ---- normalize_rows: the point estimate of sorted COO counts ---------------------------- */

/* One pass over the rows' runs: each row's total (from 0.0 in entry order, as numpy's
 * bincount sums it), then its entries divided by it while they are in cache.  Returns 0, 1
 * when the rows are not sorted (the caller keeps its numpy path), -1 on a row out of range. */
#define NORMALIZE(NAME, ROW_T, W_T)                                                          \
    static int NAME(const ROW_T *row, const W_T *w, Py_ssize_t m, Py_ssize_t n_rows,        \
                    double *prob, int64_t *ptr, unsigned char *known) {                     \
        Py_ssize_t j = 0;                                                                   \
        int64_t next = 0; /* the first row whose pointer is not yet written */              \
        ptr[0] = 0;                                                                         \
        while (j < m) {                                                                     \
            int64_t r = (int64_t)row[j];                                                    \
            if (r < next - 1 || r < 0) return r < 0 ? -1 : 1;                               \
            if (r >= n_rows) return -1;                                                     \
            if (r == next - 1) return 1; /* a row met again after another: not sorted */    \
            for (; next <= r; next++) {                                                     \
                ptr[next] = j;                                                              \
                if (next < r) known[next] = 0;                                              \
            }                                                                               \
            Py_ssize_t end = j;                                                             \
            double total = 0.0;                                                             \
            while (end < m && (int64_t)row[end] == r) total += (double)w[end++];            \
            for (Py_ssize_t k = j; k < end; k++) prob[k] = (double)w[k] / total;            \
            known[r] = total > 0.0;                                                         \
            j = end;                                                                        \
        }                                                                                   \
        for (; next <= n_rows; next++) {                                                    \
            ptr[next] = m;                                                                  \
            if (next < n_rows) known[next] = 0;                                             \
        }                                                                                   \
        return 0;                                                                           \
    }

NORMALIZE(normalize_64_i, int64_t, int64_t)
NORMALIZE(normalize_64_d, int64_t, double)
NORMALIZE(normalize_32_i, int32_t, int64_t)
NORMALIZE(normalize_32_d, int32_t, double)

static const char normalize_rows_doc[] =
    "normalize_rows(row, weight, n_rows, prob, row_ptr, known) -> bool\n\n"
    "The point estimate of counts given as COO entries sorted by row (mdp/estimate.py):\n"
    "prob[j] = weight[j] / total[row[j]], total = the row's weights summed from 0.0 in entry\n"
    "order (numpy's bincount floats), row_ptr (int64, n_rows + 1) the CSR row pointer and\n"
    "known[r] = total > 0 (bool, n_rows).  row int32 or int64, weight int64 or float64\n"
    "(cast to float64 as numpy does), prob float64 as long as row.  False (outputs\n"
    "unspecified) when the rows are not sorted; a row outside [0, n_rows): ValueError.";

static PyObject *normalize_rows(PyObject *self, PyObject *args) {
    PyObject *o[6];
    Py_ssize_t n_rows;
    if (!PyArg_ParseTuple(args, "OOnOOO", &o[0], &o[1], &n_rows, &o[3], &o[4], &o[5]))
        return NULL;
    Buf row = {0}, w = {0}, prob = {0}, ptr = {0}, known = {0};
    PyObject *result = NULL;
    if (get(o[0], &row, 'i', 0, "row") || get(o[1], &w, '*', 0, "weight") ||
        get(o[3], &prob, 'd', 1, "prob") || get(o[4], &ptr, 'i', 1, "row_ptr") ||
        get(o[5], &known, 'b', 1, "known"))
        goto done;
    const char *f = w.view.format ? w.view.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int wf = (f[1] == 0 && f[0] == 'd') ? 1 : (f[1] == 0 && (f[0] == 'l' || f[0] == 'q')) ? 0 : -1;
    if (wf < 0 || w.view.itemsize != 8 || w.view.ndim > 1 || ptr.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "normalize_rows: weight must be int64 or float64, row_ptr int64");
        goto done;
    }
    Py_ssize_t m = len_of(&row);
    if (n_rows < 0 || len_of(&w) != m || len_of(&prob) != m || len_of(&ptr) != n_rows + 1 ||
        len_of(&known) != n_rows) {
        PyErr_SetString(PyExc_ValueError, "normalize_rows: inconsistent array sizes");
        goto done;
    }
    int rc;
    void *r = row.view.buf, *x = w.view.buf;
    double *pr = prob.view.buf;
    int64_t *pt = ptr.view.buf;
    unsigned char *kn = known.view.buf;
    Py_BEGIN_ALLOW_THREADS
    if (row.view.itemsize == 8)
        rc = wf ? normalize_64_d(r, x, m, n_rows, pr, pt, kn) : normalize_64_i(r, x, m, n_rows, pr, pt, kn);
    else
        rc = wf ? normalize_32_d(r, x, m, n_rows, pr, pt, kn) : normalize_32_i(r, x, m, n_rows, pr, pt, kn);
    Py_END_ALLOW_THREADS
    if (rc < 0) {
        PyErr_SetString(PyExc_ValueError, "normalize_rows: row index out of range");
        goto done;
    }
    result = Py_NewRef(rc == 0 ? Py_True : Py_False);
done:
    release(&row), release(&w), release(&prob), release(&ptr), release(&known);
    return result;
}

/* ---- ranked_keys: each row's ranked allowed list as one integer ------------------------- */

static const char ranked_keys_doc[] =
    "ranked_keys(q, allowed, n_actions, keys) -> None\n\n"
    "shield/table.ranked_keys in one pass: for row p (q float64 and allowed bool, n_actions\n"
    "per row, row-major) keys[p] (int64) = sum over its allowed actions a of (a + 1) *\n"
    "(n_actions + 1) ** rank(a), rank(a) = how many allowed b come before a (q[b] >= q[a] for\n"
    "b < a, q[b] > q[a] for b > a: a higher value first, ties in action order).  n_actions\n"
    "from 1 to 8.";

static PyObject *ranked_keys(PyObject *self, PyObject *args) {
    PyObject *o_q, *o_ok, *o_keys;
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOnO", &o_q, &o_ok, &n_a, &o_keys)) return NULL;
    Buf q = {0}, ok = {0}, keys = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o_q, &q, 'd', 0, "q"}, {o_ok, &ok, 'b', 0, "allowed"}, {o_keys, &keys, 'i', 1, "keys"}};
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&keys);
    if (keys.view.itemsize != 8 || n_a < 1 || n_a > 8 || len_of(&q) != n * n_a ||
        len_of(&ok) != n * n_a) {
        PyErr_SetString(PyExc_ValueError,
                        "ranked_keys: expected 1 <= n_actions <= 8, int64 keys and q, allowed "
                        "of len(keys) * n_actions");
        goto done;
    }
    const double *qv = q.view.buf;
    const unsigned char *okv = ok.view.buf;
    int64_t *out = keys.view.buf, weight[9];
    rank_weights(n_a, weight);
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < n; p++) {
        const double *row = qv + p * n_a;
        const unsigned char *allowed = okv + p * n_a;
        out[p] = ranked_key(row, allowed, n_a, weight);
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ---- reach_rows: the states reachable under allowed rows ------------------------------- */

static const char reach_rows_doc[] =
    "reach_rows(row_ptr, succ, allowed, n_actions, starts, seen) -> int\n\n"
    "Breadth-first from the product states `starts` (int32 or int64) over the rows\n"
    "r = p * n_actions + a with allowed[r] (bool, one per row; row_ptr int64 of\n"
    "len(seen) * n_actions + 1, succ int32): marks every state reached in `seen` (bool,\n"
    "writable; states marked on entry count as visited and are not expanded) and returns how\n"
    "many it marked (shield/reach.reachable_under; product states are numbered breadth-first,\n"
    "so the queue reads the rows nearly in order).  Indices are range-checked (ValueError).";

static PyObject *reach_rows(PyObject *self, PyObject *args) {
    PyObject *o_ptr, *o_succ, *o_ok, *o_starts, *o_seen;
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOOnOO", &o_ptr, &o_succ, &o_ok, &n_a, &o_starts, &o_seen))
        return NULL;
    Buf ptr = {0}, succ = {0}, ok = {0}, starts = {0}, seen = {0};
    PyObject *result = NULL;
    int32_t *queue = NULL;
    const Arg arrays[] = {
        {o_ptr, &ptr, 'i', 0, "row_ptr"}, {o_succ, &succ, 'i', 0, "succ"},
        {o_ok, &ok, 'b', 0, "allowed"},   {o_starts, &starts, 'i', 0, "starts"},
        {o_seen, &seen, 'b', 1, "seen"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&seen), nnz = len_of(&succ), m = len_of(&starts);
    if (ptr.view.itemsize != 8 || succ.view.itemsize != 4) {
        PyErr_SetString(PyExc_TypeError, "reach_rows: row_ptr must be int64, succ int32");
        goto done;
    }
    if (n_a < 1 || n > INT32_MAX || n > PY_SSIZE_T_MAX / n_a || len_of(&ptr) != n * n_a + 1 ||
        len_of(&ok) != n * n_a) {
        PyErr_SetString(PyExc_ValueError,
                        "reach_rows: expected row_ptr of len(seen) * n_actions + 1 entries and "
                        "one allowed flag per row");
        goto done;
    }
    queue = PyMem_RawMalloc((size_t)(n > 0 ? n : 1) * sizeof(int32_t));
    if (!queue) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *rp = ptr.view.buf;
    const int32_t *sc = succ.view.buf;
    const unsigned char *allowed = ok.view.buf;
    unsigned char *mark = seen.view.buf;
    Py_ssize_t head = 0, tail = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < m && !bad; k++) {
        int64_t p = at(&starts, k);
        if (p < 0 || p >= n) {
            bad = 1;
        } else if (!mark[p]) {
            mark[p] = 1;
            queue[tail++] = (int32_t)p;
        }
    }
    while (head < tail && !bad) {
        int64_t p = queue[head++];
        for (int64_t r = p * n_a; r < (p + 1) * n_a && !bad; r++) {
            if (!allowed[r]) continue;
            int64_t lo = rp[r], hi = rp[r + 1];
            if (lo < 0 || hi < lo || hi > nnz) {
                bad = 1;
                break;
            }
            for (int64_t j = lo; j < hi; j++) {
                uint32_t t = (uint32_t)sc[j];
                if (t >= (uint64_t)n) {
                    bad = 1;
                    break;
                }
                if (!mark[t]) {
                    mark[t] = 1;
                    queue[tail++] = (int32_t)t;
                }
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (bad)
        PyErr_SetString(PyExc_ValueError, "reach_rows: index out of range");
    else
        result = PyLong_FromSsize_t(tail);
done:
    PyMem_RawFree(queue);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ---- band_solve: the linear solve of one policy's chain (incremental cone) -------------- */

/* (I - P) x = b on band storage a (row i, column j at a[i * w + j - i + kl], w = kl + ku + 1),
 * Gaussian elimination without pivoting (I - P is a nonsingular M-matrix when no set is
 * closed under the policy: every pivot stays positive and the fill stays in the band), then
 * back substitution; x holds b on entry.  Returns 0, or 1 when a pivot is not positive or a
 * value not finite (the caller solves otherwise). */
static int band_loop(Py_ssize_t m, Py_ssize_t kl, Py_ssize_t ku, double *a, double *x) {
    Py_ssize_t w = kl + ku + 1;
    for (Py_ssize_t k = 0; k < m; k++) {
        double pivot = a[k * w + kl];
        if (!(pivot > 0.0) || !isfinite(pivot)) return 1;
        Py_ssize_t last = k + kl < m - 1 ? k + kl : m - 1, right = k + ku < m - 1 ? k + ku : m - 1;
        for (Py_ssize_t i = k + 1; i <= last; i++) {
            double l = a[i * w + k - i + kl] / pivot;
            if (l == 0.0) continue;
            double *ri = a + i * w - i + kl;  /* ri[j] is A[i][j] */
            const double *rk = a + k * w - k + kl;
            for (Py_ssize_t j = k + 1; j <= right; j++) ri[j] -= l * rk[j];
            x[i] -= l * x[k];
        }
    }
    for (Py_ssize_t i = m - 1; i >= 0; i--) {
        const double *ri = a + i * w - i + kl;
        Py_ssize_t right = i + ku < m - 1 ? i + ku : m - 1;
        double s = x[i];
        for (Py_ssize_t j = i + 1; j <= right; j++) s -= ri[j] * x[j];
        x[i] = s / ri[i];
        if (!isfinite(x[i])) return 1;
    }
    return 0;
}

static const char band_solve_doc[] =
    "band_solve(kl, ku, row, col, prob, b, work, x) -> bool\n\n"
    "x = P x + b for the m x m substochastic P (m = len(b)) given by its entries: A = I - P\n"
    "(entries row[k], col[k], weight prob[k]; duplicates add up) with every entry within the\n"
    "band -kl <= col - row <= ku, stored in work (float64, at least m * (kl + ku + 1), any\n"
    "contents), solved by Gaussian elimination without pivoting (I - P is an M-matrix when no\n"
    "set is closed under the policy; solve/incremental.py's policy runner) into x (float64,\n"
    "len m).  Returns False when a pivot is not positive or a value not finite (x then holds\n"
    "garbage).  row, col int32 or int64, prob float64; indices and the band are checked\n"
    "(ValueError).";

static PyObject *band_solve(PyObject *self, PyObject *args) {
    Py_ssize_t kl, ku;
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "nnOOOOOO", &kl, &ku, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5]))
        return NULL;
    Buf row = {0}, col = {0}, prob = {0}, b = {0}, work = {0}, x = {0};
    Arg arrays[] = {
        {o[0], &row, 'i', 0, "row"},   {o[1], &col, 'i', 0, "col"},
        {o[2], &prob, 'd', 0, "prob"}, {o[3], &b, 'd', 0, "b"},
        {o[4], &work, 'd', 1, "work"}, {o[5], &x, 'd', 1, "x"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t m = len_of(&b), k = len_of(&row);
    if (kl < 0 || ku < 0 || kl >= (m > 0 ? m : 1) || ku >= (m > 0 ? m : 1) ||
        len_of(&col) != k || len_of(&prob) != k || len_of(&x) != m ||
        len_of(&work) / (kl + ku + 1) < m) {
        PyErr_SetString(PyExc_ValueError,
                        "band_solve: expected 0 <= kl, ku < len(b), row, col and prob of one "
                        "length, len(x) == len(b), len(work) >= len(b) * (kl + ku + 1)");
        goto done;
    }
    Py_ssize_t w = kl + ku + 1;
    for (Py_ssize_t e = 0; e < k; e++) {
        int64_t i = at(&row, e), j = at(&col, e);
        if (i < 0 || i >= m || j < 0 || j >= m || j - i < -kl || j - i > ku) {
            PyErr_Format(PyExc_ValueError,
                         "band_solve: entry %zd (row %lld, column %lld) outside the %zd x %zd "
                         "matrix or its band", e, (long long)i, (long long)j, m, m);
            goto done;
        }
    }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    double *a = work.view.buf, *xv = x.view.buf;
    const double *pv = prob.view.buf, *bv = b.view.buf;
    memset(a, 0, (size_t)m * (size_t)w * sizeof(double));
    for (Py_ssize_t i = 0; i < m; i++) a[i * w + kl] = 1.0, xv[i] = bv[i];
    for (Py_ssize_t e = 0; e < k; e++) {
        int64_t i = at(&row, e), j = at(&col, e);
        a[i * w + (j - i) + kl] -= pv[e];
    }
    rc = band_loop(m, kl, ku, a, xv);
    Py_END_ALLOW_THREADS
    result = PyBool_FromLong(rc == 0);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ---- cone_head: the warm runner's head start of the incremental cone solve --------------- */

/* One certificate of solve/incremental.py's _certify: lo/hi = x -+ shift on order (clipped
 * to [0, 1]) and x -+ held_error on the held states, x elsewhere; G(lo) >= lo - slack and
 * G(hi) <= hi + slack on order (Jacobi backups into out).  1 and mid (x, with (lo + hi) / 2
 * on order) when both hold, 0 when not, -1 on an index out of range. */
static int head_certify(const Buf *order, const int64_t *ptr, const int64_t *succ,
                        const double *prob, Py_ssize_t n_actions, const double *x,
                        const uint8_t *held, Py_ssize_t n, Py_ssize_t nnz, double shift,
                        double held_error, double slack, double *out, double *lo, double *hi,
                        double *mid, Py_ssize_t *bad) {
    Py_ssize_t m = len_of(order);
    memcpy(lo, x, (size_t)n * sizeof(double));
    memcpy(hi, x, (size_t)n * sizeof(double));
    for (Py_ssize_t k = 0; k < m; k++) {
        int64_t p = at(order, k); /* (checked by the sweep before) */
        double v = x[p] - shift, w = x[p] + shift;
        lo[p] = v >= 0.0 ? v : 0.0; /* np.maximum(v, 0.0), np.minimum(w, 1.0) */
        hi[p] = w <= 1.0 ? w : 1.0;
    }
    for (Py_ssize_t p = 0; p < n; p++) {
        if (!held[p]) continue;
        double v = x[p] - held_error, w = x[p] + held_error;
        lo[p] = v >= 0.0 ? v : 0.0;
        hi[p] = w <= 1.0 ? w : 1.0;
    }
    double top;
    if (sweep64(order, ptr, succ, prob, n_actions, lo, n, nnz, out, &top, bad)) return -1;
    for (Py_ssize_t k = 0; k < m; k++)
        if (!(out[k] >= lo[at(order, k)] - slack)) return 0;
    if (sweep64(order, ptr, succ, prob, n_actions, hi, n, nnz, out, &top, bad)) return -1;
    for (Py_ssize_t k = 0; k < m; k++)
        if (!(out[k] <= hi[at(order, k)] + slack)) return 0;
    memcpy(mid, x, (size_t)n * sizeof(double));
    for (Py_ssize_t k = 0; k < m; k++) {
        int64_t p = at(order, k);
        mid[p] = (lo[p] + hi[p]) / 2.0;
    }
    return 1;
}

static const char cone_head_doc[] =
    "cone_head(order, row_ptr, succ, prob, n_actions, held, x, shift, held_error, slack,\n"
    "          threshold, attempts, turns, out, lo, hi, mid, monotone=False) -> (status,\n"
    "          used, threshold, attempts)\n\n"
    "Up to `turns` turns of solve/incremental.py's cone runner (_cone_runner) in one call: a\n"
    "Jacobi sweep of the states `order` of x in place (max_backup's sums, never below x[p]\n"
    "when monotone; x[order] replaced when the largest change is > 0); when that change is <=\n"
    "threshold, the certificate (_certify: x -+ shift on order, x -+ held_error on the held\n"
    "states, one Jacobi step each within slack): status 1 and the midpoint in mid; a failed\n"
    "one spends an attempt and divides the threshold by 16.  status 0: the turns ran out;\n"
    "2: no attempts left (the runner gives up).  used: the turns made.  The floats are the\n"
    "Python runner's.  row_ptr, succ, order int64; prob, x, out (>= len(order)), lo, hi, mid\n"
    "(len(x)) float64; held bool of len(x); indices are range-checked (ValueError).";

static PyObject *cone_head(PyObject *self, PyObject *args) {
    PyObject *o[11];
    Py_ssize_t n_actions, attempts, turns;
    double shift, held_error, slack, threshold;
    int monotone = 0;
    if (!PyArg_ParseTuple(args, "OOOOnOOddddnnOOOO|p", &o[0], &o[1], &o[2], &o[3], &n_actions,
                          &o[4], &o[5], &shift, &held_error, &slack, &threshold, &attempts,
                          &turns, &o[6], &o[7], &o[8], &o[9], &monotone))
        return NULL;
    Buf order = {0}, ptr = {0}, succ = {0}, prob = {0}, held = {0}, x = {0}, out = {0},
        lo = {0}, hi = {0}, mid = {0};
    Arg arrays[] = {
        {o[0], &order, 'i', 0, "order"}, {o[1], &ptr, 'i', 0, "row_ptr"},
        {o[2], &succ, 'i', 0, "succ"},   {o[3], &prob, 'd', 0, "prob"},
        {o[4], &held, 'b', 0, "held"},   {o[5], &x, 'd', 1, "x"},
        {o[6], &out, 'd', 1, "out"},     {o[7], &lo, 'd', 1, "lo"},
        {o[8], &hi, 'd', 1, "hi"},       {o[9], &mid, 'd', 1, "mid"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&x), m = len_of(&order), nnz = len_of(&succ);
    if (ptr.view.itemsize != 8 || succ.view.itemsize != 8 || order.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "cone_head: expected int64 order, row_ptr and succ");
        goto done;
    }
    if (n_actions < 1 || len_of(&ptr) != n * n_actions + 1 || len_of(&prob) != nnz ||
        len_of(&held) != n || len_of(&out) < m || len_of(&lo) != n || len_of(&hi) != n ||
        len_of(&mid) != n) {
        PyErr_SetString(PyExc_ValueError,
                        "cone_head: expected n_actions >= 1, len(row_ptr) == len(x) * "
                        "n_actions + 1, len(prob) == len(succ), len(held) == len(lo) == "
                        "len(hi) == len(mid) == len(x), len(out) >= len(order)");
        goto done;
    }
    int status = 0, rc = 0;
    Py_ssize_t used = 0, bad = -1;
    Py_BEGIN_ALLOW_THREADS
    const int64_t *pp = ptr.view.buf, *sp = succ.view.buf;
    const double *pr = prob.view.buf;
    const uint8_t *hv = held.view.buf;
    double *xv = x.view.buf, *ov = out.view.buf;
    while (attempts > 0 && used < turns) {
        double top;
        if (sweep64(&order, pp, sp, pr, n_actions, xv, n, nnz, ov, &top, &bad)) {
            rc = -1;
            break;
        }
        if (monotone) /* np.maximum(vals, old, out=vals): never lowered (NaN kept) */
            for (Py_ssize_t k = 0; k < m; k++) {
                double old = xv[at(&order, k)];
                if (!(ov[k] >= old) && !isnan(ov[k])) ov[k] = old;
            }
        double delta = 0.0;
        for (Py_ssize_t k = 0; k < m; k++) {
            double c = fabs(ov[k] - xv[at(&order, k)]);
            if (c > delta || isnan(c)) delta = c;
        }
        if (delta > 0.0)
            for (Py_ssize_t k = 0; k < m; k++) xv[at(&order, k)] = ov[k];
        used++;
        if (delta <= threshold) {
            int ok = head_certify(&order, pp, sp, pr, n_actions, xv, hv, n, nnz, shift,
                                  held_error, slack, ov, lo.view.buf, hi.view.buf, mid.view.buf,
                                  &bad);
            if (ok < 0) {
                rc = -1;
                break;
            }
            if (ok) {
                status = 1;
                break;
            }
            attempts--;
            threshold /= 16.0;
        }
    }
    if (rc == 0 && status == 0 && attempts <= 0) status = 2;
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_Format(PyExc_ValueError, "cone_head: index out of range at order[%zd]", bad);
        goto done;
    }
    result = Py_BuildValue("(nndn)", (Py_ssize_t)status, used, threshold, attempts);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}


/* ---- policy_greedy / policy_chain: the cone's policy runner on its local rows ------------ */

/* The rows of states 0..m-1 of a cone's local space (row i * n_actions + a): checked once
 * per call (row pointers in order and within the entries, successors within x). */
static int local_rows_ok(const int64_t *ptr, Py_ssize_t m, Py_ssize_t n_actions,
                         const int64_t *succ, Py_ssize_t nnz, Py_ssize_t n) {
    for (Py_ssize_t r = 0; r < m * n_actions; r++) {
        int64_t lo = ptr[r], hi = ptr[r + 1];
        if (lo < 0 || hi < lo || hi > nnz) return 0;
        for (int64_t j = lo; j < hi; j++)
            if ((uint64_t)succ[j] >= (uint64_t)n) return 0;
    }
    return 1;
}

static const char policy_greedy_doc[] =
    "policy_greedy(row_ptr, succ, prob, n_actions, x, choice, have, keep, best) -> bool\n\n"
    "The policy runner's improvement step (solve/incremental.py, _policy_runner) on a cone's\n"
    "local space: for each state i < m = len(best), q_a = sum(prob[j] * x[succ[j]]) over row\n"
    "i * n_actions + a (entry order, from 0.0) and best[i] = the first a of the largest q_a\n"
    "(numpy's argmax), kept at choice[i] when `have` and q_choice >= q_best - keep.  Returns\n"
    "whether best differs from choice (True without `have`).  row_ptr, succ, choice, best\n"
    "int64; prob, x float64; indices are range-checked (ValueError).";

static PyObject *policy_greedy(PyObject *self, PyObject *args) {
    PyObject *o[7];
    Py_ssize_t n_actions;
    int have;
    double keep;
    if (!PyArg_ParseTuple(args, "OOOnOOpdO", &o[0], &o[1], &o[2], &n_actions, &o[3], &o[4],
                          &have, &keep, &o[5]))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, x = {0}, choice = {0}, best = {0};
    Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"}, {o[1], &succ, 'i', 0, "succ"},
        {o[2], &prob, 'd', 0, "prob"},   {o[3], &x, 'd', 0, "x"},
        {o[4], &choice, 'i', 0, "choice"}, {o[5], &best, 'i', 1, "best"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    if (ptr.view.itemsize != 8 || succ.view.itemsize != 8 || choice.view.itemsize != 8 ||
        best.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "policy_greedy: expected int64 row_ptr, succ, choice and best");
        goto done;
    }
    Py_ssize_t m = len_of(&best), n = len_of(&x), nnz = len_of(&succ);
    if (n_actions < 1 || len_of(&choice) != m || len_of(&prob) != nnz || m > n ||
        len_of(&ptr) < m * n_actions + 1) {
        PyErr_SetString(PyExc_ValueError,
                        "policy_greedy: expected n_actions >= 1, len(choice) == len(best) <= "
                        "len(x), len(prob) == len(succ), len(row_ptr) > len(best) * n_actions");
        goto done;
    }
    const int64_t *pp = ptr.view.buf, *sp = succ.view.buf, *cv = choice.view.buf;
    int64_t *bv = best.view.buf;
    const double *pr = prob.view.buf, *xv = x.view.buf;
    int ok = 1, changed = !have;
    Py_BEGIN_ALLOW_THREADS
    ok = local_rows_ok(pp, m, n_actions, sp, nnz, n);
    for (Py_ssize_t i = 0; ok && i < m; i++) {
        int64_t c = have ? cv[i] : 0;
        if (c < 0 || c >= n_actions) {
            ok = 0;
            break;
        }
        double bq = 0.0, qc = 0.0;
        int64_t b = -1;
        for (Py_ssize_t a = 0; a < n_actions; a++) {
            double s = 0.0;
            for (int64_t j = pp[i * n_actions + a]; j < pp[i * n_actions + a + 1]; j++)
                s += pr[j] * xv[sp[j]];
            if (b < 0 || (isnan(s) && !isnan(bq)) || s > bq) bq = s, b = a;
            if (a == c) qc = s;
        }
        if (have && qc >= bq - keep) b = c;
        bv[i] = b;
        if (have && b != c) changed = 1;
    }
    Py_END_ALLOW_THREADS
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "policy_greedy: a row, successor or choice out of range");
        goto done;
    }
    result = PyBool_FromLong(changed);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char policy_chain_doc[] =
    "policy_chain(row_ptr, succ, prob, n_actions, x, choice, band_work) -> int\n\n"
    "The values of the policy `choice` on a cone's states 0..m-1 (m = len(choice)) of its\n"
    "local space, the others held at x: x = P x + b, P the chosen rows' entries with a\n"
    "successor < m, b their other entries' prob * x (entry order, from 0.0), solved as\n"
    "band_solve does it (the band of I - P in this order, no pivoting) and clipped to [0, 1]\n"
    "into x[0..m-1] (solve/incremental.py, _policy_runner with _solve_chain's band path).\n"
    "Returns 0 (solved), 1 (the band needs more than band_work multiply-adds) or 2 (a pivot\n"
    "is not positive or a value not finite); x is written only on 0.  row_ptr, succ, choice\n"
    "int64; prob, x float64; indices are range-checked (ValueError).";

static PyObject *policy_chain(PyObject *self, PyObject *args) {
    PyObject *o[5];
    Py_ssize_t n_actions;
    double band_work;
    if (!PyArg_ParseTuple(args, "OOOnOOd", &o[0], &o[1], &o[2], &n_actions, &o[3], &o[4],
                          &band_work))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, x = {0}, choice = {0};
    Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"}, {o[1], &succ, 'i', 0, "succ"},
        {o[2], &prob, 'd', 0, "prob"},   {o[3], &x, 'd', 1, "x"},
        {o[4], &choice, 'i', 0, "choice"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    if (ptr.view.itemsize != 8 || succ.view.itemsize != 8 || choice.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "policy_chain: expected int64 row_ptr, succ and choice");
        goto done;
    }
    Py_ssize_t m = len_of(&choice), n = len_of(&x), nnz = len_of(&succ);
    if (n_actions < 1 || len_of(&prob) != nnz || m > n || len_of(&ptr) < m * n_actions + 1) {
        PyErr_SetString(PyExc_ValueError,
                        "policy_chain: expected n_actions >= 1, len(choice) <= len(x), "
                        "len(prob) == len(succ), len(row_ptr) > len(choice) * n_actions");
        goto done;
    }
    const int64_t *pp = ptr.view.buf, *sp = succ.view.buf, *cv = choice.view.buf;
    const double *pr = prob.view.buf;
    double *xv = x.view.buf;
    int ok = 1, status = 0;
    Py_ssize_t kl = 0, ku = 0;
    Py_BEGIN_ALLOW_THREADS
    ok = local_rows_ok(pp, m, n_actions, sp, nnz, n);
    for (Py_ssize_t i = 0; ok && i < m; i++) {
        if (cv[i] < 0 || cv[i] >= n_actions) {
            ok = 0;
            break;
        }
        int64_t r = i * n_actions + cv[i];
        for (int64_t j = pp[r]; j < pp[r + 1]; j++) {
            if (sp[j] >= m) continue;
            Py_ssize_t d = (Py_ssize_t)(i - sp[j]);
            if (d > kl) kl = d;
            if (-d > ku) ku = -d;
        }
    }
    Py_END_ALLOW_THREADS
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "policy_chain: a row, successor or choice out of range");
        goto done;
    }
    if ((double)m * (double)(kl + 1) * (double)(ku + 1) > band_work) {
        result = PyLong_FromLong(1);
        goto done;
    }
    Py_ssize_t w = kl + ku + 1;
    double *a = m ? calloc((size_t)m * (size_t)w, sizeof(double)) : NULL;
    double *sol = m ? malloc((size_t)m * sizeof(double)) : NULL;
    if (m && (!a || !sol)) {
        free(a), free(sol);
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t r = i * n_actions + cv[i];
        double s = 0.0;
        for (int64_t j = pp[r]; j < pp[r + 1]; j++)
            if (sp[j] >= m) s += pr[j] * xv[sp[j]];
        sol[i] = s;
        a[i * w + kl] = 1.0;
    }
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t r = i * n_actions + cv[i];
        for (int64_t j = pp[r]; j < pp[r + 1]; j++)
            if (sp[j] < m) a[i * w + (sp[j] - i) + kl] -= pr[j];
    }
    status = m ? (band_loop(m, kl, ku, a, sol) ? 2 : 0) : 0;
    if (status == 0)
        for (Py_ssize_t i = 0; i < m; i++)
            xv[i] = sol[i] < 0.0 ? 0.0 : (sol[i] > 1.0 ? 1.0 : sol[i]); /* np.clip */
    Py_END_ALLOW_THREADS
    free(a), free(sol);
    result = PyLong_FromLong(status);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}


/* ---- cone_local: the incremental cone's local space (solve/incremental.py, _Cone) -------- */

static const char cone_local_doc[] =
    "cone_local(U, row_ptr, succ, prob, n_actions, todo, local, ptr, lsucc, lprob, held) -> int\n\n"
    "The local space of the cone U (int64, strictly ascending product states; len(todo) the\n"
    "product's states): local[0:m] = U, then the other successors of U's rows in ascending\n"
    "order; lsucc/lprob the entries of U's rows (in their order) with successors as local\n"
    "indices, ptr their row pointers (local state i's row a is i * n_actions + a; the other\n"
    "states' rows empty), held[i] = todo[local[i]] for i >= m (0 on U).  Returns L, the local\n"
    "states (ptr's first L * n_actions + 1 entries are written).  The buffers need room for\n"
    "e = the entries of U's rows: lsucc, lprob e; local, held m + e; ptr (m + e) * n_actions\n"
    "+ 1.  row_ptr, U, local, ptr, lsucc int64; succ int32 or int64; prob, lprob float64;\n"
    "todo, held bool; indices are range-checked (ValueError).";

static PyObject *cone_local(PyObject *self, PyObject *args) {
    PyObject *o[10];
    Py_ssize_t n_actions;
    if (!PyArg_ParseTuple(args, "OOOOnOOOOOO", &o[0], &o[1], &o[2], &o[3], &n_actions, &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9]))
        return NULL;
    Buf U = {0}, ptr = {0}, succ = {0}, prob = {0}, todo = {0}, local = {0}, lptr = {0},
        lsucc = {0}, lprob = {0}, held = {0};
    Arg arrays[] = {
        {o[0], &U, 'i', 0, "U"},           {o[1], &ptr, 'i', 0, "row_ptr"},
        {o[2], &succ, 'i', 0, "succ"},     {o[3], &prob, 'd', 0, "prob"},
        {o[4], &todo, 'b', 0, "todo"},     {o[5], &local, 'i', 1, "local"},
        {o[6], &lptr, 'i', 1, "ptr"},      {o[7], &lsucc, 'i', 1, "lsucc"},
        {o[8], &lprob, 'd', 1, "lprob"},   {o[9], &held, 'b', 1, "held"},
    };
    PyObject *result = NULL;
    int64_t *mark = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    if (U.view.itemsize != 8 || ptr.view.itemsize != 8 || local.view.itemsize != 8 ||
        lptr.view.itemsize != 8 || lsucc.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "cone_local: expected int64 U, row_ptr, local, ptr and lsucc");
        goto done;
    }
    Py_ssize_t m = len_of(&U), n = len_of(&todo), nnz = len_of(&succ);
    if (n_actions < 1 || len_of(&ptr) != n * n_actions + 1 || len_of(&prob) != nnz) {
        PyErr_SetString(PyExc_ValueError,
                        "cone_local: expected n_actions >= 1, len(row_ptr) == len(todo) * "
                        "n_actions + 1, len(prob) == len(succ)");
        goto done;
    }
    const int64_t *uv = U.view.buf, *pp = ptr.view.buf;
    const double *pr = prob.view.buf;
    const uint8_t *tv = todo.view.buf;
    int64_t *lv = local.view.buf, *lp = lptr.view.buf, *ls = lsucc.view.buf;
    double *lq = lprob.view.buf;
    uint8_t *hv = held.view.buf;
    int bad = 0;
    Py_ssize_t e = 0;
    for (Py_ssize_t i = 0; i < m && !bad; i++) { /* the states, their rows, the entries */
        if (uv[i] < 0 || uv[i] >= n || (i && uv[i] <= uv[i - 1])) {
            bad = 1;
            break;
        }
        int64_t lo = pp[uv[i] * n_actions], hi = pp[(uv[i] + 1) * n_actions];
        for (Py_ssize_t a = 0; a < n_actions; a++) {
            int64_t r0 = pp[uv[i] * n_actions + a], r1 = pp[uv[i] * n_actions + a + 1];
            if (r0 < 0 || r1 < r0 || r1 > nnz) bad = 1;
        }
        if (!bad) e += (Py_ssize_t)(hi - lo);
    }
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "cone_local: U not strictly ascending product states, or a row out of "
                        "range");
        goto done;
    }
    if (len_of(&lsucc) < e || len_of(&lprob) < e || len_of(&local) < m + e ||
        len_of(&held) < m + e || len_of(&lptr) < (m + e) * n_actions + 1) {
        PyErr_SetString(PyExc_ValueError, "cone_local: an output buffer is too short");
        goto done;
    }
    mark = malloc((size_t)(n > 0 ? n : 1) * sizeof(int64_t));
    if (!mark) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t L = m;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < n; p++) mark[p] = -1;
    for (Py_ssize_t i = 0; i < m; i++) mark[uv[i]] = i, lv[i] = uv[i], hv[i] = 0;
    for (Py_ssize_t i = 0; i < m && !bad; i++) {
        for (int64_t j = pp[uv[i] * n_actions]; j < pp[(uv[i] + 1) * n_actions]; j++) {
            int64_t s = at(&succ, j);
            if (s < 0 || s >= n) {
                bad = 1;
                break;
            }
            if (mark[s] == -1) mark[s] = -2;
        }
    }
    if (!bad) {
        for (Py_ssize_t p = 0; p < n; p++) /* the other successors, ascending */
            if (mark[p] == -2) mark[p] = L, lv[L] = p, hv[L] = tv[p] != 0, L++;
        Py_ssize_t k = 0;
        lp[0] = 0;
        for (Py_ssize_t i = 0; i < m; i++)
            for (Py_ssize_t a = 0; a < n_actions; a++) {
                int64_t r = uv[i] * n_actions + a;
                for (int64_t j = pp[r]; j < pp[r + 1]; j++, k++)
                    ls[k] = mark[at(&succ, j)], lq[k] = pr[j];
                lp[i * n_actions + a + 1] = k;
            }
        for (Py_ssize_t r = m * n_actions + 1; r <= L * n_actions; r++) lp[r] = k;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "cone_local: a successor out of range");
        goto done;
    }
    result = PyLong_FromSsize_t(L);
done:
    free(mark);
    release_all(arrays, N_ARGS(arrays));
    return result;
}


static PyMethodDef methods[] = {
    {"max_backup", (PyCFunction)(void (*)(void))max_backup, METH_VARARGS | METH_KEYWORDS,
     max_backup_doc},
    {"greedy", (PyCFunction)(void (*)(void))greedy, METH_VARARGS | METH_KEYWORDS, greedy_doc},
    {"copy_rows", copy_rows, METH_VARARGS, copy_rows_doc},
    {"bfs_layers", bfs_layers, METH_VARARGS, bfs_layers_doc},
    {"chain_sweeps", chain_sweeps, METH_VARARGS, chain_sweeps_doc},
    {"almost_sure", almost_sure, METH_VARARGS, almost_sure_doc},
    {"backup_all", backup_all, METH_VARARGS, backup_all_doc},
    {"row_widths", row_widths, METH_VARARGS, row_widths_doc},
    {"chain_residual", chain_residual, METH_VARARGS, chain_residual_doc},
    {"product_rows", product_rows, METH_VARARGS, product_rows_doc},
    {"normalize_rows", normalize_rows, METH_VARARGS, normalize_rows_doc},
    {"ranked_keys", ranked_keys, METH_VARARGS, ranked_keys_doc},
    {"reach_rows", reach_rows, METH_VARARGS, reach_rows_doc},
    {"band_solve", band_solve, METH_VARARGS, band_solve_doc},
    {"cone_head", cone_head, METH_VARARGS, cone_head_doc},
    {"policy_greedy", policy_greedy, METH_VARARGS, policy_greedy_doc},
    {"policy_chain", policy_chain, METH_VARARGS, policy_chain_doc},
    {"cone_local", cone_local, METH_VARARGS, cone_local_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "ltlshield._kernels",
    "Compiled solver kernels (optional; ltlshield/solve/native.py has the numpy fallback).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }

