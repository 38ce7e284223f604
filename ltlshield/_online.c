/* Compiled kernels of the online skip test (optional: built by `pip install` when a C compiler
 * is present; every caller keeps its numpy path, see ltlshield/solve/native.py: online()).
 *
 * A skip test on a product of a few thousand states spends its time in many small array
 * operations (a breadth-first search costs a dozen numpy calls per level); these kernels run
 * two whole stages of it in one call each:
 *
 *   backward_depth  the backward distance from seed states over the reverse graph
 *                   (solve/warm.py: affected_depth, used for the skip test's cone and the
 *                   incremental solves' affected sets);
 *   cone_start      the unbounded cone solve's masks, search and start vector in one call
 *                   (solve/incremental._cone_values);
 *   cone_rows       the affected states' Q rows, V and graph-fixed rows after the cone
 *                   solve in one call (solve/incremental._cone_values);
 *   finite_q        the exact check's Q'_H on the cone (shield/skipbound.py: _recomputed):
 *                   the forward closure of the cone within H - 1 steps over the product rows
 *                   with the changed rows replaced by an overlay, H - 1 Jacobi sweeps over
 *                   its iterated states from V_0, one backup of the cone's rows;
 *   changed_rows    the product rows of the changed MDP rows with the bound's cost, their
 *                   union entries and the overlay (shield/skipbound._changed_product_rows);
 *   rewrite_rows    the product with the changed rows replaced by the overlay, and which
 *                   of them really differ (shield/absorb.apply_rows);
 *   extend_reverse  the reverse graph with the transitions a rewrite gained merged in
 *                   (solve/region_update.extend_reverse);
 *   row_leaves      which product rows have a successor outside a region, and which are
 *                   enabled (solve/region_update._safe_rows, skipbound._region_leavers);
 *   positive_update the positive region after transitions were added, from the previous one
 *                   (solve/region_update.update_positive: the skip test's unbounded cone);
 *   row_estimates   Eq. 7's estimates of some MDP rows from the kept prior and observation
 *                   arrays (shield/online_model.py: OnlineModel.row_estimates);
 *   merge_coo       canonical COO arrays with some rows' entries replaced (the kept
 *                   observations when the store reports rows changed);
 *   same_decisions  whether every Q' within a width of the new Q gives the old allowed sets
 *                   (shield/skipbound._same_decisions: the rule, fallback ties);
 *   fold_pairs      the kept observations with the (row, successor) pairs recorded since
 *                   added, and their integer count array (shield/online_arrays.fold_pairs);
 *   pair_rows       some rows of those arrays with the pairs added, without the fold
 *                   (shield/online_arrays.rows_with_pairs: the skip test's observations);
 *   exact_check     skipbound.decisions_fixed after the changed rows in one call: W's
 *                   leavers, the cone, the bound, Q'_H and the decisions (_exact_compiled);
 *   absorb_rows     absorb.apply_rows in one call: MDP and product rows rewritten, the
 *                   reverse graph extended, W and the almost-sure actions updated;
 *   group_pairs     the recorded pairs grouped per (row, successor), the new ones merged in;
 *   pair_estimates  Eq. 7's estimates of some rows from the prior, the kept observations and
 *                   the grouped pairs in one call (OnlineModel.row_estimates);
 *   row_sums        some rows' sums of the kept observations and grouped pairs by binary
 *                   search (online_base.row_totals: the value check's re-base);
 *   list_put        the value check's base list re-set on some rows (online_base.rebase);
 *   estimate_pairs  group_pairs and pair_estimates in one call into the caller's arrays
 *                   (the skip test's row estimates, online_arrays.EstimateWork);
 *   prior_rows      the prior's pseudo-counts of some rows read from their dicts as
 *                   canonical COO arrays (online_arrays.prior_arrays; holds the GIL);
 *   take_marks      the marked rows of a row-mark array, its marks cleared (RowMarks.take);
 *   put_marks       rows marked in a row-mark array (RowMarks.add);
 *
 * Only the Python buffer protocol is used (no numpy C API).  Every index is checked before it
 * is used (ValueError, never a crash); the loops run without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "_buffers.h"

/* The skip test's kernels (exact_check, skip_absorb) refuse longer horizons, as
   shield/skipbound.py's MAX_HORIZON does: H backups over the cone would outcost a solve. */
#define SKIP_MAX_HORIZON (1LL << 16)

/* int64 items from a buffer or from a C array (the fused kernels' scratch). */
typedef struct {
    const Buf *buf;
    const int64_t *arr;
} Ints;

static inline int64_t ints_at(const Ints *x, Py_ssize_t i) {
    return x->arr ? x->arr[i] : at(x->buf, i);
}




/* ------------------------------------------------------------------ backward_depth */

static const char backward_depth_doc[] =
    "backward_depth(rev_ptr, rev_rows, n_actions, depth, expand=None, steps=-1) -> int\n\n"
    "Breadth-first search backwards from the states with depth[p] == 0 (depth int64[n]: 0 on\n"
    "the seeds, -1 elsewhere; written in place): the predecessors of state p are the states\n"
    "rev_rows[j] // n_actions for j in rev_ptr[p]:rev_ptr[p+1] (the reverse graph of\n"
    "solve/rows.reverse_graph).  A reached state gets its distance; only the seeds and the\n"
    "states with expand[p] (bool[n], None: all) are expanded, and only within steps levels\n"
    "(-1: no limit).  Returns the number of states reached (seeds included).  Depths equal\n"
    "solve/qualitative.affected_depth's; indices are range-checked (ValueError).";

static int bfs_from(const Buf *ptr, const Buf *rows, Py_ssize_t n_a, int64_t *depth,
                    Py_ssize_t n, const unsigned char *expand, int64_t steps, int64_t *queue,
                    Py_ssize_t tail, Py_ssize_t *reached);

static int bfs_back(const Buf *ptr, const Buf *rows, Py_ssize_t n_a, int64_t *depth,
                    Py_ssize_t n, const unsigned char *expand, int64_t steps, int64_t *queue,
                    Py_ssize_t *reached) {
    Py_ssize_t tail = 0;
    for (Py_ssize_t p = 0; p < n; p++) {
        if (depth[p] == 0) queue[tail++] = p;
        else if (depth[p] != -1) return -1;
    }
    return bfs_from(ptr, rows, n_a, depth, n, expand, steps, queue, tail, reached);
}

/* bfs_from with state p's predecessors ending at end[p] (NULL: ptr[p + 1]; a layout with
 * gaps, skip_absorb's). */
static int bfs_ends(const Buf *ptr, const int64_t *end, const Buf *rows, Py_ssize_t n_a,
                    int64_t *depth, Py_ssize_t n, const unsigned char *expand, int64_t steps,
                    int64_t *queue, Py_ssize_t tail, Py_ssize_t *reached);

/* bfs_back from the seeds queue[0:tail] (distinct, depth 0; depth -1 on every other state):
 * no pass over all states.  queue[0:*reached] lists the reached states afterwards. */
static int bfs_from(const Buf *ptr, const Buf *rows, Py_ssize_t n_a, int64_t *depth,
                    Py_ssize_t n, const unsigned char *expand, int64_t steps, int64_t *queue,
                    Py_ssize_t tail, Py_ssize_t *reached) {
    return bfs_ends(ptr, NULL, rows, n_a, depth, n, expand, steps, queue, tail, reached);
}

static int bfs_ends(const Buf *ptr, const int64_t *end, const Buf *rows, Py_ssize_t n_a,
                    int64_t *depth, Py_ssize_t n, const unsigned char *expand, int64_t steps,
                    int64_t *queue, Py_ssize_t tail, Py_ssize_t *reached) {
    Py_ssize_t head = 0, nnz = len_of(rows);
    while (head < tail) {
        int64_t p = queue[head++];
        int64_t d = depth[p];
        if (steps >= 0 && d >= steps) continue;
        if (d > 0 && expand && !expand[p]) continue;
        int64_t lo = at(ptr, p), hi = end ? end[p] : at(ptr, p + 1);
        if (lo < 0 || hi < lo || hi > nnz) return -1;
        for (int64_t j = lo; j < hi; j++) {
            int64_t r = at(rows, j);
            if (r < 0 || r / n_a >= n) return -1;
            int64_t s = r / n_a;
            if (depth[s] < 0) {
                depth[s] = d + 1;
                queue[tail++] = s;
            }
        }
    }
    *reached = tail;
    return 0;
}

static PyObject *backward_depth(PyObject *self, PyObject *args, PyObject *kw) {
    static char *names[] = {"rev_ptr", "rev_rows", "n_actions", "depth", "expand", "steps", NULL};
    PyObject *o_ptr, *o_rows, *o_depth, *o_expand = Py_None;
    Py_ssize_t n_a;
    long long steps = -1;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOnO|OL", names, &o_ptr, &o_rows, &n_a,
                                     &o_depth, &o_expand, &steps))
        return NULL;
    Buf ptr = {0}, rows = {0}, depth = {0}, expand = {0};
    PyObject *result = NULL;
    int64_t *queue = NULL;
    if (get(o_ptr, &ptr, 'i', 0, "rev_ptr") || get(o_rows, &rows, 'i', 0, "rev_rows") ||
        get(o_depth, &depth, 'i', 1, "depth"))
        goto done;
    if (o_expand != Py_None && get(o_expand, &expand, 'b', 0, "expand")) goto done;
    Py_ssize_t n = len_of(&depth);
    if (depth.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "depth: expected an int64 array");
        goto done;
    }
    if (n_a < 1 || len_of(&ptr) != n + 1 || (expand.held && len_of(&expand) != n)) {
        PyErr_SetString(PyExc_ValueError,
                        "backward_depth: expected n_actions >= 1, len(rev_ptr) = len(depth) + 1"
                        " and len(expand) = len(depth)");
        goto done;
    }
    queue = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n > 0 ? n : 1));
    if (!queue) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t reached = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = bfs_back(&ptr, &rows, n_a, (int64_t *)depth.view.buf, n,
                  expand.held ? (const unsigned char *)expand.view.buf : NULL, steps, queue,
                  &reached);
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_SetString(PyExc_ValueError,
                        "backward_depth: index out of range (or depth not 0 / -1)");
        goto done;
    }
    result = PyLong_FromSsize_t(reached);
done:
    free(queue);
    release(&ptr);
    release(&rows);
    release(&depth);
    release(&expand);
    return result;
}

/* ------------------------------------------------------------------ cone_start */

static const char cone_start_doc[] =
    "cone_start(V, seeds, region, positive, rev_ptr, rev_rows, n_actions, todo, depth, y,\n"
    "           affected, cone) -> (int, int, int)\n\n"
    "solve/incremental._cone_values' masks and search before the cone solve, in one call:\n"
    "seeds (bool[n], written) |= (V > 0) != positive; todo = positive & ~region (bool[n]);\n"
    "depth (int64[n]) the backward distance from the seeds expanding the seeds and todo's\n"
    "states (backward_depth's, -1: not reached); y (float64[n]) = V, 1 on region, 0 off\n"
    "positive, clipped to [0, 1] on the cone; affected (int64[n]) the reached states and\n"
    "cone (int64[n]) those of them in todo, ascending.  V float64[n], region / positive\n"
    "bool[n], the reverse graph as backward_depth takes it.  Returns (states in todo,\n"
    "affected states, cone states): the first entries of affected / cone.  Lengths, kinds\n"
    "and every index are checked (ValueError / TypeError).";

static PyObject *cone_start(PyObject *self, PyObject *args) {
    PyObject *o[12];
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOOOOOnOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &n_a,
                          &o[6], &o[7], &o[8], &o[9], &o[10]))
        return NULL;
    Buf v = {0}, seeds = {0}, region = {0}, positive = {0}, ptr = {0}, rows = {0};
    Buf todo = {0}, depth = {0}, y = {0}, affected = {0}, cone = {0};
    const Arg table[] = {
        {o[0], &v, 'd', 0, "V"},           {o[1], &seeds, 'b', 1, "seeds"},
        {o[2], &region, 'b', 0, "region"}, {o[3], &positive, 'b', 0, "positive"},
        {o[4], &ptr, 'i', 0, "rev_ptr"},   {o[5], &rows, 'i', 0, "rev_rows"},
        {o[6], &todo, 'b', 1, "todo"},     {o[7], &depth, 'i', 1, "depth"},
        {o[8], &y, 'd', 1, "y"},           {o[9], &affected, 'i', 1, "affected"},
        {o[10], &cone, 'i', 1, "cone"},
    };
    PyObject *result = NULL;
    int64_t *queue = NULL;
    unsigned char *expand = NULL;
    if (get_all(table, N_ARGS(table))) goto done;
    Py_ssize_t n = len_of(&v);
    if (depth.view.itemsize != 8 || affected.view.itemsize != 8 || cone.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "cone_start: depth, affected and cone must be int64");
        goto done;
    }
    if (n_a < 1 || len_of(&seeds) != n || len_of(&region) != n || len_of(&positive) != n ||
        len_of(&ptr) != n + 1 || len_of(&todo) != n || len_of(&depth) != n ||
        len_of(&y) != n || len_of(&affected) != n || len_of(&cone) != n) {
        PyErr_SetString(PyExc_ValueError,
                        "cone_start: expected n_actions >= 1, len(rev_ptr) = len(V) + 1 and "
                        "every other array of len(V)");
        goto done;
    }
    queue = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n > 0 ? n : 1));
    expand = (unsigned char *)calloc((size_t)(n > 0 ? n : 1), 1);
    if (!queue || !expand) {
        PyErr_NoMemory();
        goto done;
    }
    const double *pv = (const double *)v.view.buf;
    unsigned char *sd = (unsigned char *)seeds.view.buf, *td = (unsigned char *)todo.view.buf;
    const unsigned char *rg = (const unsigned char *)region.view.buf;
    const unsigned char *ps = (const unsigned char *)positive.view.buf;
    int64_t *dp = (int64_t *)depth.view.buf, *af = (int64_t *)affected.view.buf;
    int64_t *cn = (int64_t *)cone.view.buf;
    double *py = (double *)y.view.buf;
    Py_ssize_t n_todo = 0, tail = 0, reached = 0, n_af = 0, n_cone = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < n; p++) {
        int pos = ps[p] != 0, w = rg[p] != 0;
        int s = sd[p] != 0 || ((pv[p] > 0) != pos);
        int t = pos && !w;
        sd[p] = (unsigned char)s;
        td[p] = (unsigned char)t;
        expand[p] = (unsigned char)(s || t);
        n_todo += t;
        dp[p] = s ? 0 : -1;
        if (s) queue[tail++] = p;
        py[p] = pos ? (w ? 1.0 : pv[p]) : 0.0;
    }
    rc = bfs_from(&ptr, &rows, n_a, dp, n, expand, -1, queue, tail, &reached);
    if (!rc) {
        for (Py_ssize_t p = 0; p < n; p++) {
            if (dp[p] < 0) continue;
            af[n_af++] = p;
            if (!td[p]) continue;
            cn[n_cone++] = p;
            double x = py[p]; /* np.clip's: NaN stays */
            py[p] = x < 0.0 ? 0.0 : x > 1.0 ? 1.0 : x;
        }
    }
    Py_END_ALLOW_THREADS
    if (rc != 0) {
        PyErr_SetString(PyExc_ValueError, "cone_start: an index of the reverse graph is out of range");
        goto done;
    }
    result = Py_BuildValue("(nnn)", n_todo, n_af, n_cone);
done:
    free(queue);
    free(expand);
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ cone_rows */

static const char cone_rows_doc[] =
    "cone_rows(row_ptr, succ, prob, n_actions, states, y, region, positive, q, v, loose)\n"
    "    -> None\n\n"
    "solve/incremental._cone_values' rows after the cone solve, in one call: for the states\n"
    "states[j] (int32/int64 in [0, n)) and each action a, q[j * n_actions + a] = the row sum\n"
    "of prob * y[succ] over product row states[j] * n_actions + a (entry order from 0.0: the\n"
    "floats of rows.rows_matvec); v[j] = the largest of them (NaN if one is NaN), 1 when\n"
    "region[states[j]], then 0 when not positive[states[j]]; loose[j * n_actions + a] = the\n"
    "row has a successor in positive and not in region (its value only an iteration fixes).\n"
    "CSR row_ptr int64 (n * n_actions + 1), succ int32/int64, prob float64; y float64[n],\n"
    "region / positive bool[n]; q float64 and loose bool of len(states) * n_actions, v\n"
    "float64[len(states)], writable, none of them sharing memory with an input.  Lengths,\n"
    "kinds, pointer pairs and indices are checked (ValueError / TypeError; the outputs may\n"
    "then be partly written).";

static inline int buffers_overlap(const Buf *x, const Buf *y); /* (below) */

static PyObject *cone_rows(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[10];
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOOnOOOOOOO", &o[0], &o[1], &o[2], &n_a, &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9]))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, states = {0}, y = {0}, region = {0};
    Buf positive = {0}, q = {0}, v = {0}, loose = {0};
    const Arg table[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},     {o[1], &succ, 'i', 0, "succ"},
        {o[2], &prob, 'd', 0, "prob"},       {o[3], &states, 'i', 0, "states"},
        {o[4], &y, 'd', 0, "y"},             {o[5], &region, 'b', 0, "region"},
        {o[6], &positive, 'b', 0, "positive"}, {o[7], &q, 'd', 1, "q"},
        {o[8], &v, 'd', 1, "v"},             {o[9], &loose, 'b', 1, "loose"},
    };
    PyObject *result = NULL;
    if (get_all(table, N_ARGS(table))) goto done;
    Py_ssize_t n = len_of(&y), k = len_of(&states), nnz = len_of(&succ);
    if (ptr.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "cone_rows: row_ptr must be int64");
        goto done;
    }
    if (n_a < 1 || n > PY_SSIZE_T_MAX / n_a - 1 || len_of(&ptr) != n * n_a + 1 ||
        len_of(&prob) != nnz || len_of(&region) != n || len_of(&positive) != n ||
        k > PY_SSIZE_T_MAX / n_a || len_of(&q) != k * n_a || len_of(&v) != k ||
        len_of(&loose) != k * n_a) {
        PyErr_SetString(PyExc_ValueError,
                        "cone_rows: expected n_actions >= 1, len(row_ptr) = len(y) * n_actions + "
                        "1, prob as succ, region / positive of len(y), q / loose of len(states) "
                        "* n_actions, v of len(states)");
        goto done;
    }
    const Buf *outs[3] = {&q, &v, &loose};
    const Buf *ins[7] = {&ptr, &succ, &prob, &states, &y, &region, &positive};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 7; j++)
            if (buffers_overlap(outs[i], ins[j])) goto shared;
        for (int j = i + 1; j < 3; j++)
            if (buffers_overlap(outs[i], outs[j])) goto shared;
    }
    const int64_t *p = (const int64_t *)ptr.view.buf;
    const double *pr = (const double *)prob.view.buf, *py = (const double *)y.view.buf;
    const unsigned char *rg = (const unsigned char *)region.view.buf;
    const unsigned char *ps = (const unsigned char *)positive.view.buf;
    double *pq = (double *)q.view.buf, *pv = (double *)v.view.buf;
    unsigned char *lo_out = (unsigned char *)loose.view.buf;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < k && !bad; j++) {
        int64_t s = at(&states, j);
        if (s < 0 || s >= n) {
            bad = 1;
            break;
        }
        double best = 0.0;
        int nan = 0;
        for (Py_ssize_t a = 0; a < n_a && !bad; a++) {
            int64_t r = s * n_a + a, lo = p[r], hi = p[r + 1];
            if (lo < 0 || hi < lo || hi > nnz) {
                bad = 1;
                break;
            }
            double sum = 0.0;
            unsigned char free_ = 0;
            for (int64_t e = lo; e < hi; e++) {
                int64_t t = at(&succ, e);
                if (t < 0 || t >= n) {
                    bad = 1;
                    break;
                }
                sum += pr[e] * py[t];
                free_ |= ps[t] && !rg[t];
            }
            pq[j * n_a + a] = sum;
            lo_out[j * n_a + a] = free_;
            if (a == 0 || sum > best) best = sum;
            if (sum != sum) nan = 1;
        }
        if (nan) best = NAN; /* (np.max: NaN wins) */
        if (rg[s]) best = 1.0;
        if (!ps[s]) best = 0.0;
        pv[j] = best;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "cone_rows: a state, a row's entries or a successor out of range");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
    goto done;
shared:
    PyErr_SetString(PyExc_ValueError, "cone_rows: an output shares memory with another array");
done:
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ finite_q */

static const char finite_q_doc[] =
    "finite_q(row_ptr, succ, prob, changed, new_ptr, new_col, new_prob, n_actions, cone,\n"
    "         fixed, horizon, out) -> int\n\n"
    "Q'_H of the rows of the states cone (int64, sorted, distinct) into out (float64,\n"
    "len(cone) * n_actions), as shield/skipbound._recomputed computes it: the product rows\n"
    "(row_ptr int64[n * n_actions + 1], succ int32/int64, prob float64) with every row r where\n"
    "changed[r] (bool) replaced by the overlay's entries new_ptr[r]:new_ptr[r+1] of\n"
    "new_col/new_prob; N = the states within horizon - 1 steps forward of the cone; V_0 = 1\n"
    "on states with a non-empty old row, else 0; the states of N with V_0 = 1 and not fixed\n"
    "(bool[n]: kept at V_0) are iterated horizon - 1 Jacobi sweeps (max over the n_actions\n"
    "rows, an empty row counting 0), then one backup of the cone's rows.  Returns |N|.\n"
    "Sums run in row order (numpy's bincount splits them: equal up to rounding).";

typedef struct {
    const Buf *ptr, *succ, *prob, *nptr, *ncol, *nprob;
    const unsigned char *changed;
    Py_ssize_t n, n_a, nnz, nnnz;
    const int64_t *end; /* row r ends at end[r] (a layout with gaps: skip_absorb), NULL: ptr[r + 1] */
} Rows;

/* The entries [*lo, *hi) of row r and whether they are the overlay's; -1 when out of range. */
static inline int row_range(const Rows *g, int64_t r, int64_t *lo, int64_t *hi, int *over) {
    *over = g->changed[r] != 0;
    if (*over) {
        *lo = at(g->nptr, r);
        *hi = at(g->nptr, r + 1);
        return (*lo < 0 || *hi < *lo || *hi > g->nnnz) ? -1 : 0;
    }
    *lo = at(g->ptr, r);
    *hi = g->end ? g->end[r] : at(g->ptr, r + 1);
    return (*lo < 0 || *hi < *lo || *hi > g->nnz) ? -1 : 0;
}

/* V_0 of state c: 1 when its old row has an entry (known does not change), else 0 */
static inline double alive(const Rows *g, int64_t c) {
    if (g->end) { /* (rows in any order: some row not empty) */
        for (int64_t r = c * g->n_a; r < (c + 1) * g->n_a; r++)
            if (g->end[r] > at(g->ptr, r)) return 1.0;
        return 0.0;
    }
    return at(g->ptr, c * g->n_a) < at(g->ptr, (c + 1) * g->n_a) ? 1.0 : 0.0;
}

/* sum_j P'(r, j) x[j], x[j] read where mark[j] and V_0 elsewhere (mark NULL: x everywhere);
 * -1 in *bad when a column is out of range */
static inline double row_sum(const Rows *g, int64_t r, const double *x,
                             const unsigned char *mark, int *bad) {
    int64_t lo, hi;
    int over;
    if (row_range(g, r, &lo, &hi, &over)) {
        *bad = 1;
        return 0.0;
    }
    const Buf *col = over ? g->ncol : g->succ;
    const double *p = (const double *)(over ? g->nprob : g->prob)->view.buf;
    double s = 0.0;
    for (int64_t j = lo; j < hi; j++) {
        int64_t c = at(col, j);
        if (c < 0 || c >= g->n) {
            *bad = 1;
            return 0.0;
        }
        s += p[j] * (mark && !mark[c] ? alive(g, c) : x[c]);
    }
    return s;
}

/* finite_run's scratch in one block of finite_bytes(n) (skip_absorb's kept scratch): the
 * marks (n bytes, rounded up to 8), the queue (n int64), the values and the next sweep's
 * (n doubles each). */
static inline size_t finite_bytes(Py_ssize_t n) {
    size_t n1 = (size_t)(n > 0 ? n : 1);
    return (n1 + 7) / 8 * 8 + 3 * 8 * n1;
}

static int finite_run(const Rows *g, const Ints *cone, Py_ssize_t m, const unsigned char *fixed,
                      int64_t horizon, double *out, Py_ssize_t *closure, void *work) {
    Py_ssize_t n = g->n, n_a = g->n_a;
    size_t n1 = (size_t)(n > 0 ? n : 1);
    unsigned char *mark, *own = NULL; /* (work NULL: one block allocated here) */
    if (!work) work = own = (unsigned char *)malloc(finite_bytes(n));
    if (!work) return -2;
    mark = (unsigned char *)work;
    memset(mark, 0, n1);
    int64_t *queue = (int64_t *)(mark + (n1 + 7) / 8 * 8);
    double *values = (double *)(queue + n1), *next = values + n1;
    int rc = -2, bad = 0;
    Py_ssize_t tail = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t p = ints_at(cone, i);
        if (p < 0 || p >= n) {
            rc = -1;
            goto fail;
        }
        if (!mark[p]) {
            mark[p] = 1;
            queue[tail++] = p;
        }
    }
    /* forward closure, level by level */
    Py_ssize_t level_start = 0;
    for (int64_t k = 0; k < horizon - 1 && level_start < tail; k++) {
        Py_ssize_t level_end = tail;
        for (Py_ssize_t i = level_start; i < level_end; i++) {
            int64_t p = queue[i];
            for (Py_ssize_t a = 0; a < n_a; a++) {
                int64_t lo, hi;
                int over;
                if (row_range(g, p * n_a + a, &lo, &hi, &over)) {
                    rc = -1;
                    goto fail;
                }
                const Buf *col = over ? g->ncol : g->succ;
                for (int64_t j = lo; j < hi; j++) {
                    int64_t c = at(col, j);
                    if (c < 0 || c >= n) {
                        rc = -1;
                        goto fail;
                    }
                    if (!mark[c]) {
                        mark[c] = 1;
                        queue[tail++] = c;
                    }
                }
            }
        }
        level_start = level_end;
    }
    *closure = tail;
    /* V_0 on the closure (the old product's rows decide "alive": known does not change);
     * the states past it are read as V_0 where they are met (row_sum with mark) */
    for (Py_ssize_t i = 0; i < tail; i++) values[queue[i]] = alive(g, queue[i]);
    /* the iterated states: closure, alive, not fixed (compacted in the queue's front) */
    Py_ssize_t n_upd = 0;
    for (Py_ssize_t i = 0; i < tail; i++) {
        int64_t p = queue[i];
        if (values[p] > 0.0 && !fixed[p]) queue[n_upd++] = p;
    }
    if (horizon >= 2 && n_upd) {
        for (int64_t k = 0; k < horizon - 1; k++) {
            for (Py_ssize_t i = 0; i < n_upd; i++) {
                int64_t p = queue[i];
                double best = -INFINITY;
                for (Py_ssize_t a = 0; a < n_a; a++) {
                    double s = row_sum(g, p * n_a + a, values, mark, &bad);
                    if (s > best) best = s;
                }
                next[i] = best;
            }
            if (bad) {
                rc = -1;
                goto fail;
            }
            int moved = 0;
            for (Py_ssize_t i = 0; i < n_upd; i++) {
                moved |= values[queue[i]] != next[i];
                values[queue[i]] = next[i];
            }
            if (!moved) break; /* a fixpoint: every later sweep gives the same floats */
        }
    }
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t p = ints_at(cone, i);
        for (Py_ssize_t a = 0; a < n_a; a++)
            out[i * n_a + a] = row_sum(g, p * n_a + a, values, mark, &bad);
    }
    rc = bad ? -1 : 0;
fail:
    free(own);
    return rc;
}

static PyObject *finite_q(PyObject *self, PyObject *args, PyObject *kw) {
    static char *names[] = {"row_ptr", "succ", "prob", "changed", "new_ptr", "new_col",
                            "new_prob", "n_actions", "cone", "fixed", "horizon", "out", NULL};
    PyObject *o[12];
    Py_ssize_t n_a;
    long long horizon;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOOOOnOOLO", names, &o[0], &o[1], &o[2],
                                     &o[3], &o[4], &o[5], &o[6], &n_a, &o[8], &o[9], &horizon,
                                     &o[11]))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, changed = {0}, nptr = {0}, ncol = {0}, nprob = {0};
    Buf cone = {0}, fixed = {0}, out = {0};
    PyObject *result = NULL;
    if (get(o[0], &ptr, 'i', 0, "row_ptr") || get(o[1], &succ, 'i', 0, "succ") ||
        get(o[2], &prob, 'd', 0, "prob") || get(o[3], &changed, 'b', 0, "changed") ||
        get(o[4], &nptr, 'i', 0, "new_ptr") || get(o[5], &ncol, 'i', 0, "new_col") ||
        get(o[6], &nprob, 'd', 0, "new_prob") || get(o[8], &cone, 'i', 0, "cone") ||
        get(o[9], &fixed, 'b', 0, "fixed") || get(o[11], &out, 'd', 1, "out"))
        goto done;
    Py_ssize_t n = len_of(&fixed), rows = n * (n_a > 0 ? n_a : 1);
    if (n_a < 1 || len_of(&ptr) != rows + 1 || len_of(&changed) != rows ||
        len_of(&nptr) != rows + 1 || len_of(&prob) != len_of(&succ) ||
        len_of(&nprob) != len_of(&ncol) || len_of(&out) != len_of(&cone) * n_a ||
        horizon < 1) {
        PyErr_SetString(PyExc_ValueError,
                        "finite_q: expected n_actions >= 1, horizon >= 1, row_ptr/new_ptr of "
                        "len(fixed) * n_actions + 1, changed of len(fixed) * n_actions, "
                        "matching entry arrays and out of len(cone) * n_actions");
        goto done;
    }
    Rows g = {&ptr, &succ, &prob, &nptr, &ncol, &nprob, (const unsigned char *)changed.view.buf,
              n, n_a, len_of(&succ), len_of(&ncol)};
    Py_ssize_t closure = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    Ints cone_of = {&cone, NULL};
    rc = finite_run(&g, &cone_of, len_of(&cone), (const unsigned char *)fixed.view.buf, horizon,
                    (double *)out.view.buf, &closure, NULL);
    Py_END_ALLOW_THREADS
    if (rc == -2) {
        PyErr_NoMemory();
        goto done;
    }
    if (rc != 0) {
        PyErr_SetString(PyExc_ValueError, "finite_q: index out of range");
        goto done;
    }
    result = PyLong_FromSsize_t(closure);
done:
    release(&ptr);
    release(&succ);
    release(&prob);
    release(&changed);
    release(&nptr);
    release(&ncol);
    release(&nprob);
    release(&cone);
    release(&fixed);
    release(&out);
    return result;
}


/* ------------------------------------------------------------------ rewrite_rows */


static const char rewrite_rows_doc[] =
    "rewrite_rows(row_ptr, succ, prob, prow, new_ptr, new_col, new_prob, out_ptr, out_succ,\n"
    "             out_prob, differs) -> None\n\n"
    "The CSR (row_ptr int64, succ int32/int64, prob) with the rows prow (int64, ascending,\n"
    "distinct) replaced by the overlay's entries new_ptr[r]:new_ptr[r+1] of new_col/new_prob\n"
    "(new_ptr over all rows, or with len(prow) + 1 entries: one per replaced row, the new\n"
    "entries concatenated in row order), into out_ptr (int64, len(row_ptr)), out_succ (succ's item size)\n"
    "and out_prob (sized for the result); differs[k] (bool): row prow[k]'s new entries differ\n"
    "from its old ones (length, a successor, or a probability bit for bit).";

/* rewrite_rows' loop: the CSR (ptr over n_rows rows, succ, pv of nnz entries) with the rows
 * prow[0:k] (ascending) replaced by the entries nptr[r]:nptr[r+1] (per_row) or
 * nptr[i]:nptr[i+1] of ncol/nv (n_new entries), into op/osucc/ov (room for n_out entries);
 * differs[i]: row prow[i] changed.  0 with the entries written in *m_out, or -1. */
static int rewrite_core(const Buf *ptr, const Buf *succ, const double *pv, Py_ssize_t n_rows,
                        const Ints *prow, Py_ssize_t k, const Ints *nptr, int per_row,
                        const Buf *ncol, const double *nv, int64_t *op, const Buf *osucc,
                        double *ov, Py_ssize_t n_out, unsigned char *df, Py_ssize_t *m_out) {
    Py_ssize_t m = 0, isz = succ->view.itemsize, nnz = len_of(succ), n_new = len_of(ncol);
    int64_t r0 = 0, prev = -1; /* rows [r0, r) are copied as one block */
    const char *sb = (const char *)succ->view.buf;
    char *ob = (char *)osucc->view.buf;
    op[0] = 0;
    for (Py_ssize_t i = 0; i <= k; i++) {
        int64_t r = i < k ? ints_at(prow, i) : n_rows;
        if (r <= prev || r > n_rows || (i < k && r == n_rows)) return -1;
        if (r0 < r) { /* untouched rows: one block copy, their pointers shifted */
            int64_t lo = at(ptr, r0), hi = at(ptr, r);
            if (lo < 0 || hi < lo || hi > nnz || m + (hi - lo) > n_out) return -1;
            int64_t shift = m - lo; /* (values copied, not indices: no check needed) */
            if (ptr->view.itemsize == 8) {
                const int64_t *ip = (const int64_t *)ptr->view.buf;
                for (int64_t q = r0; q < r; q++) op[q + 1] = ip[q + 1] + shift;
            } else {
                for (int64_t q = r0; q < r; q++) op[q + 1] = at(ptr, q + 1) + shift;
            }
            memcpy(ob + m * isz, sb + lo * isz, (size_t)((hi - lo) * isz));
            memcpy(ov + m, pv + lo, (size_t)(hi - lo) * sizeof(double));
            m += hi - lo;
        }
        if (i == k) break;
        int64_t lo = at(ptr, r), hi = at(ptr, r + 1);
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        if (lo < 0 || hi < lo || hi > nnz || a < 0 || b < a || b > n_new ||
            m + (b - a) > n_out)
            return -1;
        int differ = (b - a) != (hi - lo);
        for (int64_t j = 0; j < b - a; j++) {
            int64_t c = at(ncol, a + j);
            double x = nv[a + j];
            if (!differ && (c != at(succ, lo + j) || memcmp(&x, &pv[lo + j], 8) != 0))
                differ = 1;
            put(osucc, m, c);
            ov[m++] = x;
        }
        op[r + 1] = m;
        df[i] = (unsigned char)differ;
        prev = r;
        r0 = r + 1;
    }
    *m_out = m;
    return 0;
}

static PyObject *rewrite_rows(PyObject *self, PyObject *args) {
    PyObject *o[11];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9], &o[10]))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, prow = {0}, nptr = {0}, ncol = {0}, nprob = {0};
    Buf optr = {0}, osucc = {0}, oprob = {0}, diff = {0};
    const Arg table[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},   {o[1], &succ, 'i', 0, "succ"},
        {o[2], &prob, 'd', 0, "prob"},     {o[3], &prow, 'i', 0, "prow"},
        {o[4], &nptr, 'i', 0, "new_ptr"},  {o[5], &ncol, 'i', 0, "new_col"},
        {o[6], &nprob, 'd', 0, "new_prob"}, {o[7], &optr, 'i', 1, "out_ptr"},
        {o[8], &osucc, 'i', 1, "out_succ"}, {o[9], &oprob, 'd', 1, "out_prob"},
        {o[10], &diff, 'b', 1, "differs"},
    };
    PyObject *result = NULL;
    if (get_all(table, N_ARGS(table))) goto done;
    Py_ssize_t n_rows = len_of(&ptr) - 1, k = len_of(&prow), nnz = len_of(&succ);
    Py_ssize_t n_out = len_of(&osucc), n_new = len_of(&ncol);
    int per_row = len_of(&nptr) == n_rows + 1; /* else one pointer per replaced row */
    if (n_rows < 0 || (!per_row && len_of(&nptr) != k + 1) || len_of(&optr) != n_rows + 1 ||
        optr.view.itemsize != 8 || osucc.view.itemsize != succ.view.itemsize ||
        len_of(&oprob) != n_out || len_of(&prob) != nnz || len_of(&nprob) != n_new ||
        len_of(&diff) != k) {
        PyErr_SetString(PyExc_ValueError, "rewrite_rows: array lengths or dtypes do not match");
        goto done;
    }
    Ints rows_of = {&prow, NULL}, ptr_of = {&nptr, NULL};
    Py_ssize_t m = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = rewrite_core(&ptr, &succ, (const double *)prob.view.buf, n_rows, &rows_of, k, &ptr_of,
                      per_row, &ncol, (const double *)nprob.view.buf, (int64_t *)optr.view.buf,
                      &osucc, (double *)oprob.view.buf, n_out, (unsigned char *)diff.view.buf,
                      &m);
    Py_END_ALLOW_THREADS
    if (rc || m != n_out) {
        PyErr_SetString(PyExc_ValueError,
                        "rewrite_rows: an index is out of range, prow not ascending within the "
                        "rows, or the outputs not of the result's size");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ extend_reverse */

static const char extend_reverse_doc[] =
    "extend_reverse(ptr, rows, targets, new_rows, out_ptr, out_rows) -> None\n\n"
    "The reverse graph (ptr int64[n_old + 1], rows: predecessor rows per state, ascending)\n"
    "with the transitions (targets[i] <- new_rows[i]), sorted by (target, row), merged in\n"
    "(old rows first on a tie) and grown to len(out_ptr) - 1 states; out_rows has rows'\n"
    "item size and len(rows) + len(new_rows) entries.";

/* extend_reverse's merge: the reverse graph (ptr over n_old states, rows) with the k
 * transitions (tg[i] <- nr[i]), sorted by (target, row), merged in, grown to n states, into
 * op (n + 1) / orows (room for n_out).  0 with the entries written in *m_out, or -1. */
static int extend_core(const Buf *ptr, const Buf *rows, Py_ssize_t n_old, Py_ssize_t n,
                       const Ints *tg, const Ints *nr, Py_ssize_t k, int64_t *op,
                       const Buf *orows, Py_ssize_t n_out, Py_ssize_t *m_out) {
    Py_ssize_t isz = rows->view.itemsize, nnz = len_of(rows);
    const char *rb = (const char *)rows->view.buf;
    char *ob = (char *)orows->view.buf;
    Py_ssize_t m = 0, i = 0;
    int64_t r0 = 0, last_t = -1, last_r = INT64_MIN;
    op[0] = 0;
    while (r0 <= n) {
        int64_t t = i < k ? ints_at(tg, i) : n; /* the next state with new predecessors */
        if (t < r0 || t > n) return -1;
        int64_t stop = t < n_old ? t : n_old; /* untouched old states [r0, stop) */
        if (r0 < stop) {
            int64_t lo = at(ptr, r0), hi = at(ptr, stop), shift = m - lo;
            if (lo < 0 || hi < lo || hi > nnz || m + (hi - lo) > n_out) return -1;
            for (int64_t q = r0; q < stop; q++) op[q + 1] = at(ptr, q + 1) + shift;
            memcpy(ob + m * isz, rb + lo * isz, (size_t)((hi - lo) * isz));
            m += hi - lo;
        }
        for (int64_t q = stop > r0 ? stop : r0; q < t; q++) op[q + 1] = m; /* new, none */
        if (t == n) break;
        int64_t lo = t < n_old ? at(ptr, t) : 0, hi = t < n_old ? at(ptr, t + 1) : 0;
        if (lo < 0 || hi < lo || hi > nnz) return -1;
        Py_ssize_t j = i;
        while (j < k && ints_at(tg, j) == t) j++;
        Py_ssize_t a = lo, b = i; /* merge old [lo, hi) and new [i, j) */
        while (a < hi || b < j) {
            int64_t x = a < hi ? at(rows, a) : INT64_MAX, y = b < j ? ints_at(nr, b) : INT64_MAX;
            if (b < j && (t != last_t ? 0 : y < last_r)) return -1;
            if (m >= n_out) return -1;
            if (a < hi && x <= y) {
                put(orows, m++, x);
                a++;
            } else {
                last_t = t;
                last_r = y;
                put(orows, m++, y);
                b++;
            }
        }
        op[t + 1] = m;
        i = j;
        r0 = t + 1;
        if (i < k && ints_at(tg, i) <= t) return -1;
    }
    *m_out = m;
    return 0;
}

static PyObject *extend_reverse(PyObject *self, PyObject *args) {
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    Buf ptr = {0}, rows = {0}, tg = {0}, nr = {0}, optr = {0}, orows = {0};
    const Arg table[] = {
        {o[0], &ptr, 'i', 0, "ptr"},          {o[1], &rows, 'i', 0, "rows"},
        {o[2], &tg, 'i', 0, "targets"},       {o[3], &nr, 'i', 0, "new_rows"},
        {o[4], &optr, 'i', 1, "out_ptr"},     {o[5], &orows, 'i', 1, "out_rows"},
    };
    PyObject *result = NULL;
    if (get_all(table, N_ARGS(table))) goto done;
    Py_ssize_t n_old = len_of(&ptr) - 1, n = len_of(&optr) - 1, nnz = len_of(&rows);
    Py_ssize_t k = len_of(&tg), n_out = len_of(&orows);
    if (n_old < 0 || n < n_old || len_of(&nr) != k || n_out != nnz + k ||
        optr.view.itemsize != 8 || orows.view.itemsize != rows.view.itemsize ||
        at(&ptr, 0) != 0 || at(&ptr, n_old) != nnz) {
        PyErr_SetString(PyExc_ValueError, "extend_reverse: array lengths or dtypes do not match");
        goto done;
    }
    Ints t_of = {&tg, NULL}, r_of = {&nr, NULL};
    Py_ssize_t m = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = extend_core(&ptr, &rows, n_old, n, &t_of, &r_of, k, (int64_t *)optr.view.buf, &orows,
                     n_out, &m);
    Py_END_ALLOW_THREADS
    if (rc || m != n_out) {
        PyErr_SetString(PyExc_ValueError,
                        "extend_reverse: targets/new_rows not sorted by (target, row), an index "
                        "out of range, or out_rows of the wrong size");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ row_leaves */

static const char row_leaves_doc[] =
    "row_leaves(row_ptr, succ, region, rows, leaves, enabled) -> None\n\n"
    "For each product row rows[i]: leaves[i] = some successor (succ[row_ptr[r]:row_ptr[r+1]])\n"
    "lies outside region (bool[n]); enabled[i] = the row has an entry.";

static PyObject *row_leaves(PyObject *self, PyObject *args) {
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    Buf ptr = {0}, succ = {0}, region = {0}, rows = {0}, lv = {0}, en = {0};
    PyObject *result = NULL;
    if (get(o[0], &ptr, 'i', 0, "row_ptr") || get(o[1], &succ, 'i', 0, "succ") ||
        get(o[2], &region, 'b', 0, "region") || get(o[3], &rows, 'i', 0, "rows") ||
        get(o[4], &lv, 'b', 1, "leaves") || get(o[5], &en, 'b', 1, "enabled"))
        goto done;
    Py_ssize_t n_rows = len_of(&ptr) - 1, k = len_of(&rows), nnz = len_of(&succ);
    Py_ssize_t n = len_of(&region);
    if (n_rows < 0 || len_of(&lv) != k || len_of(&en) != k) {
        PyErr_SetString(PyExc_ValueError, "row_leaves: expected one output per row");
        goto done;
    }
    const unsigned char *reg = (const unsigned char *)region.view.buf;
    unsigned char *l = (unsigned char *)lv.view.buf, *e = (unsigned char *)en.view.buf;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < k && !bad; i++) {
        int64_t r = at(&rows, i);
        if (r < 0 || r >= n_rows) {
            bad = 1;
            break;
        }
        int64_t lo = at(&ptr, r), hi = at(&ptr, r + 1);
        if (lo < 0 || hi < lo || hi > nnz) {
            bad = 1;
            break;
        }
        unsigned char out = 0;
        for (int64_t j = lo; j < hi; j++) {
            int64_t c = at(&succ, j);
            if (c < 0 || c >= n) {
                bad = 1;
                break;
            }
            if (!reg[c]) {
                out = 1;
                break;
            }
        }
        l[i] = out;
        e[i] = hi > lo;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "row_leaves: an index is out of range");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release(&ptr);
    release(&succ);
    release(&region);
    release(&rows);
    release(&lv);
    release(&en);
    return result;
}

/* ------------------------------------------------------------------ mask scans */

/* The first s in [from, n) with a[s] != 0 and b[s] == 0, or n: eight bytes at a time (a word
 * with no byte a & ~b nonzero has no such s; the bytes of one that has are checked). */
static Py_ssize_t next_without(const unsigned char *a, const unsigned char *b, Py_ssize_t from,
                               Py_ssize_t n) {
    Py_ssize_t s = from;
    for (;;) {
        for (; s + 8 <= n; s += 8) {
            uint64_t wa, wb;
            memcpy(&wa, a + s, 8);
            memcpy(&wb, b + s, 8);
            if (wa & ~wb) break;
        }
        Py_ssize_t end = s + 8 < n ? s + 8 : n;
        for (; s < end; s++)
            if (a[s] && !b[s]) return s;
        if (s >= n) return n;
    }
}

/* The first s in [from, n) with a[s] != 0 and (b NULL or b[s] != 0), or n: eight bytes at a
 * time (a word of a, or of b, with no byte set holds no such s). */
static Py_ssize_t next_both(const unsigned char *a, const unsigned char *b, Py_ssize_t from,
                            Py_ssize_t n) {
    Py_ssize_t s = from;
    for (;;) {
        for (; s + 8 <= n; s += 8) {
            uint64_t wa, wb = 1;
            memcpy(&wa, a + s, 8);
            if (b) memcpy(&wb, b + s, 8);
            if (wa && wb) break;
        }
        Py_ssize_t end = s + 8 < n ? s + 8 : n;
        for (; s < end; s++)
            if (a[s] && (!b || b[s])) return s;
        if (s >= n) return n;
    }
}

/* ------------------------------------------------------------------ positive_update */

static const char positive_update_doc[] =
    "positive_update(row_ptr, succ, previous_positive, previous_region, region, changed,\n"
    "                rev_ptr, rev_rows, n_actions, out) -> bool\n\n"
    "solve/region_update.update_positive in one call: the positive region (states with a\n"
    "path into W) of a product (row_ptr int64[n * n_actions + 1], succ) that only gained\n"
    "transitions, from the previous product's (previous_positive, previous_region: bool of\n"
    "its n_old <= n states; region W and changed: bool[n]; the new reverse graph rev_ptr\n"
    "int64[n + 1], rev_rows).  False (out not written) when a state that left W is not shown\n"
    "to reach the new W through such states (_leavers_positive's rounds); else True with the\n"
    "region in out (bool[n]): the previous one, W, the changed states with a successor in\n"
    "those, and every state reaching the states added, as the numpy lines have it.";

typedef struct {
    const Buf *ptr, *succ, *rrows;
    const int64_t *rptr;
    const unsigned char *ppos, *preg, *reg, *chg;
    unsigned char *pos;
    Py_ssize_t n, n_old, n_a, nnz, rnnz;
} PosUpdate;

/* Whether some row of state s has a successor c with mark[c] == want; -1 on an index out of
 * range. */
static int state_reaches(const PosUpdate *x, int64_t s, const unsigned char *mark, int want) {
    for (Py_ssize_t a = 0; a < x->n_a; a++) {
        int64_t r = s * x->n_a + a, lo = at(x->ptr, r), hi = at(x->ptr, r + 1);
        if (lo < 0 || hi < lo || hi > x->nnz) return -1;
        for (int64_t j = lo; j < hi; j++) {
            int64_t c = at(x->succ, j);
            if (c < 0 || c >= x->n) return -1;
            if ((mark[c] != 0) == want) return 1;
        }
    }
    return 0;
}

/* 1: done (pos written), 0: a leaver not shown positive, -1: an index out of range.
 * scratch: 2 * n int64, marks: n bytes. */
static int positive_run(const PosUpdate *x, int64_t *todo, int64_t *queue, unsigned char *unsure) {
    /* (locals: the byte stores below may alias anything, so fields would be re-read) */
    const Py_ssize_t n = x->n, n_old = x->n_old, n_a = x->n_a;
    const unsigned char *restrict preg = x->preg, *restrict reg = x->reg;
    const unsigned char *restrict chg = x->chg;
    unsigned char *restrict pos = x->pos;
    Py_ssize_t n_todo = 0;
    for (Py_ssize_t s = next_without(preg, reg, 0, n_old); s < n_old;
         s = next_without(preg, reg, s + 1, n_old))
        todo[n_todo++] = s; /* the states that left W */
    if (n_todo) { /* rounds: some row reaches W or a leaver found in an earlier round */
        for (Py_ssize_t s = 0; s < n; s++) unsure[s] = reg[s] == 0;
        while (n_todo) {
            Py_ssize_t kept = 0, found = 0;
            for (Py_ssize_t i = 0; i < n_todo; i++) {
                int hit = state_reaches(x, todo[i], unsure, 0);
                if (hit < 0) return -1;
                if (hit) queue[found++] = todo[i];
                else todo[kept++] = todo[i];
            }
            if (!found) return 0;
            for (Py_ssize_t i = 0; i < found; i++) unsure[queue[i]] = 0;
            n_todo = kept;
        }
    }
    Py_ssize_t size = 0;
    memcpy(pos, x->ppos, (size_t)n_old);
    if (n > n_old) memset(pos + n_old, 0, (size_t)(n - n_old));
    for (Py_ssize_t s = next_without(reg, pos, 0, n); s < n; s = next_without(reg, pos, s + 1, n))
        queue[size++] = s; /* the states that joined W */
    for (Py_ssize_t s = 0; s < n; s++) pos[s] |= reg[s];
    Py_ssize_t joined = size;
    /* the changed states outside pos with a successor in it */
    for (Py_ssize_t s = next_without(chg, pos, 0, n); s < n; s = next_without(chg, pos, s + 1, n)) {
        int hit = state_reaches(x, s, pos, 1);
        if (hit < 0) return -1;
        if (hit) queue[size++] = s;
    }
    for (Py_ssize_t i = joined; i < size; i++) pos[queue[i]] = 1;
    const int64_t *rptr = x->rptr;
    const Py_ssize_t rnnz = x->rnnz;
    for (Py_ssize_t head = 0; head < size; head++) { /* backwards from the states added */
        int64_t t = queue[head], lo = rptr[t], hi = rptr[t + 1];
        if (lo < 0 || hi < lo || hi > rnnz) return -1;
        for (int64_t j = lo; j < hi; j++) {
            int64_t r = at(x->rrows, j);
            if (r < 0 || r >= (int64_t)n * n_a) return -1;
            int64_t p = r / n_a;
            if (!pos[p]) {
                pos[p] = 1;
                queue[size++] = p; /* (each state at most once: size <= n) */
            }
        }
    }
    return 1;
}

static PyObject *positive_update(PyObject *self, PyObject *args) {
    PyObject *o[9], *o_out;
    long long n_a = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOOOLO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &n_a, &o_out))
        return NULL;
    o[8] = o_out;
    Buf ptr = {0}, succ = {0}, ppos = {0}, preg = {0}, reg = {0}, chg = {0}, rptr = {0};
    Buf rrows = {0}, out = {0};
    const Arg table[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},
        {o[1], &succ, 'i', 0, "succ"},
        {o[2], &ppos, 'b', 0, "previous_positive"},
        {o[3], &preg, 'b', 0, "previous_region"},
        {o[4], &reg, 'b', 0, "region"},
        {o[5], &chg, 'b', 0, "changed"},
        {o[6], &rptr, 'i', 0, "rev_ptr"},
        {o[7], &rrows, 'i', 0, "rev_rows"},
        {o[8], &out, 'b', 1, "out"},
    };
    PyObject *result = NULL;
    int64_t *scratch = NULL; /* todo and queue (n each), then the unsure marks (n bytes) */
    if (get_all(table, N_ARGS(table))) goto done;
    Py_ssize_t n = len_of(&reg), n_old = len_of(&ppos);
    if (n_a < 1 || n_old > n || len_of(&preg) != n_old || len_of(&chg) != n ||
        len_of(&out) != n || len_of(&ptr) != n * (Py_ssize_t)n_a + 1 ||
        len_of(&rptr) != n + 1 || ptr.view.itemsize != 8 || rptr.view.itemsize != 8) {
        PyErr_SetString(PyExc_ValueError, "positive_update: array lengths or dtypes do not match");
        goto done;
    }
    const Buf *masks[] = {&ppos, &preg, &reg, &chg};
    const char *o_lo = (const char *)out.view.buf, *o_hi = o_lo + out.view.len;
    for (size_t i = 0; i < 4; i++) { /* (out is written while the masks are read) */
        const char *lo = (const char *)masks[i]->view.buf, *hi = lo + masks[i]->view.len;
        if (lo < o_hi && o_lo < hi) {
            PyErr_SetString(PyExc_ValueError, "positive_update: out overlaps an input");
            goto done;
        }
    }
    scratch = (int64_t *)malloc(sizeof(int64_t) * 2 * (size_t)n + (size_t)n + 1);
    if (!scratch) {
        PyErr_NoMemory();
        goto done;
    }
    PosUpdate x = {&ptr, &succ, &rrows, (const int64_t *)rptr.view.buf,
                   (const unsigned char *)ppos.view.buf, (const unsigned char *)preg.view.buf,
                   (const unsigned char *)reg.view.buf, (const unsigned char *)chg.view.buf,
                   (unsigned char *)out.view.buf, n, n_old, (Py_ssize_t)n_a, len_of(&succ),
                   len_of(&rrows)};
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = positive_run(&x, scratch, scratch + n, (unsigned char *)(scratch + 2 * n));
    Py_END_ALLOW_THREADS
    result = rc < 0 ? PyErr_Format(PyExc_ValueError, "positive_update: an index is out of range")
                    : PyBool_FromLong(rc); /* (PyErr_Format returns NULL) */
done:
    free(scratch);
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ row_estimates */

static const char row_estimates_doc[] =
    "row_estimates(pj, pv, oj, ow, p_lo, p_hi, o_lo, o_hi, owner, succ, prob) -> int\n\n"
    "The estimates (Eq. 7) of k rows from two canonical COO arrays, the prior's (successors\n"
    "pj, weights pv) and the observations' (oj, ow): row i has the prior entries\n"
    "p_lo[i]:p_hi[i] and the observed ones o_lo[i]:o_hi[i], each ascending by successor.\n"
    "Observations of weight <= 0 are left out; a successor in both gets prior + observation;\n"
    "successors of total weight <= 0 are left out; the rest are divided by the row's sum\n"
    "(summed in successor order).  Writes the entries (row position i, successor,\n"
    "probability) into owner/succ (int64) and prob (float64), which must have room for all\n"
    "gathered entries; returns their number.  As OnlineModel.row_estimates' numpy path, bit\n"
    "for bit.";

static PyObject *row_estimates(PyObject *self, PyObject *args) {
    PyObject *o[11];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9], &o[10]))
        return NULL;
    Buf pj = {0}, pv = {0}, oj = {0}, ow = {0}, plo = {0}, phi = {0}, olo = {0}, ohi = {0};
    Buf owner = {0}, succ = {0}, prob = {0};
    PyObject *result = NULL;
    if (get(o[0], &pj, 'i', 0, "pj") || get(o[1], &pv, 'd', 0, "pv") ||
        get(o[2], &oj, 'i', 0, "oj") || get(o[3], &ow, 'd', 0, "ow") ||
        get(o[4], &plo, 'i', 0, "p_lo") || get(o[5], &phi, 'i', 0, "p_hi") ||
        get(o[6], &olo, 'i', 0, "o_lo") || get(o[7], &ohi, 'i', 0, "o_hi") ||
        get(o[8], &owner, 'i', 1, "owner") || get(o[9], &succ, 'i', 1, "succ") ||
        get(o[10], &prob, 'd', 1, "prob"))
        goto done;
    Py_ssize_t k = len_of(&plo), cap = len_of(&prob);
    if (len_of(&phi) != k || len_of(&olo) != k || len_of(&ohi) != k || len_of(&pv) != len_of(&pj) ||
        len_of(&ow) != len_of(&oj) || len_of(&owner) < cap || len_of(&succ) < cap ||
        owner.view.itemsize != 8 || succ.view.itemsize != 8) {
        PyErr_SetString(PyExc_ValueError,
                        "row_estimates: expected one p_lo/p_hi/o_lo/o_hi per row, matching "
                        "entry arrays and int64 owner/succ as long as prob");
        goto done;
    }
    const double *pw = (const double *)pv.view.buf, *w = (const double *)ow.view.buf;
    int64_t *out_o = (int64_t *)owner.view.buf, *out_s = (int64_t *)succ.view.buf;
    double *out_p = (double *)prob.view.buf;
    Py_ssize_t np_ = len_of(&pj), no = len_of(&oj), m = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < k && !bad; i++) {
        int64_t a = at(&plo, i), a_end = at(&phi, i), b = at(&olo, i), b_end = at(&ohi, i);
        if (a < 0 || a_end < a || a_end > np_ || b < 0 || b_end < b || b_end > no) {
            bad = 1;
            break;
        }
        Py_ssize_t first = m;
        int64_t last = INT64_MIN;
        while (a < a_end || b < b_end) {
            if (b < b_end && !(w[b] > 0)) { /* dropped before the merge */
                b++;
                continue;
            }
            int64_t ja = a < a_end ? at(&pj, a) : INT64_MAX;
            int64_t jb = b < b_end ? at(&oj, b) : INT64_MAX;
            int64_t j = ja < jb ? ja : jb;
            double x;
            if (ja == jb) {
                x = pw[a++] + w[b++];
            } else if (ja < jb) {
                x = pw[a++];
            } else {
                x = w[b++];
            }
            if (j <= last) { /* not canonical */
                bad = 1;
                break;
            }
            last = j;
            if (!(x > 0)) continue;
            if (m >= cap) {
                bad = 1;
                break;
            }
            out_o[m] = i;
            out_s[m] = j;
            out_p[m++] = x;
        }
        double total = 0.0;
        for (Py_ssize_t e = first; e < m; e++) total += out_p[e];
        for (Py_ssize_t e = first; e < m; e++) out_p[e] = out_p[e] / total;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "row_estimates: entry ranges out of bounds, successors not ascending, or "
                        "too little room in the outputs");
        goto done;
    }
    result = PyLong_FromSsize_t(m);
done:
    release(&pj);
    release(&pv);
    release(&oj);
    release(&ow);
    release(&plo);
    release(&phi);
    release(&olo);
    release(&ohi);
    release(&owner);
    release(&succ);
    release(&prob);
    return result;
}

/* ------------------------------------------------------------------ merge_coo */

static const char merge_coo_doc[] =
    "merge_coo(r, j, w, rows, nr, nj, nw, out_r, out_j, out_w) -> None\n\n"
    "The COO arrays (r ascending row per entry, j, w) with every entry of the rows rows\n"
    "(ascending, distinct) dropped and the entries (nr ascending, all in rows, nj, nw) put in\n"
    "their place: before the first kept entry of a later row, as online_model._merge_rows\n"
    "does.  out_* must have exactly the kept + new entries; r/nr/out_r int64, j/nj/out_j and\n"
    "w/nw/out_w one item size each (copied by bytes).";

static PyObject *merge_coo(PyObject *self, PyObject *args) {
    PyObject *o[10];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9]))
        return NULL;
    Buf r = {0}, j = {0}, w = {0}, rows = {0}, nr = {0}, nj = {0}, nw = {0};
    Buf orr = {0}, oj = {0}, ow = {0};
    PyObject *result = NULL;
    if (get(o[0], &r, 'i', 0, "r") || get(o[1], &j, '*', 0, "j") || get(o[2], &w, '*', 0, "w") ||
        get(o[3], &rows, 'i', 0, "rows") || get(o[4], &nr, 'i', 0, "nr") ||
        get(o[5], &nj, '*', 0, "nj") || get(o[6], &nw, '*', 0, "nw") ||
        get(o[7], &orr, 'i', 1, "out_r") || get(o[8], &oj, '*', 1, "out_j") ||
        get(o[9], &ow, '*', 1, "out_w"))
        goto done;
    Py_ssize_t n = len_of(&r), k = len_of(&nr), n_rows = len_of(&rows), n_out = len_of(&orr);
    Py_ssize_t js = j.view.itemsize, ws = w.view.itemsize;
    if (len_of(&j) != n || len_of(&w) != n || len_of(&nj) != k || len_of(&nw) != k ||
        len_of(&oj) != n_out || len_of(&ow) != n_out || nj.view.itemsize != js ||
        oj.view.itemsize != js || nw.view.itemsize != ws || ow.view.itemsize != ws ||
        orr.view.itemsize != 8) {
        PyErr_SetString(PyExc_ValueError,
                        "merge_coo: expected matching lengths and item sizes (int64 out_r)");
        goto done;
    }
    const char *jb = (const char *)j.view.buf, *wb = (const char *)w.view.buf;
    const char *njb = (const char *)nj.view.buf, *nwb = (const char *)nw.view.buf;
    int64_t *outr = (int64_t *)orr.view.buf;
    char *ojb = (char *)oj.view.buf, *owb = (char *)ow.view.buf;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t cursor = 0, q = 0, m = 0;
    const int64_t *rr = r.view.itemsize == 8 ? (const int64_t *)r.view.buf : NULL;
    int64_t prev_row = INT64_MIN;
#define COPY_OLD(LO, HI)                                                                      \
    do {                                                                                      \
        Py_ssize_t c_ = (HI) - (LO);                                                          \
        if (c_ > 0) {                                                                         \
            if (m + c_ > n_out) {                                                             \
                bad = 1;                                                                      \
                break;                                                                        \
            }                                                                                 \
            if (rr) memcpy(outr + m, rr + (LO), (size_t)c_ * 8);                              \
            else for (Py_ssize_t e_ = 0; e_ < c_; e_++) outr[m + e_] = at(&r, (LO) + e_);      \
            memcpy(ojb + m * js, jb + (LO) * js, (size_t)(c_ * js));                          \
            memcpy(owb + m * ws, wb + (LO) * ws, (size_t)(c_ * ws));                          \
            m += c_;                                                                          \
        }                                                                                     \
    } while (0)
    for (Py_ssize_t t = 0; t < n_rows && !bad; t++) {
        int64_t row = at(&rows, t);
        if (row <= prev_row) {
            bad = 1;
            break;
        }
        prev_row = row;
        Py_ssize_t lo = cursor, hi = n; /* the first entry of row >= row, in [cursor, n) */
        while (lo < hi) {
            Py_ssize_t mid = lo + (hi - lo) / 2;
            if (at(&r, mid) < row) lo = mid + 1;
            else hi = mid;
        }
        Py_ssize_t end = lo;
        while (end < n && at(&r, end) == row) end++;
        COPY_OLD(cursor, lo);
        if (bad) break;
        while (q < k && at(&nr, q) == row) {
            if (m >= n_out) {
                bad = 1;
                break;
            }
            outr[m] = row;
            memcpy(ojb + m * js, njb + q * js, (size_t)js);
            memcpy(owb + m * ws, nwb + q * ws, (size_t)ws);
            m++;
            q++;
        }
        cursor = end;
    }
    if (!bad) COPY_OLD(cursor, n);
#undef COPY_OLD
    if (q != k) bad = 1; /* a new entry of a row not in rows, or new rows not ascending */
    if (m != n_out) bad = 1;
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "merge_coo: rows not ascending, or out_* not of the kept + new entries");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release(&r);
    release(&j);
    release(&w);
    release(&rows);
    release(&nr);
    release(&nj);
    release(&nw);
    release(&orr);
    release(&oj);
    release(&ow);
    return result;
}

/* ------------------------------------------------------------------ changed_rows */

static const char changed_rows_doc[] =
    "changed_rows(inputs, outputs) -> (int, int, int)\n\n"
    "shield/skipbound._changed_product_rows in one pass.  inputs = (mdp_ptr, mdp_succ,\n"
    "mdp_prob, known, rows, new_owner, new_succ, new_prob, sorted_keys, sorted_index, next_q,\n"
    "V, n_q, n_actions, initial[, starts]) (starts: int64[n_s + 1], where each MDP state's\n"
    "sorted keys begin, np.searchsorted(sorted_keys, arange(n_s + 1) * n_q): a product state is\n"
    "then found by a short scan instead of a binary search; the keys read are compared, so a\n"
    "wrong table costs searches, never a wrong state); outputs = (prow, which, cost, half_d, e_row, e_succ, grows,\n"
    "e_prob, changed, new_ptr, new_col, new_prob), sized for every product row (rows x n_q)\n"
    "and entry (their union entries x n_q); changed (bool) must be all False; new_ptr (one\n"
    "entry per product row + 1) is written only at r and r + 1 of every changed row r and at\n"
    "its end (the overlay's size): a sparse pointer, read only where changed.  Per changed\n"
    "MDP row the union of the old and new successors (ascending, old before new on a tie;\n"
    "sums in that order), d its L1 change; per product row (s, q) of it (q ascending) its union entries with the product successor ((succ, next q), or the\n"
    "restart (succ, initial) when the row violates), cost d/2 (1 - min V over the live\n"
    "successors) and d/2 (0 when violating).  Returns (0, product rows, entries), or (1, 0, 0)\n"
    "when a row had no data or has no new entry, (2, 0, 0) when a successor is not in the\n"
    "product.";

typedef struct {
    int64_t succ;
    double diff, add;
    int old;
} Entry;

/* The position of the first sorted key >= key (len(keys) if none). */
static Py_ssize_t first_key(const Buf *keys, int64_t key) {
    Py_ssize_t lo = 0, hi = len_of(keys);
    const int64_t *k = (const int64_t *)keys->view.buf;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (k[mid] < key) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static int64_t find_state(const Buf *keys, const Buf *index, int64_t key) {
    Py_ssize_t lo = first_key(keys, key);
    return (lo < len_of(keys) && ((const int64_t *)keys->view.buf)[lo] == key) ? at(index, lo)
                                                                                : -1;
}

/* Where the sorted keys of MDP state s begin: starts[s] (starts: int64[n_s + 1], the first
 * key >= s * n_q, as np.searchsorted gives it) when a table is given and s is in it, else a
 * binary search (also when the table's entry is out of range or past s's first key: a stale
 * table costs a search or a scan, never a missed or a wrong state; callers compare keys). */
static Py_ssize_t state_start(const Buf *keys, const Buf *starts, int64_t s, int64_t n_q) {
    const int64_t *kv = (const int64_t *)keys->view.buf;
    if (starts->held && s >= 0 && s + 1 < len_of(starts)) {
        int64_t lo = ((const int64_t *)starts->view.buf)[s];
        /* (a start past the first key of s would skip states: taken only when the key
         * before it is below s's; one too early is scanned forward by the callers) */
        if (lo >= 0 && lo <= len_of(keys) && (lo == 0 || kv[lo - 1] < s * n_q))
            return (Py_ssize_t)lo;
    }
    return first_key(keys, s * n_q);
}

/* find_state of the key s * n_q + q, from s's start (state_start): the few keys of s are
 * scanned instead of a binary search over all of them. */
static int64_t find_state_of(const Buf *keys, const Buf *index, const Buf *starts, int64_t s,
                             int64_t q, int64_t n_q) {
    if (!starts->held) return find_state(keys, index, s * n_q + q);
    const int64_t *kv = (const int64_t *)keys->view.buf, key = s * n_q + q;
    for (Py_ssize_t pos = state_start(keys, starts, s, n_q); pos < len_of(keys); pos++) {
        if (kv[pos] >= key) return kv[pos] == key ? at(index, pos) : -1;
    }
    return -1;
}

/* a changed product row and its position in prow (sorted by the row: rows are distinct) */
typedef struct {
    int64_t row, at;
} RowAt;

static int by_row(const void *a, const void *b) {
    int64_t x = ((const RowAt *)a)->row, y = ((const RowAt *)b)->row;
    return (x > y) - (x < y);
}

/* The inputs and outputs of changed_rows (also the fused skip_absorb's first stage). */
typedef struct {
    const Buf *mptr, *msucc, *rows, *nown, *nsucc, *keys, *index, *nextq, *starts;
    const double *mprob, *nprob, *V;
    const unsigned char *known;
    Py_ssize_t k, n_new, n, n_rows, cap_p, cap_e;
    int64_t n_q, n_a, initial;
    int64_t *prow, *which, *e_row, *e_succ, *new_ptr, *new_col;
    double *cost, *half_d, *e_prob, *new_pr;
    unsigned char *grows, *changed;
    const int64_t *mend; /* MDP row r ends at mend[r] (skip_absorb's gaps), NULL: mptr[r + 1] */
} Changed;

/* The rows' lengths checked and the longest found (for the union scratch): 0, or -1 with a
 * ValueError set (with the GIL). */
static int changed_longest(const Buf *rows, const Buf *mptr, const int64_t *mend,
                           const Buf *msucc, Py_ssize_t *longest) {
    Py_ssize_t k = len_of(rows), n_mrows = len_of(mptr) - 1;
    *longest = 1;
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t r = at(rows, i);
        if (r < 0 || r >= n_mrows) {
            PyErr_SetString(PyExc_ValueError, "changed_rows: a row is out of range");
            return -1;
        }
        int64_t hi = mend ? mend[r] : at(mptr, r + 1), l = hi - at(mptr, r);
        if (l < 0 || at(mptr, r) < 0 || hi > len_of(msucc)) {
            PyErr_SetString(PyExc_ValueError, "changed_rows: mdp_ptr out of range");
            return -1;
        }
        if (l > *longest) *longest = l;
    }
    return 0;
}

/* changed_rows' pass (no GIL needed): code 0, 1 or 2 as the kernel returns, with the rows
 * and entries written in *np_out, *ne_out; *bad set on an index out of range.  Scratch:
 * buf (longest + n_new + 1 entries), counts and order (cap_p each). */
static int changed_core(const Changed *c, Entry *buf, int64_t *counts, RowAt *order,
                        Py_ssize_t *np_out, Py_ssize_t *ne_out, int *bad_out) {
    const Buf *mptr = c->mptr, *msucc = c->msucc, *rows = c->rows, *nown = c->nown;
    const Buf *nsucc = c->nsucc, *keys = c->keys, *index = c->index, *nextq = c->nextq;
    const double *mprob = c->mprob, *nprob = c->nprob, *V = c->V;
    const unsigned char *known = c->known;
    Py_ssize_t k = c->k, n_new = c->n_new, n = c->n, n_rows = c->n_rows;
    Py_ssize_t cap_p = c->cap_p, cap_e = c->cap_e;
    int64_t n_q = c->n_q, n_a = c->n_a, initial = c->initial;
    int64_t *prow = c->prow, *which = c->which, *e_row = c->e_row, *e_succ = c->e_succ;
    int64_t *new_ptr = c->new_ptr, *new_col = c->new_col;
    double *cost = c->cost, *half_d = c->half_d, *e_prob = c->e_prob, *new_pr = c->new_pr;
    unsigned char *grows = c->grows, *changed = c->changed;
    const Buf starts = *c->starts;
    int code = 0, bad = 0;
    Py_ssize_t np_ = 0, ne = 0;
    for (Py_ssize_t i = 0, t = 0; i < k && !bad; i++) { /* every row known, with new data */
        Py_ssize_t t0 = t;
        while (t < n_new && at(nown, t) == i) t++;
        if (t < n_new && at(nown, t) < i) bad = 1;
        if (!known[at(rows, i)] || t == t0) code = 1;
    }
    Py_ssize_t q_at = 0; /* the new entries of row i: [q_at, q_end) (owner ascending) */
    for (Py_ssize_t i = 0; i < k && !code && !bad; i++) {
        int64_t r = at(rows, i), s = r / n_a, a = r % n_a;
        Py_ssize_t q_end = q_at;
        while (q_end < n_new && at(nown, q_end) == i) q_end++;
        if (q_end < n_new && at(nown, q_end) < i) {
            bad = 1;
            break;
        }
        if (!known[r] || q_end == q_at) {
            code = 1;
            break;
        }
        /* the union, insertion-sorted by successor (stable: old entries first) */
        Py_ssize_t m = 0;
        int64_t lo = at(mptr, r), hi = c->mend ? c->mend[r] : at(mptr, r + 1);
        for (int64_t j = lo; j < hi + (q_end - q_at); j++) {
            Entry e;
            if (j < hi) {
                e.succ = at(msucc, j);
                e.diff = -mprob[j];
                e.add = 0.0;
                e.old = 1;
            } else {
                Py_ssize_t t = q_at + (j - hi);
                e.succ = at(nsucc, t);
                e.diff = nprob[t];
                e.add = nprob[t];
                e.old = 0;
            }
            Py_ssize_t p = m;
            while (p > 0 && buf[p - 1].succ > e.succ) {
                buf[p] = buf[p - 1];
                p--;
            }
            buf[p] = e;
            m++;
        }
        Py_ssize_t u = 0; /* combine equal successors (sums in entry order) */
        for (Py_ssize_t t = 0; t < m; t++) {
            if (u > 0 && buf[u - 1].succ == buf[t].succ) {
                buf[u - 1].diff += buf[t].diff;
                buf[u - 1].add += buf[t].add;
                buf[u - 1].old |= buf[t].old;
            } else {
                /* bincount's sums start from 0.0 */
                Entry e = buf[t];
                e.diff = 0.0 + e.diff;
                e.add = 0.0 + e.add;
                buf[u++] = e;
            }
        }
        double d = 0.0;
        for (Py_ssize_t t = 0; t < u; t++) d += fabs(buf[t].diff);
        q_at = q_end;
        if (s > (INT64_MAX - n_q) / n_q) { /* keys s * n_q + q would overflow */
            bad = 1;
            break;
        }
        /* the product states (s, q), q ascending: the sorted keys in [s * n_q, (s + 1) * n_q)
         * (a walk from the first, not one search per q: n_q may be large) */
        int64_t base = s * n_q;
        const int64_t *kv = (const int64_t *)keys->view.buf;
        for (Py_ssize_t pos = state_start(keys, &starts, s, n_q); pos < len_of(keys) && !code && !bad;
             pos++) {
            if (kv[pos] < base) continue; /* (a stale table) */
            if (kv[pos] >= base + n_q) break;
            int64_t p = at(index, pos);
            if (p < 0) continue;
            int64_t pr = p * n_a + a;
            if (pr < 0 || pr >= n_rows || np_ >= cap_p || ne + u > cap_e || changed[pr]) {
                bad = 1;
                break;
            }
            int64_t q2 = at(nextq, pr);
            int live = q2 != -1; /* SINK */
            int64_t target = live ? q2 : initial;
            double low = 1.0;
            for (Py_ssize_t t = 0; t < u; t++) {
                int64_t succ = buf[t].succ;
                int64_t ps = (succ >= 0 && target >= 0 && target < n_q &&
                              succ <= (INT64_MAX - target) / n_q)
                                 ? find_state_of(keys, index, &starts, succ, target, n_q)
                                 : -1;
                if (ps < 0) {
                    code = 2;
                    break;
                }
                if (ps >= n) {
                    bad = 1;
                    break;
                }
                e_row[ne] = np_;
                e_succ[ne] = ps;
                grows[ne] = !buf[t].old && live;
                e_prob[ne] = live ? buf[t].add : 0.0;
                if (live && V[ps] < low) low = V[ps];
                ne++;
            }
            prow[np_] = pr;
            which[np_] = i;
            cost[np_] = live ? d / 2.0 * (1.0 - low) : 0.0;
            half_d[np_] = live ? d / 2.0 : 0.0;
            changed[pr] = 1;
            np_++;
        }
    }
    if (!code && !bad) { /* the overlay: live entries by product row, ascending */
        /* only the changed rows' pointers are written (no pass over all product rows):
         * the changed rows sorted (order), their live entries laid out in that order (the
         * numpy path's stable argsort), new_ptr[r] and new_ptr[r + 1] written for every
         * changed r (r + 1 may be the next changed row's start: the same value) and
         * new_ptr[n_rows] = the overlay's size; counts[i]: row i's first union entry */
        for (Py_ssize_t i = 0, e = 0; i < np_; i++) { /* e_row ascends: row i's entries */
            order[i].row = prow[i];
            order[i].at = i;
            counts[i] = e;
            while (e < ne && e_row[e] == i) e++;
        }
        if (np_ > 1) qsort(order, (size_t)np_, sizeof(RowAt), by_row);
        int64_t to = 0;
        for (Py_ssize_t j = 0; j < np_; j++) {
            int64_t i = order[j].at, r = order[j].row;
            new_ptr[r] = to;
            for (Py_ssize_t e = counts[i]; e < ne && e_row[e] == i; e++) {
                if (e_prob[e] > 0) {
                    new_col[to] = e_succ[e];
                    new_pr[to] = e_prob[e];
                    to++;
                }
            }
            new_ptr[r + 1] = to;
        }
        new_ptr[n_rows] = to;
    }
    *np_out = np_;
    *ne_out = ne;
    *bad_out = bad;
    return code;
}

static PyObject *changed_rows(PyObject *self, PyObject *args) {
    PyObject *ins, *outs;
    if (!PyArg_ParseTuple(args, "O!O!", &PyTuple_Type, &ins, &PyTuple_Type, &outs)) return NULL;
    if ((PyTuple_GET_SIZE(ins) != 15 && PyTuple_GET_SIZE(ins) != 16) ||
        PyTuple_GET_SIZE(outs) != 12) {
        PyErr_SetString(PyExc_ValueError, "changed_rows: expected 15 or 16 inputs and 12 outputs");
        return NULL;
    }
    Buf b[24], starts = {0};
    memset(b, 0, sizeof(b));
    static const char kinds[] = "iidbiiidiiid" "iiddiibdbiid";
    static const char *names[] = {"mdp_ptr", "mdp_succ", "mdp_prob", "known", "rows",
                                  "new_owner", "new_succ", "new_prob", "sorted_keys",
                                  "sorted_index", "next_q", "V", "prow", "which", "cost",
                                  "half_d", "e_row", "e_succ", "grows", "e_prob", "changed",
                                  "new_ptr", "new_col", "new_prob_out"};
    PyObject *result = NULL;
    Entry *buf = NULL;
    int64_t *counts = NULL;
    RowAt *order = NULL;
    for (int i = 0; i < 24; i++) {
        PyObject *o = i < 12 ? PyTuple_GET_ITEM(ins, i) : PyTuple_GET_ITEM(outs, i - 12);
        if (get(o, &b[i], kinds[i], i >= 12, names[i])) goto done;
    }
    if (PyTuple_GET_SIZE(ins) == 16 && PyTuple_GET_ITEM(ins, 15) != Py_None) {
        if (get(PyTuple_GET_ITEM(ins, 15), &starts, 'i', 0, "starts")) goto done;
        if (starts.view.itemsize != 8) {
            PyErr_SetString(PyExc_ValueError, "changed_rows: starts must be int64");
            goto done;
        }
    }
    long long n_q = PyLong_AsLongLong(PyTuple_GET_ITEM(ins, 12));
    long long n_a = PyLong_AsLongLong(PyTuple_GET_ITEM(ins, 13));
    long long initial = PyLong_AsLongLong(PyTuple_GET_ITEM(ins, 14));
    if (PyErr_Occurred()) goto done;
    const Buf *mptr = &b[0], *msucc = &b[1], *rows = &b[4], *nown = &b[5], *nsucc = &b[6];
    const Buf *keys = &b[8], *index = &b[9], *nextq = &b[10];
    const double *mprob = (const double *)b[2].view.buf, *nprob = (const double *)b[7].view.buf;
    const double *V = (const double *)b[11].view.buf;
    const unsigned char *known = (const unsigned char *)b[3].view.buf;
    Py_ssize_t k = len_of(rows), n_mrows = len_of(mptr) - 1, n_new = len_of(nown);
    Py_ssize_t n = len_of(&b[11]), n_rows = len_of(&b[20]);
    Py_ssize_t cap_p = len_of(&b[12]), cap_e = len_of(&b[16]);
    int ok = n_q >= 1 && n_a >= 1 && n_rows == n * n_a && len_of(&b[21]) == n_rows + 1 &&
             len_of(&b[2]) == len_of(msucc) && len_of(&b[3]) == n_mrows &&
             len_of(nsucc) == n_new && len_of(&b[7]) == n_new && len_of(index) == len_of(keys) &&
             len_of(nextq) == n_rows && keys->view.itemsize == 8 && len_of(&b[13]) >= cap_p &&
             len_of(&b[14]) >= cap_p && len_of(&b[15]) >= cap_p && len_of(&b[17]) >= cap_e &&
             len_of(&b[18]) >= cap_e && len_of(&b[19]) >= cap_e && len_of(&b[22]) >= cap_e &&
             len_of(&b[23]) >= cap_e;
    for (int i = 12; i < 24; i++)
        if (kinds[i] == 'i' && b[i].view.itemsize != 8) ok = 0;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "changed_rows: array lengths or dtypes do not match");
        goto done;
    }
    int64_t *prow = (int64_t *)b[12].view.buf, *which = (int64_t *)b[13].view.buf;
    double *cost = (double *)b[14].view.buf, *half_d = (double *)b[15].view.buf;
    int64_t *e_row = (int64_t *)b[16].view.buf, *e_succ = (int64_t *)b[17].view.buf;
    unsigned char *grows = (unsigned char *)b[18].view.buf;
    double *e_prob = (double *)b[19].view.buf;
    unsigned char *changed = (unsigned char *)b[20].view.buf;
    int64_t *new_ptr = (int64_t *)b[21].view.buf, *new_col = (int64_t *)b[22].view.buf;
    double *new_pr = (double *)b[23].view.buf;
    Py_ssize_t longest;
    if (changed_longest(rows, mptr, NULL, msucc, &longest)) goto done;
    buf = (Entry *)malloc(sizeof(Entry) * (size_t)(longest + n_new + 1));
    counts = (int64_t *)malloc(sizeof(int64_t) * (size_t)(cap_p > 0 ? cap_p : 1));
    order = (RowAt *)malloc(sizeof(RowAt) * (size_t)(cap_p > 0 ? cap_p : 1));
    if (!buf || !counts || !order) {
        PyErr_NoMemory();
        goto done;
    }
    Changed c = {mptr, msucc, rows, nown, nsucc, keys, index, nextq, &starts, mprob, nprob,
                 V, known, k, n_new, n, n_rows, cap_p, cap_e, n_q, n_a, initial, prow, which,
                 e_row, e_succ, new_ptr, new_col, cost, half_d, e_prob, new_pr, grows, changed};
    int code, bad;
    Py_ssize_t np_, ne;
    Py_BEGIN_ALLOW_THREADS
    code = changed_core(&c, buf, counts, order, &np_, &ne, &bad);
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "changed_rows: an index is out of range (or new_owner not ascending, "
                        "outputs too small, changed not all False)");
        goto done;
    }
    result = code ? Py_BuildValue("(iii)", code, 0, 0)
                  : Py_BuildValue("(inn)", 0, np_, ne);
done:
    free(buf);
    free(counts);
    free(order);
    release(&starts);
    for (int i = 0; i < 24; i++) release(&b[i]);
    return result;
}

/* ------------------------------------------------------------------ same_decisions */

static const char same_decisions_doc[] =
    "same_decisions(kind, n_actions, q_old, center, width, admitted, threshold, lam, tie) -> int\n\n"
    "shield/skipbound._same_decisions on n states (q_old, center, width: float64[n * n_actions],\n"
    "row-major): 0 when every Q' within width of center gives q_old's allowed sets, else the\n"
    "first reason found, in the numpy path's order: 1 a rule decision is within the bound, 2 a\n"
    "rule decision changes, 3 a fallback tie is within the bound, 4 a fallback's safest\n"
    "actions change.  kind 0: max-risk (allowed: q >= threshold, the caller's 1 - delta - TIE);\n"
    "1: threshold (q >= lam * best - tie; the bound widened by lam * the state's widest);\n"
    "2: almost-sure (admitted, bool[n * n_actions], is the decision of both).  A state none of\n"
    "whose actions is allowed is a fallback: every pair a != b must have |Q_a - Q_b + tie| >\n"
    "width_a + width_b, and the safest actions (Q >= max - tie) must be the same.";

/* NaN-propagating maximum of x[0:m] (numpy's max). */
static double row_max(const double *x, Py_ssize_t m) {
    double best = x[0];
    for (Py_ssize_t a = 1; a < m; a++)
        if (x[a] > best || x[a] != x[a]) best = x[a];
    return best;
}

static int decisions_pass(int kind, Py_ssize_t n, Py_ssize_t n_a, const double *qo,
                          const double *qc, const double *w, const unsigned char *adm,
                          double threshold, double lam, double tie, unsigned char *fb) {
    /* 1: a rule decision within the bound; 2: one changes (over all states, in order) */
    for (int pass = 1; pass <= 2 && kind != 2; pass++) {
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *c = qc + i * n_a, *o = qo + i * n_a, *b = w + i * n_a;
            double cut = threshold, cut_old = threshold, wide = 0.0, top = 0.0;
            if (kind == 1) {  /* numpy's order of operations, for the same floats */
                top = lam * row_max(c, n_a);
                cut = top - tie;
                cut_old = lam * row_max(o, n_a) - tie;
                wide = lam * row_max(b, n_a);
            }
            for (Py_ssize_t a = 0; a < n_a; a++) {
                if (pass == 1) {
                    double dist = kind == 1 ? fabs(c[a] - top + tie) : fabs(c[a] - threshold);
                    if (dist <= b[a] + wide) return 1;
                } else if ((c[a] >= cut) != (o[a] >= cut_old)) {
                    return 2;
                }
            }
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *c = qc + i * n_a;
        double cut = kind == 1 ? lam * row_max(c, n_a) - tie : threshold;
        unsigned char any = 0;
        for (Py_ssize_t a = 0; a < n_a && !any; a++)
            any = kind == 2 ? adm[i * n_a + a] != 0 : c[a] >= cut;
        fb[i] = !any;
    }
    for (Py_ssize_t i = 0; i < n; i++) {  /* 3: a fallback tie within the bound */
        if (!fb[i]) continue;
        const double *c = qc + i * n_a, *b = w + i * n_a;
        for (Py_ssize_t a = 0; a < n_a; a++)
            for (Py_ssize_t a2 = 0; a2 < n_a; a2++)
                if (a != a2 && fabs(c[a] - c[a2] + tie) <= b[a] + b[a2]) return 3;
    }
    for (Py_ssize_t i = 0; i < n; i++) {  /* 4: the safest actions change */
        if (!fb[i]) continue;
        const double *c = qc + i * n_a, *o = qo + i * n_a;
        double top = row_max(c, n_a) - tie, top_old = row_max(o, n_a) - tie;
        for (Py_ssize_t a = 0; a < n_a; a++)
            if ((c[a] >= top) != (o[a] >= top_old)) return 4;
    }
    return 0;
}

static PyObject *same_decisions(PyObject *self, PyObject *args) {
    int kind;
    Py_ssize_t n_a;
    PyObject *o_old, *o_center, *o_width, *o_adm;
    double threshold, lam, tie;
    if (!PyArg_ParseTuple(args, "inOOOOddd", &kind, &n_a, &o_old, &o_center, &o_width, &o_adm,
                          &threshold, &lam, &tie))
        return NULL;
    Buf qo = {0}, qc = {0}, w = {0}, adm = {0};
    PyObject *result = NULL;
    unsigned char *fb = NULL;
    if (get(o_old, &qo, 'd', 0, "q_old") || get(o_center, &qc, 'd', 0, "center") ||
        get(o_width, &w, 'd', 0, "width") || get(o_adm, &adm, 'b', 0, "admitted"))
        goto done;
    Py_ssize_t m = len_of(&qo);
    if (kind < 0 || kind > 2 || n_a < 1 || m % n_a || len_of(&qc) != m || len_of(&w) != m ||
        (kind == 2 && len_of(&adm) != m)) {
        PyErr_SetString(PyExc_ValueError,
                        "same_decisions: expected kind 0-2, n_actions >= 1 and arrays of "
                        "n * n_actions values (admitted too for kind 2)");
        goto done;
    }
    Py_ssize_t n = m / n_a;
    fb = (unsigned char *)malloc(n > 0 ? (size_t)n : 1);
    if (!fb) {
        PyErr_NoMemory();
        goto done;
    }
    int code;
    Py_BEGIN_ALLOW_THREADS
    code = decisions_pass(kind, n, n_a, (const double *)qo.view.buf,
                          (const double *)qc.view.buf, (const double *)w.view.buf,
                          (const unsigned char *)adm.view.buf, threshold, lam, tie, fb);
    Py_END_ALLOW_THREADS
    result = PyLong_FromLong(code);
done:
    free(fb);
    release(&qo);
    release(&qc);
    release(&w);
    release(&adm);
    return result;
}

/* ------------------------------------------------------------------ absorb_rows */

static const char absorb_rows_doc[] =
    "absorb_rows(inputs, outputs, inplace=False) -> (int, int, int, int, int)\n\n"
    "shield/absorb.apply_rows in one call: the MDP and the product with the changed rows\n"
    "rewritten and, when some row gained a successor, resynth.graph_step's reverse graph,\n"
    "almost-sure region and actions.  inputs = (mdp_ptr, mdp_succ, mdp_prob, rows, new_owner,\n"
    "new_succ, new_prob, row_ptr, succ, prob, next_q, prow, e_row, e_succ, grows, e_prob,\n"
    "new_ptr, new_col, new_prob, rev_ptr, rev_rows, region, actions, n_actions, sink): the\n"
    "MDP's CSR, NewRows (rows ascending, owner ascending), the product's CSR and next_q, the\n"
    "skip test's _Rows (prow any order, distinct), the reverse graph, W (bool[n]) and the\n"
    "almost-sure actions (bool[n * n_actions]).  outputs = (mdp_ptr, mdp_succ, mdp_prob,\n"
    "ptr, succ, prob, changed, rev_ptr, rev_rows, region, actions, redo, added_succ,\n"
    "added_row): CSR pointers of the inputs' lengths, entry arrays with room for the result\n"
    "(old + new entries), bool[n] changed / region / redo, bool[n * n_actions] actions, the\n"
    "gained transitions (room for len(e_row), int64).  Returns (code, MDP entries, product\n"
    "entries, reverse entries, gained transitions): code 1 when an old successor lost all its\n"
    "mass (nothing else is written), 3 when no row gained a successor (the graph outputs are\n"
    "not written: the analyses stay), else 0.  changed[p]: a row of p differs bit for bit;\n"
    "W is the greatest fixpoint below the old W re-checked from the changed states (the\n"
    "removal order does not matter), actions recomputed on the changed states and the\n"
    "predecessors of states that left W (redo).  inplace: the MDP, product and reverse\n"
    "arrays, W and the actions of the outputs are the inputs' own memory (the entry arrays\n"
    "with room past the inputs' ends): the rows are rewritten where they lie, the stretches\n"
    "after them moved (rows only grow); code 4, nothing written, when a row would shrink or\n"
    "the entries not fit (then copy).";

typedef struct {
    int64_t target, row;
} Edge;

static int edge_order(const void *a, const void *b) {
    const Edge *x = (const Edge *)a, *y = (const Edge *)b;
    if (x->target != y->target) return x->target < y->target ? -1 : 1;
    return x->row < y->row ? -1 : x->row > y->row;
}

/* Whether state p keeps the product in region: some row with entries, all successors in it. */
static inline int keeps_in(const int64_t *ptr, const int64_t *end, const Buf *succ,
                           Py_ssize_t nnz, Py_ssize_t n, Py_ssize_t n_a, int64_t p,
                           const unsigned char *region, int *bad) {
    for (Py_ssize_t a = 0; a < n_a; a++) {
        int64_t lo = ptr[p * n_a + a], hi = end ? end[p * n_a + a] : ptr[p * n_a + a + 1];
        if (lo < 0 || hi < lo || hi > nnz) {
            *bad = 1;
            return 0;
        }
        if (hi == lo) continue;
        int in = 1;
        for (int64_t j = lo; j < hi && in; j++) {
            int64_t c = at(succ, j);
            if (c < 0 || c >= n) {
                *bad = 1;
                return 0;
            }
            in = region[c] != 0;
        }
        if (in) return 1;
    }
    return 0;
}

/* The predecessor states of p (reverse graph rptr/rrows over n states of n_a rows each) into
 * fn(state); -1 on an index out of range. */
#define FOR_PREDS(rptr, rend, rrows, rnnz, n, n_a, p, s, body)                               \
    do {                                                                                     \
        int64_t lo_ = (rptr)[p], hi_ = (rend) ? (rend)[p] : (rptr)[(p) + 1];                 \
        if (lo_ < 0 || hi_ < lo_ || hi_ > (rnnz)) return -1;                                 \
        for (int64_t j_ = lo_; j_ < hi_; j_++) {                                             \
            int64_t r_ = at(rrows, j_);                                                      \
            if (r_ < 0 || r_ >= (int64_t)(n) * (n_a)) return -1;                             \
            int64_t s = r_ / (n_a);                                                          \
            body                                                                             \
        }                                                                                    \
    } while (0)

/* rewrite_core in place, for rows that only grow: the CSR ptr (n_rows + 1, written) over
 * nnz entries of succ/pv (room for cap) with the rows prow[0:k] (ascending) replaced by
 * nptr/ncol/nv's entries (per_row: nptr over all rows).  The stretches between replaced
 * rows move right, last first (each by the growth of the rows before it), and their
 * pointers with them.  -3 (nothing written) when a row would shrink or the entries not fit
 * (the caller copies instead), -1 on an index out of range, else 0 with the entries in
 * *m_out.  differs as rewrite_core's (compared before anything moves). */
static int rewrite_inplace(int64_t *ptr, const Buf *succ, double *pv, Py_ssize_t n_rows,
                           Py_ssize_t nnz, Py_ssize_t cap, const Ints *prow, Py_ssize_t k,
                           const Ints *nptr, int per_row, const Buf *ncol, const double *nv,
                           unsigned char *df, Py_ssize_t *m_out, int check_only) {
    Py_ssize_t n_new = len_of(ncol), isz = succ->view.itemsize;
    if (ptr[0] != 0 || ptr[n_rows] != nnz) return -1;
    int64_t grow = 0, prev = -1, last_hi = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t r = ints_at(prow, i);
        if (r <= prev || r >= n_rows) return -1;
        int64_t lo = ptr[r], hi = ptr[r + 1];
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        if (lo < last_hi || hi < lo || hi > nnz || a < 0 || b < a || b > n_new) return -1;
        if (b - a < hi - lo) return -3;
        grow += (b - a) - (hi - lo);
        prev = r;
        last_hi = hi;
    }
    if (nnz + grow > cap) return -3;
    if (check_only) return 0;
    char *sb = (char *)succ->view.buf;
    for (Py_ssize_t i = 0; i < k; i++) { /* differs, before anything moves */
        int64_t r = ints_at(prow, i), lo = ptr[r], hi = ptr[r + 1];
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        int differ = (b - a) != (hi - lo);
        for (int64_t j = 0; j < b - a && !differ; j++) {
            double x = nv[a + j];
            differ = at(ncol, a + j) != at(succ, lo + j) || memcmp(&x, &pv[lo + j], 8) != 0;
        }
        df[i] = (unsigned char)differ;
    }
    int64_t shift = grow;
    for (Py_ssize_t i = k - 1; i >= 0; i--) {
        int64_t r = ints_at(prow, i), stop = i == k - 1 ? n_rows : ints_at(prow, i + 1);
        int64_t lo = ptr[r], hi = ptr[r + 1], end = i == k - 1 ? nnz : ptr[stop];
        if (end < hi) return -1; /* (pointers not ascending between replaced rows) */
        if (shift && end > hi) {
            memmove(sb + (hi + shift) * isz, sb + hi * isz, (size_t)((end - hi) * isz));
            memmove(pv + hi + shift, pv + hi, (size_t)(end - hi) * sizeof(double));
        }
        if (shift)
            for (int64_t q = r + 1; q <= stop; q++) ptr[q] += shift;
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        shift -= (b - a) - (hi - lo);
        for (int64_t j = 0; j < b - a; j++) {
            put(succ, lo + shift + j, at(ncol, a + j));
            pv[lo + shift + j] = nv[a + j];
        }
    }
    *m_out = nnz + grow;
    return 0;
}

/* extend_core in place: the reverse graph (ptr over n states, rows of nnz entries, room for
 * cap) with the k transitions (tg[i] <- nr[i], sorted by (target, row)) merged in, last
 * target first (a backward merge: old rows first on a tie, as extend_core).  -3 (nothing
 * written) when they do not fit, -1 on an index out of range or unsorted transitions. */
static int extend_inplace(int64_t *ptr, const Buf *rows, Py_ssize_t n, Py_ssize_t nnz,
                          Py_ssize_t cap, const int64_t *tg, const int64_t *nr, Py_ssize_t k,
                          Py_ssize_t *m_out, int check_only) {
    if (ptr[0] != 0 || ptr[n] != nnz) return -1;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (tg[i] < 0 || tg[i] >= n || (i && (tg[i] < tg[i - 1] ||
                                               (tg[i] == tg[i - 1] && nr[i] < nr[i - 1]))))
            return -1;
        int64_t lo = ptr[tg[i]], hi = ptr[tg[i] + 1];
        if (lo < 0 || hi < lo || hi > nnz) return -1;
        if (i && tg[i] != tg[i - 1] && lo < ptr[tg[i - 1] + 1]) return -1;
    }
    if (nnz + k > cap) return -3;
    if (check_only) return 0;
    Py_ssize_t isz = rows->view.itemsize;
    char *rb = (char *)rows->view.buf;
    int64_t shift = k;
    for (Py_ssize_t j1 = k; j1 > 0;) {
        Py_ssize_t j0 = j1 - 1;
        int64_t t = tg[j0];
        while (j0 > 0 && tg[j0 - 1] == t) j0--;
        int64_t stop = j1 == k ? n : tg[j1];
        int64_t lo = ptr[t], hi = ptr[t + 1], end = j1 == k ? nnz : ptr[stop];
        if (end < hi) return -1;
        if (end > hi)
            memmove(rb + (hi + shift) * isz, rb + hi * isz, (size_t)((end - hi) * isz));
        for (int64_t q = t + 1; q <= stop; q++) ptr[q] += shift;
        shift -= j1 - j0;
        Py_ssize_t a = hi, b = j1, w = hi + shift + (j1 - j0);
        while (w > lo + shift) { /* backward merge: the larger last, new after old on a tie */
            if (b > j0 && (a == lo || nr[b - 1] >= at(rows, a - 1))) put(rows, --w, nr[--b]);
            else put(rows, --w, at(rows, --a));
        }
        j1 = j0;
    }
    *m_out = nnz + k;
    return 0;
}

/* update_region (no opened rows) and update_actions on the rewritten product (ptr/succ of
 * nnz entries) and the extended reverse graph (rptr/rrows of rnnz entries). */
static int graph_core(const int64_t *ptr, const int64_t *end, const Buf *succ, Py_ssize_t nnz,
                      Py_ssize_t n, Py_ssize_t n_a, const int64_t *rptr, const int64_t *rend,
                      const Buf *rrows, Py_ssize_t rnnz,
                      const unsigned char *changed, const unsigned char *old_region,
                      const unsigned char *old_actions, unsigned char *region,
                      unsigned char *actions, unsigned char *redo, int64_t *queue,
                      unsigned char *queued, int64_t *removed) {
    int bad = 0;
    Py_ssize_t head = 0, size = 0, n_removed = 0; /* a ring of at most n states */
    if (region != old_region) memcpy(region, old_region, (size_t)n); /* (else in place) */
    memset(queued, 0, (size_t)n);
    for (Py_ssize_t p = next_both(changed, region, 0, n); p < n;
         p = next_both(changed, region, p + 1, n)) {
        queue[size++] = p;
        queued[p] = 1;
    }
    while (size) {
        int64_t p = queue[head];
        head = head + 1 == n ? 0 : head + 1;
        size--;
        queued[p] = 0;
        if (!region[p] || keeps_in(ptr, end, succ, nnz, n, n_a, p, region, &bad)) {
            if (bad) return -1;
            continue;
        }
        region[p] = 0;
        removed[n_removed++] = p; /* (W only shrinks: its flips) */
        FOR_PREDS(rptr, rend, rrows, rnnz, n, n_a, p, s, {
            if (region[s] && !queued[s]) {
                queued[s] = 1;
                Py_ssize_t tail = head + size;
                queue[tail >= n ? tail - n : tail] = s;
                size++;
            }
        });
    }
    memcpy(redo, changed, (size_t)n);
    for (Py_ssize_t i = 0; i < n_removed; i++) {
        int64_t p = removed[i];
        FOR_PREDS(rptr, rend, rrows, rnnz, n, n_a, p, s, { redo[s] = 1; });
    }
    if (actions != old_actions) memcpy(actions, old_actions, (size_t)(n * n_a));
    for (Py_ssize_t p = next_both(redo, NULL, 0, n); p < n; p = next_both(redo, NULL, p + 1, n)) {
        for (Py_ssize_t a = 0; a < n_a; a++) {
            int64_t lo = ptr[p * n_a + a], hi = end ? end[p * n_a + a] : ptr[p * n_a + a + 1];
            if (lo < 0 || hi < lo || hi > nnz) return -1;
            int in = hi > lo;
            for (int64_t j = lo; j < hi && in; j++) {
                int64_t c = at(succ, j);
                if (c < 0 || c >= n) return -1;
                in = region[c] != 0;
            }
            actions[p * n_a + a] = (unsigned char)in;
        }
    }
    return 0;
}

enum {
    A_MPTR, A_MSUCC, A_MPROB, A_ROWS, A_OWNER, A_NSUCC, A_NPROB, A_PTR, A_SUCC, A_PROB, A_NEXTQ,
    A_PROW, A_EROW, A_ESUCC, A_GROWS, A_EPROB, A_OVPTR, A_OVCOL, A_OVPROB, A_RPTR, A_RROWS,
    A_REGION, A_ACTIONS, N_IN_ARRAYS,
    O_MPTR = 0, O_MSUCC, O_MPROB, O_PTR, O_SUCC, O_PROB, O_CHANGED, O_RPTR, O_RROWS, O_REGION,
    O_ACTIONS, O_REDO, O_ASUCC, O_AROW, N_OUT_ARRAYS
};

typedef struct {
    Buf *in, *out;
    Py_ssize_t n, n_a, k, n_p, n_e;
    int64_t sink;
    Py_ssize_t m_mdp, m_prod, m_rev, n_added;
    int inplace;
    /* inplace with gaps (skip_absorb): row r of the MDP / product / reverse graph ends at
     * mend[r] / pend[r] / rend[r], ptr[n_rows] counts the entries in use; NULL: plain CSR */
    int64_t *mend, *pend, *rend;
    /* the product rows in_[A_PROW] sorted by row (changed_rows' order in skip_absorb), or
     * NULL: sorted here by marks over all rows */
    const RowAt *order;
} Absorb;

static int relocate_rows(int64_t *ptr, int64_t *end, const Buf *succ, double *pv,
                         Py_ssize_t n_rows, Py_ssize_t nnz, Py_ssize_t cap, const Ints *prow,
                         Py_ssize_t k, const Ints *nptr, int per_row, const Buf *ncol,
                         const double *nv, unsigned char *df, Py_ssize_t *m_out, int check_only);
static int relocate_reverse(int64_t *ptr, int64_t *end, const Buf *rows, Py_ssize_t n,
                            Py_ssize_t nnz, Py_ssize_t cap, const int64_t *tg, const int64_t *nr,
                            Py_ssize_t k, Py_ssize_t *m_out, int check_only);

static int absorb_run(Absorb *x, int64_t *scratch, Edge *edges, unsigned char *queued,
                      unsigned char *marks) {
    Buf *in = x->in, *out = x->out;
    Py_ssize_t n = x->n, n_a = x->n_a, k = x->k, n_p = x->n_p, n_e = x->n_e;
    const double *e_prob = (const double *)in[A_EPROB].view.buf;
    const unsigned char *grows = (const unsigned char *)in[A_GROWS].view.buf;
    Py_ssize_t n_rows = n * n_a;
    for (Py_ssize_t i = 0; i < n_p; i++) {
        int64_t r = at(&in[A_PROW], i);
        if (r < 0 || r >= n_rows) return -1;
    }
    /* an old successor that lost all its mass: not a plain rewrite */
    for (Py_ssize_t e = 0; e < n_e; e++) {
        int64_t i = at(&in[A_EROW], e);
        if (i < 0 || i >= n_p) return -1;
        int64_t r = at(&in[A_PROW], i);
        if (r < 0 || r >= n_rows) return -1;
        if (at(&in[A_NEXTQ], r) != x->sink && !grows[e] && e_prob[e] <= 0) return 1;
    }
    /* the MDP rows: one pointer per replaced row from the owners (ascending) */
    int64_t *mptr = scratch; /* k + 1 */
    Py_ssize_t n_new = len_of(&in[A_OWNER]);
    for (Py_ssize_t i = 0; i <= k; i++) mptr[i] = 0;
    for (Py_ssize_t j = 0; j < n_new; j++) {
        int64_t o = at(&in[A_OWNER], j);
        if (o < 0 || o >= k) return -1;
        mptr[o + 1]++;
    }
    for (Py_ssize_t i = 0; i < k; i++) mptr[i + 1] += mptr[i];
    Ints rows_of = {&in[A_ROWS], NULL}, mptr_of = {NULL, mptr};
    unsigned char *df = (unsigned char *)(scratch + k + 1); /* k, then n_p */
    /* the product rows, ascending: marked (ranges were checked above), then read off */
    int64_t *sorted = scratch + k + 1 + (k + 8) / 8; /* n_p */
    if (x->order) { /* (as the marks give them: ascending and distinct, checked) */
        for (Py_ssize_t i = 0; i < n_p; i++) {
            int64_t r = x->order[i].row, j = x->order[i].at;
            if (j < 0 || j >= n_p || at(&in[A_PROW], j) != r || (i && r <= sorted[i - 1]))
                return -1;
            sorted[i] = r;
        }
    } else {
        memset(marks, 0, (size_t)n_rows);
        for (Py_ssize_t i = 0; i < n_p; i++) {
            int64_t r = at(&in[A_PROW], i);
            if (marks[r]) return -1; /* a product row twice */
            marks[r] = 1;
        }
        for (Py_ssize_t r = next_both(marks, NULL, 0, n_rows), i = 0; i < n_p;
             r = next_both(marks, NULL, r + 1, n_rows))
            sorted[i++] = r; /* (n_p rows marked: found before n_rows) */
    }
    Ints prow_of = {NULL, sorted}, ov_of = {&in[A_OVPTR], NULL};
    unsigned char *pdf = (unsigned char *)(sorted + n_p);
    /* the transitions gained, in entry order (the numpy path's), then by (target, row) */
    int64_t *a_succ = (int64_t *)out[O_ASUCC].view.buf, *a_row = (int64_t *)out[O_AROW].view.buf;
    Py_ssize_t g = 0;
    for (Py_ssize_t e = 0; e < n_e; e++) {
        if (!grows[e]) continue;
        int64_t t = at(&in[A_ESUCC], e);
        if (t < 0 || t >= n) return -1;
        a_succ[g] = t;
        a_row[g] = at(&in[A_PROW], at(&in[A_EROW], e));
        edges[g].target = t;
        edges[g].row = a_row[g];
        g++;
    }
    x->n_added = g;
    qsort(edges, (size_t)g, sizeof(Edge), edge_order);
    int64_t *tg = sorted + n_p + (n_p + 8) / 8, *nr = tg + g;
    for (Py_ssize_t i = 0; i < g; i++) {
        tg[i] = edges[i].target;
        nr[i] = edges[i].row;
    }
    const Buf *rp = &in[A_RPTR];
    if (len_of(rp) != n + 1 || (!x->rend && at(rp, 0) != 0) || at(rp, n) != len_of(&in[A_RROWS]))
        return -1;
    int64_t *mp = (int64_t *)out[O_MPTR].view.buf, *pp = (int64_t *)out[O_PTR].view.buf;
    int64_t *rptr = (int64_t *)out[O_RPTR].view.buf;
    if (x->inplace && x->mend && x->pend && x->rend) { /* gaps: grown rows moved past the end */
        for (int check = 1; check >= 0; check--) {
            int rc = relocate_rows(mp, x->mend, &out[O_MSUCC], (double *)out[O_MPROB].view.buf,
                                   len_of(&in[A_MPTR]) - 1, len_of(&in[A_MSUCC]),
                                   len_of(&out[O_MSUCC]), &rows_of, k, &mptr_of, 0,
                                   &in[A_NSUCC], (const double *)in[A_NPROB].view.buf, df,
                                   &x->m_mdp, check);
            if (!rc)
                rc = relocate_rows(pp, x->pend, &out[O_SUCC], (double *)out[O_PROB].view.buf,
                                   n_rows, len_of(&in[A_SUCC]), len_of(&out[O_SUCC]), &prow_of,
                                   n_p, &ov_of, 1, &in[A_OVCOL],
                                   (const double *)in[A_OVPROB].view.buf, pdf, &x->m_prod,
                                   check);
            if (!rc && g)
                rc = relocate_reverse(rptr, x->rend, &out[O_RROWS], n, len_of(&in[A_RROWS]),
                                      len_of(&out[O_RROWS]), tg, nr, g, &x->m_rev, check);
            if (rc) return rc == -3 ? 4 : -1;
        }
    } else if (x->inplace) { /* everything checked before anything is written */
        for (int check = 1; check >= 0; check--) {
            int rc = rewrite_inplace(mp, &out[O_MSUCC], (double *)out[O_MPROB].view.buf,
                                     len_of(&in[A_MPTR]) - 1, len_of(&in[A_MSUCC]),
                                     len_of(&out[O_MSUCC]), &rows_of, k, &mptr_of, 0,
                                     &in[A_NSUCC], (const double *)in[A_NPROB].view.buf, df,
                                     &x->m_mdp, check);
            if (!rc)
                rc = rewrite_inplace(pp, &out[O_SUCC], (double *)out[O_PROB].view.buf, n_rows,
                                     len_of(&in[A_SUCC]), len_of(&out[O_SUCC]), &prow_of, n_p,
                                     &ov_of, 1, &in[A_OVCOL],
                                     (const double *)in[A_OVPROB].view.buf, pdf, &x->m_prod,
                                     check);
            if (!rc && g)
                rc = extend_inplace(rptr, &out[O_RROWS], n, len_of(&in[A_RROWS]),
                                    len_of(&out[O_RROWS]), tg, nr, g, &x->m_rev, check);
            if (rc) return rc == -3 ? 4 : -1;
        }
    } else {
        if (rewrite_core(&in[A_MPTR], &in[A_MSUCC], (const double *)in[A_MPROB].view.buf,
                         len_of(&in[A_MPTR]) - 1, &rows_of, k, &mptr_of, 0, &in[A_NSUCC],
                         (const double *)in[A_NPROB].view.buf, mp, &out[O_MSUCC],
                         (double *)out[O_MPROB].view.buf, len_of(&out[O_MSUCC]), df,
                         &x->m_mdp))
            return -1;
        if (rewrite_core(&in[A_PTR], &in[A_SUCC], (const double *)in[A_PROB].view.buf, n_rows,
                         &prow_of, n_p, &ov_of, 1, &in[A_OVCOL],
                         (const double *)in[A_OVPROB].view.buf, pp, &out[O_SUCC],
                         (double *)out[O_PROB].view.buf, len_of(&out[O_SUCC]), pdf,
                         &x->m_prod))
            return -1;
        Ints tg_of = {NULL, tg}, nr_of = {NULL, nr};
        if (g && extend_core(rp, &in[A_RROWS], n, n, &tg_of, &nr_of, g, rptr, &out[O_RROWS],
                             len_of(&out[O_RROWS]), &x->m_rev))
            return -1;
    }
    unsigned char *changed = (unsigned char *)out[O_CHANGED].view.buf;
    memset(changed, 0, (size_t)n);
    for (Py_ssize_t i = 0; i < n_p; i++)
        if (pdf[i]) changed[sorted[i] / n_a] = 1;
    if (!g) return 3;
    return graph_core(pp, x->pend, &out[O_SUCC], x->m_prod, n, n_a, rptr, x->rend, &out[O_RROWS],
                      x->m_rev,
                      changed, (const unsigned char *)in[A_REGION].view.buf,
                      (const unsigned char *)in[A_ACTIONS].view.buf,
                      (unsigned char *)out[O_REGION].view.buf,
                      (unsigned char *)out[O_ACTIONS].view.buf,
                      (unsigned char *)out[O_REDO].view.buf, tg /* n: reused */, queued,
                      tg + n);
}

static PyObject *absorb_rows(PyObject *self, PyObject *args) {
    PyObject *ins, *outs;
    int inplace = 0;
    if (!PyArg_ParseTuple(args, "O!O!|p", &PyTuple_Type, &ins, &PyTuple_Type, &outs, &inplace)) return NULL;
    if (PyTuple_GET_SIZE(ins) != N_IN_ARRAYS + 2 || PyTuple_GET_SIZE(outs) != N_OUT_ARRAYS) {
        PyErr_SetString(PyExc_ValueError, "absorb_rows: expected 25 inputs and 14 outputs");
        return NULL;
    }
    static const char in_kinds[] = "iidiiidiidiiiibdiidiibb";
    static const char out_kinds[] = "iidiidbiibbbii";
    static const char *in_names[] = {
        "mdp_ptr", "mdp_succ", "mdp_prob", "rows", "new_owner", "new_succ", "new_prob",
        "row_ptr", "succ", "prob", "next_q", "prow", "e_row", "e_succ", "grows", "e_prob",
        "new_ptr", "new_col", "new_prob", "rev_ptr", "rev_rows", "region", "actions"};
    static const char *out_names[] = {
        "out mdp_ptr", "out mdp_succ", "out mdp_prob", "out ptr", "out succ", "out prob",
        "changed", "out rev_ptr", "out rev_rows", "out region", "out actions", "redo",
        "added_succ", "added_row"};
    Buf in[N_IN_ARRAYS], out[N_OUT_ARRAYS];
    Arg table[N_IN_ARRAYS + N_OUT_ARRAYS];
    memset(in, 0, sizeof(in));
    memset(out, 0, sizeof(out));
    for (int i = 0; i < N_IN_ARRAYS; i++)
        table[i] = (Arg){PyTuple_GET_ITEM(ins, i), &in[i], in_kinds[i], 0, in_names[i]};
    for (int i = 0; i < N_OUT_ARRAYS; i++)
        table[N_IN_ARRAYS + i] =
            (Arg){PyTuple_GET_ITEM(outs, i), &out[i], out_kinds[i], 1, out_names[i]};
    PyObject *result = NULL;
    int64_t *scratch = NULL;
    Edge *edges = NULL;
    unsigned char *queued = NULL;
    if (get_all(table, N_ARGS(table))) goto done;
    long long n_a = PyLong_AsLongLong(PyTuple_GET_ITEM(ins, N_IN_ARRAYS));
    long long sink = PyLong_AsLongLong(PyTuple_GET_ITEM(ins, N_IN_ARRAYS + 1));
    if (PyErr_Occurred()) goto done;
    Py_ssize_t n = len_of(&in[A_REGION]), k = len_of(&in[A_ROWS]), n_p = len_of(&in[A_PROW]);
    Py_ssize_t n_e = len_of(&in[A_EROW]);
    int ok = n_a >= 1 && len_of(&in[A_PTR]) == n * n_a + 1 && len_of(&in[A_NEXTQ]) == n * n_a &&
             len_of(&in[A_ACTIONS]) == n * n_a && len_of(&in[A_OVPTR]) == n * n_a + 1 &&
             len_of(&in[A_MPROB]) == len_of(&in[A_MSUCC]) &&
             len_of(&in[A_NPROB]) == len_of(&in[A_NSUCC]) &&
             len_of(&in[A_OWNER]) == len_of(&in[A_NSUCC]) &&
             len_of(&in[A_PROB]) == len_of(&in[A_SUCC]) &&
             len_of(&in[A_OVPROB]) == len_of(&in[A_OVCOL]) && len_of(&in[A_ESUCC]) == n_e &&
             len_of(&in[A_GROWS]) == n_e && len_of(&in[A_EPROB]) == n_e &&
             len_of(&out[O_MPTR]) == len_of(&in[A_MPTR]) && len_of(&in[A_MPTR]) >= 1 &&
             len_of(&out[O_MPROB]) == len_of(&out[O_MSUCC]) &&
             out[O_MSUCC].view.itemsize == in[A_MSUCC].view.itemsize &&
             len_of(&out[O_PTR]) == n * n_a + 1 &&
             len_of(&out[O_PROB]) == len_of(&out[O_SUCC]) &&
             out[O_SUCC].view.itemsize == in[A_SUCC].view.itemsize &&
             len_of(&out[O_CHANGED]) == n && len_of(&out[O_RPTR]) == n + 1 &&
             out[O_RROWS].view.itemsize == in[A_RROWS].view.itemsize &&
             len_of(&out[O_REGION]) == n && len_of(&out[O_ACTIONS]) == n * n_a &&
             len_of(&out[O_REDO]) == n && len_of(&out[O_ASUCC]) >= n_e &&
             len_of(&out[O_AROW]) >= n_e;
    for (int i = 0; i < N_OUT_ARRAYS; i++)
        if (out_kinds[i] == 'i' && i != O_MSUCC && i != O_SUCC && i != O_RROWS &&
            out[i].view.itemsize != 8)
            ok = 0;
    if (inplace) { /* the outputs are the inputs' own memory (entry arrays: with room) */
        static const int pairs[][2] = {{A_MPTR, O_MPTR}, {A_MSUCC, O_MSUCC}, {A_MPROB, O_MPROB},
                                       {A_PTR, O_PTR},   {A_SUCC, O_SUCC},   {A_PROB, O_PROB},
                                       {A_RPTR, O_RPTR}, {A_RROWS, O_RROWS}, {A_REGION, O_REGION},
                                       {A_ACTIONS, O_ACTIONS}};
        for (size_t i = 0; i < sizeof(pairs) / sizeof(pairs[0]); i++)
            if (in[pairs[i][0]].view.buf != out[pairs[i][1]].view.buf ||
                len_of(&out[pairs[i][1]]) < len_of(&in[pairs[i][0]]))
                ok = 0;
    }
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "absorb_rows: array lengths or dtypes do not match");
        goto done;
    }
    /* scratch: mdp pointers (k + 1), k flags, sorted prow, n_p flags,
     * then targets and rows of the gained transitions (n_e each), later the queue and the
     * states that left W (n each) */
    size_t words = (size_t)(k + 1) + (size_t)(k + 8) / 8 + (size_t)n_p +
                   (size_t)(n_p + 8) / 8 + 2 * (size_t)n_e + 2 * (size_t)n + 1;
    scratch = (int64_t *)malloc(words * sizeof(int64_t));
    edges = (Edge *)malloc(sizeof(Edge) * (size_t)(n_e > 0 ? n_e : 1));
    queued = (unsigned char *)malloc((size_t)(n * n_a > 0 ? n * n_a : 1)); /* n, or marks */
    if (!scratch || !edges || !queued) {
        PyErr_NoMemory();
        goto done;
    }
    Absorb x = {in, out, n, (Py_ssize_t)n_a, k, n_p, n_e, (int64_t)sink, 0, 0, 0, 0, inplace};
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = absorb_run(&x, scratch, edges, queued, queued); /* (marks used before the queue) */
    Py_END_ALLOW_THREADS
    if (rc < 0) {
        PyErr_SetString(PyExc_ValueError,
                        "absorb_rows: an index is out of range, rows or prow not ascending / "
                        "distinct, or an output too small");
        goto done;
    }
    result = Py_BuildValue("(innnn)", rc, x.m_mdp, x.m_prod, x.m_rev, x.n_added);
done:
    free(scratch);
    free(edges);
    free(queued);
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ exact_check */

static const char exact_check_doc[] =
    "exact_check(inputs, outputs, params) -> (int, int, int, int, float)\n\n"
    "shield/skipbound.decisions_fixed's exact path after the changed rows, in one call: the W\n"
    "states that may leave W and those reaching them inside W within horizon - 1 steps (not\n"
    "kept at 1), the cone (states within horizon - 1 steps backwards of a changed row with\n"
    "cost > 0 or a gained successor), its Q'_H (finite_q) and _same_decisions against the\n"
    "old Q within eps.  inputs = (row_ptr, succ, prob, next_q, region, Q, prow, cost, e_row,\n"
    "e_succ, grows, changed, new_ptr, new_col, new_prob, rev_ptr, rev_rows): the product, W\n"
    "(bool[n]), Q (float64[n * n_actions]), the skip test's _Rows and the reverse graph;\n"
    "outputs = (cone int64[n], q float64[cap * n_actions]); params = (n_actions, horizon,\n"
    "kind, threshold, lam, tie, eps, safe, sink, max_cone, bound_first): kind as\n"
    "same_decisions, safe is_rounding_safe's answer (-1: not known yet); bound_first: the\n"
    "bound bQ first (skipbound._bound: horizon backups over the cone, sums in its order),\n"
    "its decisions within bQ + eps, and Q'_H then still computed.  Returns (status, size,\n"
    "code, by_bound, bound): status 0 with the cone (sorted) in cone[:size], its Q'_H in q\n"
    "and same_decisions' code (0 when by_bound: the bound decided), bound = max bQ; 10 a\n"
    "support grew under the almost-sure rule, 11 W may change and safe is -1 (ask, call\n"
    "again), 12 W may change and safe is 0, 13 no row moves a value, 14 the cone (size) has\n"
    "more than max_cone states or more than q has room for.";

enum {
    X_PTR, X_SUCC, X_PROB, X_NEXTQ, X_REGION, X_Q, X_PROW, X_COST, X_EROW, X_ESUCC, X_GROWS,
    X_CHANGED, X_OVPTR, X_OVCOL, X_OVPROB, X_RPTR, X_RROWS, N_X_IN,
    X_CONE = 0, X_QOUT, N_X_OUT
};

typedef struct {
    Buf *in, *out;
    Py_ssize_t n, n_a, n_p, n_e, cap;
    int64_t horizon, sink, max_cone;
    int kind, safe, bound_first;
    double threshold, lam, tie, eps;
    Py_ssize_t size;
    int code, by_bound;
    double bound;
    const int64_t *pend, *rend; /* row ends of the product / reverse graph (skip_absorb's gaps) */
    /* skip_absorb's kept scratch: depth_clean, depth is -1 on every state already (not
     * cleared here); dirty, on return queue[0:dirty] lists every state whose depth is not
     * -1 any more (-1: not known, clear it all); finite, finite_run's scratch (NULL: its own) */
    int depth_clean;
    Py_ssize_t dirty;
    void *finite;
} Exact;

/* skipbound._bound: bQ (m * n_a) by horizon backups of beta over the cone's rows (the
 * overlay's entries where changed; successors off the cone dropped: beta is 0 there), sums
 * in row order from 0 then the row's cost added (numpy's order); local[p]: p's position in
 * the cone, -1 off it.  beta: m doubles of scratch.  0, or -1 on an index out of range. */
static int bound_run(const Rows *g, const int64_t *cone, Py_ssize_t m, const int64_t *local,
                     const double *cost, const Buf *prow, Py_ssize_t n_p, int64_t horizon,
                     double *bq, double *beta) {
    Py_ssize_t n_a = g->n_a, n = g->n;
    double *c = beta + m; /* the cone rows' costs (m * n_a) */
    for (Py_ssize_t j = 0; j < m * n_a; j++) c[j] = 0.0;
    for (Py_ssize_t i = 0; i < n_p; i++) {
        int64_t r = at(prow, i), l = local[r / n_a];
        if (l >= 0) c[l * n_a + r % n_a] = cost[i];
    }
    for (Py_ssize_t i = 0; i < m; i++) beta[i] = 0.0;
    for (Py_ssize_t j = 0; j < m * n_a; j++) bq[j] = c[j];
    for (int64_t k = 0; k < horizon; k++) {
        for (Py_ssize_t i = 0; i < m; i++) {
            for (Py_ssize_t a = 0; a < n_a; a++) {
                int64_t lo, hi;
                int over;
                if (row_range(g, cone[i] * n_a + a, &lo, &hi, &over)) return -1;
                const Buf *col = over ? g->ncol : g->succ;
                const double *p = (const double *)(over ? g->nprob : g->prob)->view.buf;
                double s = 0.0;
                for (int64_t j = lo; j < hi; j++) {
                    int64_t t = at(col, j);
                    if (t < 0 || t >= n) return -1;
                    if (local[t] >= 0) s += p[j] * beta[local[t]];
                }
                bq[i * n_a + a] = c[i * n_a + a] + s;
            }
        }
        for (Py_ssize_t i = 0; i < m; i++) beta[i] = row_max(bq + i * n_a, n_a);
    }
    return 0;
}

static int cmp_i64(const void *a, const void *b);

/* Scratch: depth (n int64), queue (n int64), fixed (n bytes), flags (n_p bytes), q_old,
 * width (cap * n_a doubles each), admitted (cap * n_a bytes), fallback (cap bytes). */
static int exact_run(Exact *x, int64_t *depth, int64_t *queue, unsigned char *fixed,
                     unsigned char *flags, double *q_old, double *width, unsigned char *adm,
                     unsigned char *fb, double *bq, double *beta) {
    Buf *in = x->in;
    Py_ssize_t n = x->n, n_a = x->n_a, n_p = x->n_p, n_e = x->n_e, n_rows = n * n_a;
    const Buf *ptr = &in[X_PTR], *succ = &in[X_SUCC];
    Py_ssize_t nnz = len_of(succ);
    const unsigned char *region = (const unsigned char *)in[X_REGION].view.buf;
    const unsigned char *grows = (const unsigned char *)in[X_GROWS].view.buf;
    const double *cost = (const double *)in[X_COST].view.buf;
    int any_grows = 0;
    for (Py_ssize_t i = 0; i < n_p; i++) {
        int64_t r = at(&in[X_PROW], i);
        if (r < 0 || r >= n_rows) return -1;
    }
    /* flags[i]: row i gains a successor (bit 1), one outside W (bit 2) */
    memset(flags, 0, (size_t)(n_p > 0 ? n_p : 1));
    for (Py_ssize_t e = 0; e < n_e; e++) {
        if (!grows[e]) continue;
        int64_t i = at(&in[X_EROW], e), t = at(&in[X_ESUCC], e);
        if (i < 0 || i >= n_p || t < 0 || t >= n) return -1;
        flags[i] |= 1;
        if (!region[t]) flags[i] |= 2;
        any_grows = 1;
    }
    memcpy(fixed, region, (size_t)n);
    /* depth: -1 on every state once (or already: depth_clean); each search below starts
     * from its seeds in the queue and is undone on the states it reached (no other pass
     * over all states); x->dirty follows what is not undone yet */
    x->dirty = -1;
    if (!x->depth_clean) memset(depth, 0xff, sizeof(int64_t) * (size_t)n);
    x->dirty = 0;
    if (any_grows) {
        if (x->kind == 2) return 10;
        Py_ssize_t seeds = 0;
        for (Py_ssize_t i = 0; i < n_p; i++) { /* skipbound._region_leavers */
            int64_t r = at(&in[X_PROW], i);
            if (r < 0 || r >= n_rows) return -1;
            int64_t p = r / n_a;
            if (!(flags[i] & 2) || !region[p] || at(&in[X_NEXTQ], r) == x->sink) continue;
            int64_t lo = at(ptr, r), hi = x->pend ? x->pend[r] : at(ptr, r + 1);
            if (lo < 0 || hi < lo || hi > nnz) return -1;
            int leaves = 0;
            for (int64_t j = lo; j < hi && !leaves; j++) {
                int64_t c = at(succ, j);
                if (c < 0 || c >= n) return -1;
                leaves = !region[c];
            }
            if (!leaves && depth[p] != 0) {
                depth[p] = 0;
                queue[seeds++] = p;
                x->dirty = seeds;
            }
        }
        if (seeds) {
            if (x->safe < 0) return 11;
            if (x->safe == 0) return 12;
            Py_ssize_t reached;
            x->dirty = -1;
            if (bfs_ends(&in[X_RPTR], x->rend, &in[X_RROWS], n_a, depth, n, region,
                         x->horizon - 1, queue, seeds, &reached))
                return -1;
            for (Py_ssize_t i = 0; i < reached; i++) {
                fixed[queue[i]] = 0;
                depth[queue[i]] = -1;
            }
            x->dirty = 0;
        }
    }
    int moves = 0;
    for (Py_ssize_t i = 0; i < n_p && !moves; i++) moves = cost[i] > 0;
    if (!moves) return 13;
    /* the cone: seeds are the rows with cost > 0 or a gained successor */
    Py_ssize_t seeds = 0;
    for (Py_ssize_t i = 0; i < n_p; i++) {
        int64_t p = at(&in[X_PROW], i) / n_a;
        if ((cost[i] > 0 || (flags[i] & 1)) && depth[p] != 0) {
            depth[p] = 0;
            queue[seeds++] = p;
            x->dirty = seeds;
        }
    }
    Py_ssize_t reached;
    x->dirty = -1;
    if (bfs_ends(&in[X_RPTR], x->rend, &in[X_RROWS], n_a, depth, n, NULL, x->horizon - 1, queue,
                 seeds, &reached))
        return -1;
    x->dirty = reached; /* (queue[0:reached] stays: nothing below writes the queue) */
    int64_t *cone = (int64_t *)x->out[X_CONE].view.buf;
    Py_ssize_t m = reached;
    if (m * 16 > n) { /* most of the states: one scan gives them sorted */
        m = 0;
        for (Py_ssize_t p = 0; p < n; p++)
            if (depth[p] >= 0) cone[m++] = p;
    } else { /* the reached states, sorted (distinct) */
        memcpy(cone, queue, sizeof(int64_t) * (size_t)m);
        qsort(cone, (size_t)m, sizeof(int64_t), cmp_i64);
    }
    x->size = m;
    if (m > x->max_cone || m > x->cap) return 14;
    Rows g = {ptr, succ, &in[X_PROB], &in[X_OVPTR], &in[X_OVCOL], &in[X_OVPROB],
              (const unsigned char *)in[X_CHANGED].view.buf, n, n_a, nnz, len_of(&in[X_OVCOL]),
              x->pend};
    Ints cone_of = {NULL, cone};
    double *q = (double *)x->out[X_QOUT].view.buf;
    const double *Q = (const double *)in[X_Q].view.buf;
    for (Py_ssize_t i = 0; i < m; i++) {
        for (Py_ssize_t a = 0; a < n_a; a++) {
            q_old[i * n_a + a] = Q[cone[i] * n_a + a];
            width[i * n_a + a] = x->eps;
        }
        if (x->kind != 2) continue;
        for (Py_ssize_t a = 0; a < n_a; a++) { /* skipbound._keeps_region */
            int64_t r = cone[i] * n_a + a, lo = at(ptr, r);
            int64_t hi = x->pend ? x->pend[r] : at(ptr, r + 1);
            if (lo < 0 || hi < lo || hi > nnz) return -1;
            int in_w = hi > lo;
            for (int64_t j = lo; j < hi && in_w; j++) {
                int64_t c = at(succ, j);
                if (c < 0 || c >= n) return -1;
                in_w = region[c] != 0;
            }
            adm[i * n_a + a] = (unsigned char)in_w;
        }
    }
    Py_ssize_t closure;
    if (x->bound_first) { /* skipbound._bound, then its decisions within bQ + eps */
        for (Py_ssize_t i = 0; i < m; i++) depth[cone[i]] = i; /* local indices */
        int rc = bound_run(&g, cone, m, depth, cost, &in[X_PROW], n_p, x->horizon, bq, beta);
        if (rc) return -1;
        double top = 0.0;
        for (Py_ssize_t j = 0; j < m * n_a; j++) {
            if (bq[j] > top || bq[j] != bq[j]) top = bq[j];
            bq[j] += x->eps;
        }
        x->bound = top;
        if (!decisions_pass(x->kind, m, n_a, q_old, q_old, bq, adm, x->threshold, x->lam, x->tie,
                            fb)) {
            x->by_bound = 1;
            rc = finite_run(&g, &cone_of, m, fixed, x->horizon, q, &closure, x->finite);
            return rc ? (rc == -2 ? -2 : -1) : 0;
        }
    }
    int rc = finite_run(&g, &cone_of, m, fixed, x->horizon, q, &closure, x->finite);
    if (rc) return rc == -2 ? -2 : -1;
    x->code = decisions_pass(x->kind, m, n_a, q_old, q, width, adm, x->threshold, x->lam,
                             x->tie, fb);
    return 0;
}

static PyObject *exact_check(PyObject *self, PyObject *args) {
    PyObject *ins, *outs;
    int kind, safe, bound_first;
    Py_ssize_t n_a;
    long long horizon, sink, max_cone;
    double threshold, lam, tie, eps;
    if (!PyArg_ParseTuple(args, "O!O!(nLiddddiLLp)", &PyTuple_Type, &ins, &PyTuple_Type, &outs,
                          &n_a, &horizon, &kind, &threshold, &lam, &tie, &eps, &safe, &sink,
                          &max_cone, &bound_first))
        return NULL;
    if (PyTuple_GET_SIZE(ins) != N_X_IN || PyTuple_GET_SIZE(outs) != N_X_OUT) {
        PyErr_SetString(PyExc_ValueError, "exact_check: expected 17 inputs and 2 outputs");
        return NULL;
    }
    static const char in_kinds[] = "iidibdidiibbiidii";
    static const char *in_names[] = {
        "row_ptr", "succ", "prob", "next_q", "region", "Q", "prow", "cost", "e_row", "e_succ",
        "grows", "changed", "new_ptr", "new_col", "new_prob", "rev_ptr", "rev_rows"};
    Buf in[N_X_IN], out[N_X_OUT];
    Arg table[N_X_IN + N_X_OUT];
    memset(in, 0, sizeof(in));
    memset(out, 0, sizeof(out));
    for (int i = 0; i < N_X_IN; i++)
        table[i] = (Arg){PyTuple_GET_ITEM(ins, i), &in[i], in_kinds[i], 0, in_names[i]};
    table[N_X_IN] = (Arg){PyTuple_GET_ITEM(outs, 0), &out[X_CONE], 'i', 1, "cone"};
    table[N_X_IN + 1] = (Arg){PyTuple_GET_ITEM(outs, 1), &out[X_QOUT], 'd', 1, "q"};
    PyObject *result = NULL;
    int64_t *words = NULL;
    unsigned char *bytes = NULL;
    double *reals = NULL;
    if (get_all(table, N_ARGS(table))) goto done;
    Py_ssize_t n = len_of(&in[X_REGION]), n_rows = n * (n_a > 0 ? n_a : 1);
    Py_ssize_t n_p = len_of(&in[X_PROW]), n_e = len_of(&in[X_EROW]);
    Py_ssize_t cap = n_a > 0 ? len_of(&out[X_QOUT]) / n_a : 0;
    int ok = n_a >= 1 && horizon >= 1 && horizon <= SKIP_MAX_HORIZON && kind >= 0 && kind <= 2 &&
             len_of(&in[X_PTR]) == n_rows + 1 && len_of(&in[X_PROB]) == len_of(&in[X_SUCC]) &&
             len_of(&in[X_NEXTQ]) == n_rows && len_of(&in[X_Q]) == n_rows &&
             len_of(&in[X_COST]) == n_p && len_of(&in[X_ESUCC]) == n_e &&
             len_of(&in[X_GROWS]) == n_e && len_of(&in[X_CHANGED]) == n_rows &&
             len_of(&in[X_OVPTR]) == n_rows + 1 &&
             len_of(&in[X_OVPROB]) == len_of(&in[X_OVCOL]) && len_of(&in[X_RPTR]) == n + 1 &&
             len_of(&out[X_CONE]) == n && out[X_CONE].view.itemsize == 8;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError,
                        "exact_check: array lengths or dtypes do not match, or horizon outside 1..65536");
        goto done;
    }
    Py_ssize_t c1 = cap > 0 ? cap : 1;
    words = (int64_t *)malloc(sizeof(int64_t) * (size_t)(2 * (n > 0 ? n : 1)));
    bytes = (unsigned char *)malloc((size_t)(n + n_p + c1 * n_a + c1 + 1));
    /* q_old, width, bQ, then beta (cap) and the cone rows' costs (cap * n_a) */
    reals = (double *)malloc(sizeof(double) * (size_t)(4 * c1 * n_a + c1));
    if (!words || !bytes || !reals) {
        PyErr_NoMemory();
        goto done;
    }
    Exact x = {in, out, n, n_a, n_p, n_e, cap, horizon, sink, max_cone, kind, safe,
               bound_first, threshold, lam, tie, eps, 0, 0, 0, 0.0};
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = exact_run(&x, words, words + (n > 0 ? n : 1), bytes, bytes + n, reals, reals + c1 * n_a,
                   bytes + n + n_p, bytes + n + n_p + c1 * n_a, reals + 2 * c1 * n_a,
                   reals + 3 * c1 * n_a);
    Py_END_ALLOW_THREADS
    if (rc == -2) {
        PyErr_NoMemory();
        goto done;
    }
    if (rc < 0) {
        PyErr_SetString(PyExc_ValueError, "exact_check: an index is out of range");
        goto done;
    }
    result = Py_BuildValue("(innid)", rc, x.size, (Py_ssize_t)x.code, x.by_bound, x.bound);
done:
    free(words);
    free(bytes);
    free(reals);
    release_all(table, N_ARGS(table));
    return result;
}

/* ------------------------------------------------------------------ fold_pairs */

static const char fold_pairs_doc[] =
    "fold_pairs(r, j, w, keys, n, out_r, out_j, out_w, out_c, out_rows) -> (m, k, integral)\n\n"
    "The canonical observation arrays (r int64 ascending, j successors in [0, n), w float64;\n"
    "(r, j) strictly ascending) with one count added per key of keys (int64 ascending,\n"
    "row * n + successor; repeats allowed): a pair already present gets its weight plus its\n"
    "keys' count, a new one becomes an entry in its place.  Writes the m entries to out_r,\n"
    "out_j (j's item size), out_w and, when every weight is integral (and below 2^63),\n"
    "out_c (int64, the Counts' count array; integral = 1, else 0 and out_c is not\n"
    "meaningful), and the k distinct rows of the keys (ascending) to out_rows; the outputs\n"
    "need room for len(r) + len(keys) entries and len(keys) rows.  The arrays\n"
    "online_arrays.fold_pairs' numpy path gives, bit for bit (integer sums).  A non-canonical\n"
    "input, a successor outside [0, n) is a ValueError.";

static PyObject *fold_pairs(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[9];
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "OOOOnOOOOO", &o[0], &o[1], &o[2], &o[3], &n, &o[4], &o[5],
                          &o[6], &o[7], &o[8]))
        return NULL;
    Buf r = {0}, j = {0}, w = {0}, keys = {0}, orr = {0}, oj = {0}, ow = {0}, oc = {0};
    Buf orows = {0};
    Arg arrays[] = {
        {o[0], &r, 'i', 0, "r"},          {o[1], &j, 'i', 0, "j"},
        {o[2], &w, 'd', 0, "w"},          {o[3], &keys, 'i', 0, "keys"},
        {o[4], &orr, 'i', 1, "out_r"},    {o[5], &oj, 'i', 1, "out_j"},
        {o[6], &ow, 'd', 1, "out_w"},     {o[7], &oc, 'i', 1, "out_c"},
        {o[8], &orows, 'i', 1, "out_rows"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t nk = len_of(&r), np_ = len_of(&keys);
    if (len_of(&j) != nk || len_of(&w) != nk || r.view.itemsize != 8 ||
        keys.view.itemsize != 8 || orr.view.itemsize != 8 || oc.view.itemsize != 8 ||
        orows.view.itemsize != 8 || oj.view.itemsize != j.view.itemsize) {
        PyErr_SetString(PyExc_ValueError,
                        "fold_pairs: expected matching lengths (int64 r, keys, out_r, out_c, "
                        "out_rows; out_j of j's item size)");
        goto done;
    }
    Py_ssize_t room = len_of(&orr);
    if (n < 1 || (oj.view.itemsize == 4 && n - 1 > INT32_MAX) || nk > PY_SSIZE_T_MAX - np_ ||
        room < nk + np_ || len_of(&oj) < room ||
        len_of(&ow) < room || len_of(&oc) < room || len_of(&orows) < np_) {
        PyErr_SetString(PyExc_ValueError,
                        "fold_pairs: n must be positive (successors fitting out_j) and the "
                        "outputs need room for "
                        "len(r) + len(keys) entries and len(keys) rows");
        goto done;
    }
    const int64_t *rr = (const int64_t *)r.view.buf, *kk = (const int64_t *)keys.view.buf;
    const double *ww = (const double *)w.view.buf;
    int64_t *outr = (int64_t *)orr.view.buf, *outc = (int64_t *)oc.view.buf;
    int64_t *outrows = (int64_t *)orows.view.buf;
    double *outw = (double *)ow.view.buf;
    const char *jb = (const char *)j.view.buf;
    char *ojb = (char *)oj.view.buf;
    const Py_ssize_t js = j.view.itemsize;
    int bad = 0, integral = 1;
    Py_ssize_t m = 0, k = 0;
    Py_BEGIN_ALLOW_THREADS
    /* the inputs' order and ranges first (no index below is read unchecked); branch-free */
    for (Py_ssize_t q = 1; q < np_; q++) bad |= kk[q] < kk[q - 1];
    if (np_) bad |= kk[0] < 0;
#define CHECK_KEPT(T)                                                                         \
    do {                                                                                      \
        const T *jj_ = (const T *)jb;                                                         \
        int64_t pr_ = -1, pj_ = (int64_t)n;                                                   \
        for (Py_ssize_t i_ = 0; i_ < nk; i_++) {                                              \
            int64_t ri_ = rr[i_], ji_ = (int64_t)jj_[i_];                                     \
            bad |= (ri_ < pr_) | ((ri_ == pr_) & (ji_ <= pj_)) | (ji_ < 0) | (ji_ >= n);      \
            pr_ = ri_;                                                                        \
            pj_ = ji_;                                                                        \
        }                                                                                     \
    } while (0)
    if (js == 4) CHECK_KEPT(int32_t);
    else CHECK_KEPT(int64_t);
#undef CHECK_KEPT
    /* runs of kept entries copied by bytes, each pair key merged at its place */
#define KEPT_RUN(LO, HI)                                                                      \
    do {                                                                                      \
        Py_ssize_t c_ = (HI) - (LO);                                                          \
        memcpy(outr + m, rr + (LO), (size_t)c_ * 8);                                          \
        memcpy(ojb + m * js, jb + (LO) * js, (size_t)(c_ * js));                              \
        memcpy(outw + m, ww + (LO), (size_t)c_ * 8);                                          \
        for (Py_ssize_t t_ = 0; t_ < c_; t_++) {                                              \
            double v_ = ww[(LO) + t_];                                                        \
            int ok_ = fabs(v_) < 9.2e18; /* (false for NaN: the cast below stays defined) */  \
            int64_t c1_ = (int64_t)(ok_ ? v_ : 0.0);                                          \
            integral &= ok_ & ((double)c1_ == v_);                                            \
            outc[m + t_] = c1_;                                                               \
        }                                                                                     \
        m += c_;                                                                              \
    } while (0)
    Py_ssize_t i = 0, p = 0;
    while (!bad && p < np_) {
        int64_t kp = kk[p], rp = kp / (int64_t)n, sp = kp % (int64_t)n;
        Py_ssize_t q = p, lo = i;
        while (q < np_ && kk[q] == kp) q++;
        while (i < nk && (rr[i] < rp || (rr[i] == rp && at(&j, i) < sp))) i++;
        KEPT_RUN(lo, i);
        double weight = (double)(q - p);
        if (i < nk && rr[i] == rp && at(&j, i) == sp) weight += ww[i++];
        outr[m] = rp;
        put(&oj, m, sp);
        outw[m] = weight;
        if (integral && fabs(weight) < 9.2e18 && (double)(int64_t)weight == weight)
            outc[m] = (int64_t)weight;
        else
            integral = 0;
        m++;
        if (!k || outrows[k - 1] != rp) outrows[k++] = rp;
        p = q;
    }
    if (!bad) KEPT_RUN(i, nk);
#undef KEPT_RUN
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "fold_pairs: r/j not canonical (sorted, distinct, successors in "
                        "[0, n)) or keys not ascending and non-negative");
        goto done;
    }
    result = Py_BuildValue("nni", m, k, integral);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ pair_rows */

static const char pair_rows_doc[] =
    "pair_rows(r, j, w, pairs, want, n) -> (rows, succ, weight) as bytes\n\n"
    "The canonical observation entries of the MDP rows want (int64, strictly ascending) once\n"
    "one count per (row, successor) pair of pairs (flat int64: row, successor, row, ...) is\n"
    "added to the canonical arrays (r int64 sorted by (row, successor), j successors in\n"
    "[0, n), w float64): the rows' entries found by binary search, the pairs of those rows\n"
    "bucketed and sorted, each row's entries and pairs merged (a pair already present adds to\n"
    "its weight).  Returns int64 rows, successors of j's item size and float64 weights, the\n"
    "arrays online_arrays.rows_with_pairs' numpy path gives (integer sums: bit for bit).  A\n"
    "want row's entries out of order, a successor outside [0, n), a negative pair or an odd\n"
    "pairs length is a ValueError.";

static int cmp_i64(const void *a, const void *b) {
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

/* The first index of a (ascending, n items) whose item is >= v; branch-free steps (a
 * conditional move each: the searches' outcomes are unpredictable). */
static Py_ssize_t lower_bound(const int64_t *a, Py_ssize_t n, int64_t v) {
    if (n <= 0) return 0;
    const int64_t *base = a;
    while (n > 1) {
        Py_ssize_t half = n / 2;
        base = base[half] < v ? base + half : base;
        n -= half;
    }
    return (base - a) + (*base < v);
}

/* The index of v in want (ascending, n items), or -1. */
static Py_ssize_t bucket_search(const int64_t *want, Py_ssize_t n, int64_t v) {
    Py_ssize_t k = lower_bound(want, n, v);
    return k < n && want[k] == v ? k : -1;
}

static PyObject *pair_rows(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[5];
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "OOOOOn", &o[0], &o[1], &o[2], &o[3], &o[4], &n)) return NULL;
    Buf r = {0}, j = {0}, w = {0}, pairs = {0}, want = {0};
    Arg arrays[] = {
        {o[0], &r, 'i', 0, "r"},         {o[1], &j, 'i', 0, "j"}, {o[2], &w, 'd', 0, "w"},
        {o[3], &pairs, 'i', 0, "pairs"}, {o[4], &want, 'i', 0, "want"},
    };
    PyObject *result = NULL;
    Py_ssize_t *seg = NULL, *bucket_at = NULL;
    int32_t *slot = NULL;
    int64_t *succs = NULL, *out_r = NULL;
    char *out_j = NULL;
    double *out_w = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t nk = len_of(&r), np2 = len_of(&pairs), nw = len_of(&want);
    if (len_of(&j) != nk || len_of(&w) != nk || r.view.itemsize != 8 ||
        pairs.view.itemsize != 8 || want.view.itemsize != 8 || np2 % 2 || n < 1 ||
        (j.view.itemsize == 4 && n - 1 > INT32_MAX)) {
        PyErr_SetString(PyExc_ValueError,
                        "pair_rows: expected matching lengths, int64 r, pairs (even length) "
                        "and want, and n >= 1 (successors fitting j)");
        goto done;
    }
    Py_ssize_t np_ = np2 / 2, js = j.view.itemsize;
    const int64_t *rr = (const int64_t *)r.view.buf, *pp = (const int64_t *)pairs.view.buf;
    const int64_t *ww_ = (const int64_t *)want.view.buf;
    const double *wv = (const double *)w.view.buf;
    seg = malloc(((size_t)nw * 2 + 1) * sizeof(Py_ssize_t));
    bucket_at = malloc(((size_t)nw + 2) * sizeof(Py_ssize_t));
    succs = malloc(((size_t)np_ + 1) * sizeof(int64_t));
    if (!seg || !bucket_at || !succs) {
        PyErr_NoMemory();
        goto done;
    }
    int bad = 0;
    Py_ssize_t room = 0, m = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < nw && !bad; k++)
        if (ww_[k] < 0 || ww_[k] == INT64_MAX || (k && ww_[k] <= ww_[k - 1])) bad = 1;
    /* each want row's segment of r, checked: its row only, successors ascending in [0, n) */
    for (Py_ssize_t k = 0; k < nw && !bad; k++) {
        Py_ssize_t lo = lower_bound(rr, nk, ww_[k]), hi = lower_bound(rr, nk, ww_[k] + 1);
        if (hi < lo) hi = lo;
        for (Py_ssize_t t = lo; t < hi && !bad; t++) {
            int64_t jt = at(&j, t);
            if (rr[t] != ww_[k] || jt < 0 || jt >= (int64_t)n || (t > lo && jt <= at(&j, t - 1)))
                bad = 1;
        }
        seg[2 * k] = lo;
        seg[2 * k + 1] = hi;
        room += hi - lo;
    }
    /* the pairs of want rows, bucketed by row (counting sort), each bucket sorted; a pair's
     * bucket by a dense table over want's span when it is small (else binary search) */
    for (Py_ssize_t k = 0; k <= nw; k++) bucket_at[k] = 0;
    int64_t first = 0, span = 0;
    if (!bad && nw) {  /* (want checked: ascending, non-negative, no overflow) */
        first = ww_[0];
        span = ww_[nw - 1] - first + 1;
    }
    int dense = !bad && nw && nw < INT32_MAX && span <= 4 * (int64_t)(np_ + nw) + 4096;
    if (dense) {
        slot = malloc((size_t)span * sizeof(int32_t));
        if (!slot) dense = 0;
        else {
            memset(slot, 0xff, (size_t)span * sizeof(int32_t));
            for (Py_ssize_t k = 0; k < nw; k++) slot[ww_[k] - first] = (int32_t)k;
        }
    }
#define BUCKET_OF(A)                                                                          \
    (dense ? ((A) - first < span && (A) >= first ? (Py_ssize_t)slot[(A) - first] : -1)        \
           : bucket_search(ww_, nw, (A)))
    for (Py_ssize_t q = 0; q < np_ && !bad; q++) {
        int64_t a = pp[2 * q], b = pp[2 * q + 1];
        if (a < 0 || b < 0 || b >= (int64_t)n) {
            bad = 1;
            break;
        }
        Py_ssize_t k = BUCKET_OF(a);
        if (k >= 0) bucket_at[k + 1]++;
    }
    for (Py_ssize_t k = 0; k < nw && !bad; k++) bucket_at[k + 1] += bucket_at[k];
    if (!bad) {
        for (Py_ssize_t q = 0; q < np_; q++) {
            int64_t a = pp[2 * q];
            Py_ssize_t k = BUCKET_OF(a);
            if (k >= 0) succs[bucket_at[k]++] = pp[2 * q + 1];
        }
#undef BUCKET_OF
        /* bucket_at[k] now ends bucket k; shift back so bucket k = [at[k], at[k + 1]) */
        for (Py_ssize_t k = nw; k > 0; k--) bucket_at[k] = bucket_at[k - 1];
        bucket_at[0] = 0;
        for (Py_ssize_t k = 0; k < nw; k++) {
            Py_ssize_t lo = bucket_at[k], hi = bucket_at[k + 1];
            if (hi - lo > 1) qsort(succs + lo, (size_t)(hi - lo), sizeof(int64_t), cmp_i64);
        }
        room += bucket_at[nw];
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "pair_rows: want not strictly ascending and non-negative, a want row's "
                        "entries not canonical, or a pair outside [0, n)");
        goto done;
    }
    out_r = malloc(((size_t)room + 1) * 8);
    out_j = malloc(((size_t)room + 1) * (size_t)js);
    out_w = malloc(((size_t)room + 1) * 8);
    if (!out_r || !out_j || !out_w) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < nw; k++) {
        Py_ssize_t t = seg[2 * k], t_end = seg[2 * k + 1];
        Py_ssize_t q = bucket_at[k], q_end = bucket_at[k + 1];
        while (t < t_end || q < q_end) {
            int64_t jt = t < t_end ? at(&j, t) : INT64_MAX, sq = q < q_end ? succs[q] : INT64_MAX;
            int64_t succ = jt < sq ? jt : sq;
            double weight = 0.0;
            if (jt == succ) weight = wv[t++];
            while (q < q_end && succs[q] == succ) {
                weight += 1.0;
                q++;
            }
            out_r[m] = ww_[k];
            if (js == 4) ((int32_t *)out_j)[m] = (int32_t)succ;
            else ((int64_t *)out_j)[m] = succ;
            out_w[m] = weight;
            m++;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_BuildValue("(y#y#y#)", (const char *)out_r, m * 8, out_j, m * js,
                           (const char *)out_w, m * 8);
done:
    free(seg);
    free(slot);
    free(bucket_at);
    free(succs);
    free(out_r);
    free(out_j);
    free(out_w);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ group_pairs */

static const char group_pairs_doc[] =
    "group_pairs(dr, dj, dc, pairs, start, out_r, out_j, out_c) -> int\n\n"
    "The recorded (row, successor) pairs grouped: dr/dj/dc (int64, int64, float64) are\n"
    "canonical (sorted by (row, successor), no pair twice, counts > 0); pairs[start:] (a list\n"
    "of ints, flat: row, successor, row, ...; OnlineModel.record's list, read in place) are\n"
    "pairs recorded since, one count each.  Writes the canonical arrays of both together to\n"
    "out_r, out_j (int64) and out_c (float64), room for len(dr) + the new pairs, and returns\n"
    "their length (a pair's count is its dc plus its number of new items: integer sums,\n"
    "exact; the outputs must not be the inputs).  Sorts only\n"
    "the new pairs (a radix sort of 64-bit keys; O(D + T)): the skip test's pairs, grouped\n"
    "per row once, not scanned again per test (online_arrays.group_pairs).  Groups out of\n"
    "order, an item not an int, a negative row or successor or an odd number of new items\n"
    "is a ValueError.";

typedef struct {
    int64_t row, succ;
} Pair;

static int cmp_pair(const void *a, const void *b) {
    const Pair *x = (const Pair *)a, *y = (const Pair *)b;
    if (x->row != y->row) return (x->row > y->row) - (x->row < y->row);
    return (x->succ > y->succ) - (x->succ < y->succ);
}

/* Sorts keys[0:n] (LSD radix, 8 bits a pass, scratch tmp[0:n]; the sorted keys end in keys),
 * the passes over bytes no two keys differ in left out beforehand (their counting pass too: a
 * pair key has at most four varying bytes). */
static void radix_sort_varying(uint64_t *keys, uint64_t *tmp, Py_ssize_t n) {
    if (n < 2) return;
    uint64_t diff = 0;
    for (Py_ssize_t i = 1; i < n; i++) diff |= keys[i] ^ keys[0];
    size_t count[256];
    uint64_t *src = keys, *dst = tmp;
    for (int shift = 0; shift < 64; shift += 8) {
        if (!((diff >> shift) & 0xff)) continue;
        memset(count, 0, sizeof(count));
        for (Py_ssize_t i = 0; i < n; i++) count[(src[i] >> shift) & 0xff]++;
        size_t sum = 0;
        for (int d = 0; d < 256; d++) {
            size_t c = count[d];
            count[d] = sum;
            sum += c;
        }
        for (Py_ssize_t i = 0; i < n; i++) dst[count[(src[i] >> shift) & 0xff]++] = src[i];
        uint64_t *x = src;
        src = dst;
        dst = x;
    }
    if (src != keys) memcpy(keys, src, (size_t)n * sizeof(uint64_t));
}

/* Reads the nt new pairs list[start:] (flat row, successor) into t with the GIL held: 1 if
 * every pair fits a 64-bit key (row < 2^31, successor < 2^32), 0 if not, -1 with a
 * ValueError naming who on an item that is not a non-negative int. */
static int read_pairs(PyObject *list, Py_ssize_t start, Py_ssize_t nt, Pair *t, const char *who) {
    int narrow = 1;
    for (Py_ssize_t q = 0; q < nt; q++) {
        if (q + 8 < nt) { /* (the items' objects, cold after the steps that made them) */
            __builtin_prefetch(PyList_GET_ITEM(list, start + 2 * (q + 8)));
            __builtin_prefetch(PyList_GET_ITEM(list, start + 2 * (q + 8) + 1));
        }
        PyObject *a = PyList_GET_ITEM(list, start + 2 * q), *b = PyList_GET_ITEM(list, start + 2 * q + 1);
        long long x = PyLong_Check(a) ? PyLong_AsLongLong(a) : -1;
        long long y = PyLong_Check(b) ? PyLong_AsLongLong(b) : -1;
        if ((x == -1 || y == -1) && PyErr_Occurred()) PyErr_Clear();
        if (x < 0 || y < 0) {
            PyErr_Format(PyExc_ValueError, "%s: a new pair item is not a non-negative int", who);
            return -1;
        }
        t[q].row = x;
        t[q].succ = y;
        if (x >= ((int64_t)1 << 31) || y >= ((int64_t)1 << 32)) narrow = 0;
    }
    return narrow;
}

/* Sorts the nt pairs t by (row, successor): a radix sort of 64-bit keys (scratch keys[0:2 nt])
 * when narrow, else qsort (no GIL needed). */
static void sort_pairs(Pair *t, uint64_t *keys, Py_ssize_t nt, int narrow) {
    if (nt < 2) return;
    if (!narrow) {
        qsort(t, (size_t)nt, sizeof(Pair), cmp_pair);
        return;
    }
    for (Py_ssize_t q = 0; q < nt; q++) keys[q] = ((uint64_t)t[q].row << 32) | (uint64_t)t[q].succ;
    radix_sort_varying(keys, keys + nt, nt);
    for (Py_ssize_t q = 0; q < nt; q++) {
        t[q].row = (int64_t)(keys[q] >> 32);
        t[q].succ = (int64_t)(keys[q] & 0xffffffffu);
    }
}

/* The groups dr / dj / dc (nd items) with the nt sorted pairs t merged in, into out_* (room
 * for nd + nt): the merged length, or -1 if the groups are not canonical (no GIL needed). */
static Py_ssize_t merge_groups(const int64_t *rr, const int64_t *jj, const double *cc,
                               Py_ssize_t nd, const Pair *t, Py_ssize_t nt, int64_t *out_r,
                               int64_t *out_j, double *out_c) {
    Py_ssize_t a = 0, q = 0, m = 0;
    while (a < nd || q < nt) {
        int from_d;
        if (a < nd) {
            if (rr[a] < 0 || jj[a] < 0 || !(cc[a] > 0) ||
                (a && (rr[a] < rr[a - 1] || (rr[a] == rr[a - 1] && jj[a] <= jj[a - 1]))))
                return -1;
        }
        if (a >= nd) from_d = 0;
        else if (q >= nt) from_d = 1;
        else from_d = rr[a] < t[q].row || (rr[a] == t[q].row && jj[a] <= t[q].succ);
        int64_t row = from_d ? rr[a] : t[q].row, succ = from_d ? jj[a] : t[q].succ;
        double count = from_d ? cc[a++] : 0.0;
        while (q < nt && t[q].row == row && t[q].succ == succ) {
            count += 1.0;
            q++;
        }
        out_r[m] = row;
        out_j[m] = succ;
        out_c[m++] = count;
    }
    return m;
}

/* Three bytearrays of m int64 / int64 / float64 items from C arrays (NULL on error). */
static PyObject *three_bytearrays(const int64_t *a, const int64_t *b, const double *c,
                                  Py_ssize_t m) {
    PyObject *x = PyByteArray_FromStringAndSize((const char *)a, m * 8);
    PyObject *y = x ? PyByteArray_FromStringAndSize((const char *)b, m * 8) : NULL;
    PyObject *z = y ? PyByteArray_FromStringAndSize((const char *)c, m * 8) : NULL;
    PyObject *out = z ? PyTuple_Pack(3, x, y, z) : NULL;
    Py_XDECREF(x);
    Py_XDECREF(y);
    Py_XDECREF(z);
    return out;
}

static PyObject *group_pairs(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[6], *list;
    Py_ssize_t start;
    if (!PyArg_ParseTuple(args, "OOOO!nOOO", &o[0], &o[1], &o[2], &PyList_Type, &list, &start,
                          &o[3], &o[4], &o[5]))
        return NULL;
    Buf dr = {0}, dj = {0}, dc = {0}, orr = {0}, ojj = {0}, occ = {0};
    Arg arrays[] = {
        {o[0], &dr, 'i', 0, "dr"},       {o[1], &dj, 'i', 0, "dj"},
        {o[2], &dc, 'd', 0, "dc"},       {o[3], &orr, 'i', 1, "out_r"},
        {o[4], &ojj, 'i', 1, "out_j"},   {o[5], &occ, 'd', 1, "out_c"},
    };
    PyObject *result = NULL;
    Pair *t = NULL;
    uint64_t *keys = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t nd = len_of(&dr), size = PyList_GET_SIZE(list);
    Py_ssize_t nt = start >= 0 && start <= size ? (size - start) / 2 : 0;
    const char *bo[] = {dr.view.buf, dj.view.buf, dc.view.buf, orr.view.buf, ojj.view.buf,
                        occ.view.buf};
    int aliased = 0;
    for (int x = 0; x < 3; x++)
        for (int y = 3; y < 6; y++) {
            const Buf *bx = arrays[x].buf, *by = arrays[y].buf;
            if (bo[x] < bo[y] + by->view.len && bo[y] < bo[x] + bx->view.len) aliased = 1;
        }
    if (len_of(&dj) != nd || len_of(&dc) != nd || dr.view.itemsize != 8 ||
        dj.view.itemsize != 8 || start < 0 || start > size || (size - start) % 2 ||
        orr.view.itemsize != 8 || ojj.view.itemsize != 8 || len_of(&orr) < nd + nt ||
        len_of(&ojj) < nd + nt || len_of(&occ) < nd + nt || aliased) {
        PyErr_SetString(PyExc_ValueError,
                        "group_pairs: expected int64 dr and dj, float64 dc of one length, "
                        "0 <= start <= len(pairs) with an even number of new items, and int64 / "
                        "int64 / float64 outputs with room for both, apart from the inputs");
        goto done;
    }
    int64_t *out_r = (int64_t *)orr.view.buf, *out_j = (int64_t *)ojj.view.buf;
    double *out_c = (double *)occ.view.buf;
    t = malloc(((size_t)nt + 1) * sizeof(Pair));
    keys = malloc(((size_t)nt * 2 + 1) * sizeof(uint64_t));
    if (!t || !keys) {
        PyErr_NoMemory();
        goto done;
    }
    int narrow = read_pairs(list, start, nt, t, "group_pairs");
    if (narrow < 0) goto done;
    const int64_t *rr = (const int64_t *)dr.view.buf, *jj = (const int64_t *)dj.view.buf;
    const double *cc = (const double *)dc.view.buf;
    int bad = 0;
    Py_ssize_t m = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < nd && !bad; k++)
        if (rr[k] < 0 || jj[k] < 0 || !(cc[k] > 0) ||
            (k && (rr[k] < rr[k - 1] || (rr[k] == rr[k - 1] && jj[k] <= jj[k - 1]))))
            bad = 1;
    if (!bad) sort_pairs(t, keys, nt, narrow);
    if (!bad) { /* (checked before anything is written) */
        m = merge_groups(rr, jj, cc, nd, t, nt, out_r, out_j, out_c);
        if (m < 0) bad = 1;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "group_pairs: groups not canonical (sorted by (row, successor), counts > "
                        "0, non-negative)");
        goto done;
    }
    result = PyLong_FromSsize_t(m);
done:
    free(t);
    free(keys);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ pair_estimates */

static const char pair_estimates_doc[] =
    "pair_estimates(pr, pj, pv, r, j, w, dr, dj, dc, want) -> (owner, succ, prob) as\n"
    "bytearrays\n\n"
    "Eq. 7's estimates of the MDP rows want (int64, strictly ascending) in one call: the\n"
    "prior's canonical arrays (pr int64, pj, pv float64), the kept observations' (r int64,\n"
    "j, w float64) and the grouped pairs not folded in yet (dr, dj int64, dc float64 counts;\n"
    "group_pairs), each row's segments found by binary search.  Per successor the\n"
    "observation weight is w + dc (an entry with weight <= 0 is dropped), then prior +\n"
    "observation (weights <= 0 dropped), each row normalized by its sum in successor order:\n"
    "pair_rows followed by row_estimates, bit for bit, without scanning every pair.\n"
    "Returns int64 owners (positions in want), int64 successors and float64 probabilities.\n"
    "A row's entries out of order, a negative successor or want not strictly ascending is a\n"
    "ValueError.";

/* The first index >= from of a (ascending, n items) whose item is >= v, found by galloping
 * from `from` (the wanted rows ascend, so each row's segment starts at or after the last
 * one's end: a few nearby reads instead of a binary search over the whole array).  Any
 * result lies in [from, n]. */
static Py_ssize_t gallop(const int64_t *a, Py_ssize_t n, Py_ssize_t from, int64_t v) {
    if (from >= n || a[from] >= v) return from < n ? from : n;
    Py_ssize_t lo = from, step = 1; /* a[lo] < v */
    while (lo + step < n && a[lo + step] < v) {
        lo += step;
        step *= 2;
    }
    Py_ssize_t hi = lo + step < n ? lo + step : n; /* a[hi] >= v (or hi = n) */
    return lo + 1 + lower_bound(a + lo + 1, hi - lo - 1, v);
}

/* The next entry of a row's merged observations (kept entries t.., grouped pairs q..):
 * its successor (INT64_MAX at the end) and weight. */
static inline int64_t next_observed(const Buf *j, const double *w, Py_ssize_t *t, Py_ssize_t t_end,
                                    const int64_t *dj, const double *dc, Py_ssize_t *q,
                                    Py_ssize_t q_end, double *weight) {
    int64_t jt = *t < t_end ? at(j, *t) : INT64_MAX, sq = *q < q_end ? dj[*q] : INT64_MAX;
    if (jt == INT64_MAX && sq == INT64_MAX) return INT64_MAX;
    if (jt == sq) {
        *weight = w[(*t)++] + dc[(*q)++];
        return jt;
    }
    if (jt < sq) {
        *weight = w[(*t)++];
        return jt;
    }
    *weight = dc[(*q)++];
    return sq;
}

/* The inputs of an estimate (pair_estimates, estimate_pairs): the prior's, the kept
 * observations' and the grouped pairs' arrays (rows int64, successors pj / j int32 or int64,
 * dj int64, weights float64) and their lengths. */
typedef struct {
    const int64_t *prr, *rr, *drr, *djj;
    const double *pw, *ow, *dcc;
    const Buf *pj, *j;
    Py_ssize_t n_p, n_o, n_d;
} EstIn;

/* Pass 1 of an estimate: per wanted row k its segments [seg[6k + 2s], seg[6k + 2s + 1]) in
 * the prior (s = 0), the observations (1) and the groups (2), found by galloping, and in
 * *room their total length.  1 if want is not strictly ascending and non-negative or an
 * array is not sorted by row (seg then partly written), else 0.  No GIL needed. */
static int est_segments(const EstIn *x, const int64_t *ww, Py_ssize_t nw, Py_ssize_t *seg,
                        Py_ssize_t *room) {
    const int64_t *rows[3] = {x->prr, x->rr, x->drr};
    Py_ssize_t lens[3] = {x->n_p, x->n_o, x->n_d}, total = 0;
    for (Py_ssize_t k = 0; k < nw; k++) {
        int64_t v = ww[k];
        if (v < 0 || v == INT64_MAX || (k && v <= ww[k - 1])) return 1;
        for (int s = 0; s < 3; s++) {
            Py_ssize_t from = k ? seg[6 * (k - 1) + 2 * s + 1] : 0;
            Py_ssize_t lo = gallop(rows[s], lens[s], from, v), hi = gallop(rows[s], lens[s], lo, v + 1);
            if (hi < lo) hi = lo;
            for (Py_ssize_t t = lo; t < hi; t++)
                if (rows[s][t] != v) return 1; /* (not sorted by row) */
            seg[6 * k + 2 * s] = lo;
            seg[6 * k + 2 * s + 1] = hi;
            total += hi - lo;
        }
    }
    *room = total;
    return 0;
}

/* Pass 2: the estimates of the nw rows of est_segments' seg into out_o / out_s / out_p (room
 * items each), their number in *m.  1 if a row's successors are not strictly ascending or
 * negative, else 0.  No GIL needed. */
static int est_write(const EstIn *x, Py_ssize_t nw, const Py_ssize_t *seg, Py_ssize_t room,
                     int64_t *out_o, int64_t *out_s, double *out_p, Py_ssize_t *m_out) {
    const Buf *pj = x->pj, *j = x->j;
    const double *pw = x->pw, *ow = x->ow, *dcc = x->dcc;
    const int64_t *djj = x->djj;
    Py_ssize_t m = 0;
    int bad = 0;
    for (Py_ssize_t k = 0; k < nw && !bad; k++) {
        const Py_ssize_t *g = seg + 6 * k;
        Py_ssize_t a = g[0], a_end = g[1], t = g[2], t_end = g[3], q = g[4], q_end = g[5];
        Py_ssize_t first = m;
        int64_t last = INT64_MIN, last_t = INT64_MIN, last_q = INT64_MIN;
        double wb = 0.0;
        int64_t jb;
        /* observations: kept entries + grouped pairs, those with weight <= 0 dropped */
        do {
            Py_ssize_t t0 = t, q0 = q;
            jb = next_observed(j, ow, &t, t_end, djj, dcc, &q, q_end, &wb);
            if (t > t0) {
                int64_t y = at(j, t0);
                if (y <= last_t) bad = 1;
                last_t = y;
            }
            if (q > q0) {
                if (djj[q0] <= last_q) bad = 1;
                last_q = djj[q0];
            }
        } while (!bad && jb != INT64_MAX && !(wb > 0));
        while (!bad && (a < a_end || jb != INT64_MAX)) {
            int64_t ja = a < a_end ? at(pj, a) : INT64_MAX;
            int64_t jj = ja < jb ? ja : jb;
            double v;
            int take_b = 0;
            if (ja == jb) {
                v = pw[a++] + wb;
                take_b = 1;
            } else if (ja < jb) {
                v = pw[a++];
            } else {
                v = wb;
                take_b = 1;
            }
            if (jj <= last || jj < 0) {
                bad = 1;
                break;
            }
            last = jj;
            if (take_b) {
                do {
                    Py_ssize_t t0 = t, q0 = q;
                    jb = next_observed(j, ow, &t, t_end, djj, dcc, &q, q_end, &wb);
                    if (t > t0) {
                        int64_t y = at(j, t0);
                        if (y <= last_t) bad = 1;
                        last_t = y;
                    }
                    if (q > q0) {
                        if (djj[q0] <= last_q) bad = 1;
                        last_q = djj[q0];
                    }
                } while (!bad && jb != INT64_MAX && !(wb > 0));
            }
            if (!(v > 0)) continue;
            if (m >= room) {
                bad = 1;
                break;
            }
            out_o[m] = k;
            out_s[m] = jj;
            out_p[m++] = v;
        }
        double total = 0.0;
        for (Py_ssize_t e = first; e < m; e++) total += out_p[e];
        for (Py_ssize_t e = first; e < m; e++) out_p[e] = out_p[e] / total;
    }
    *m_out = m;
    return bad;
}

static PyObject *pair_estimates(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[10];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9]))
        return NULL;
    Buf pr = {0}, pj = {0}, pv = {0}, r = {0}, j = {0}, w = {0}, dr = {0}, dj = {0}, dc = {0};
    Buf want = {0};
    Arg arrays[] = {
        {o[0], &pr, 'i', 0, "pr"}, {o[1], &pj, 'i', 0, "pj"}, {o[2], &pv, 'd', 0, "pv"},
        {o[3], &r, 'i', 0, "r"},   {o[4], &j, 'i', 0, "j"},   {o[5], &w, 'd', 0, "w"},
        {o[6], &dr, 'i', 0, "dr"}, {o[7], &dj, 'i', 0, "dj"}, {o[8], &dc, 'd', 0, "dc"},
        {o[9], &want, 'i', 0, "want"},
    };
    PyObject *result = NULL;
    Py_ssize_t *seg = NULL;
    int64_t *out_o = NULL, *out_s = NULL;
    double *out_p = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n_p = len_of(&pr), n_o = len_of(&r), n_d = len_of(&dr), nw = len_of(&want);
    if (len_of(&pj) != n_p || len_of(&pv) != n_p || len_of(&j) != n_o || len_of(&w) != n_o ||
        len_of(&dj) != n_d || len_of(&dc) != n_d || pr.view.itemsize != 8 ||
        r.view.itemsize != 8 || dr.view.itemsize != 8 || dj.view.itemsize != 8 ||
        want.view.itemsize != 8) {
        PyErr_SetString(PyExc_ValueError,
                        "pair_estimates: expected matching lengths per array triple and int64 "
                        "pr, r, dr, dj and want");
        goto done;
    }
    EstIn x = {
        (const int64_t *)pr.view.buf, (const int64_t *)r.view.buf,
        (const int64_t *)dr.view.buf, (const int64_t *)dj.view.buf,
        (const double *)pv.view.buf,  (const double *)w.view.buf,
        (const double *)dc.view.buf,  &pj, &j, n_p, n_o, n_d,
    };
    const int64_t *ww = (const int64_t *)want.view.buf;
    seg = malloc(((size_t)nw * 6 + 1) * sizeof(Py_ssize_t));
    if (!seg) {
        PyErr_NoMemory();
        goto done;
    }
    int bad = 0;
    Py_ssize_t room = 0, m = 0;
    Py_BEGIN_ALLOW_THREADS
    bad = est_segments(&x, ww, nw, seg, &room);
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "pair_estimates: want not strictly ascending and non-negative, or an "
                        "array not sorted by row");
        goto done;
    }
    out_o = malloc(((size_t)room + 1) * 8);
    out_s = malloc(((size_t)room + 1) * 8);
    out_p = malloc(((size_t)room + 1) * 8);
    if (!out_o || !out_s || !out_p) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    bad = est_write(&x, nw, seg, room, out_o, out_s, out_p, &m);
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "pair_estimates: a row's successors not strictly ascending or negative");
        goto done;
    }
    result = three_bytearrays(out_o, out_s, out_p, m);
done:
    free(seg);
    free(out_o);
    free(out_s);
    free(out_p);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ skip_absorb */

static const char skip_absorb_doc[] =
    "skip_absorb(inputs, work, params, resume=None) -> (int, int, int, int, int, int, float, int,\n"
    "                                                   int, int, int, int)\n\n"
    "A finite-horizon skip test absorbed in one call, on its common path (shield/skipfused.py:\n"
    "the state the skipper's last absorption installed, whose arrays it holds alone):\n"
    "changed_rows, exact_check and, when no decision changes, absorb_rows in place, then\n"
    "absorb_deferred's writes (Q and V of the cone, the held marks).  inputs = (mdp_ptr,\n"
    "mdp_succ, mdp_prob, known, rows, new_owner, new_succ, new_prob, sorted_keys, sorted_index,\n"
    "next_q, V, Q, starts, row_ptr, succ, prob, region, actions, rev_ptr, rev_rows, mdp_succ_buf,\n"
    "mdp_prob_buf, succ_buf, prob_buf, rev_rows_buf, marked, grown, mdp_end, end, rev_end):\n"
    "changed_rows' and exact_check's inputs (starts may be None; mdp_succ, mdp_prob, succ,\n"
    "prob and rev_rows may be None: their buffer's first ptr[-1] items), the entry buffers the\n"
    "state's entry arrays are the beginnings of (absorb_rows in place: row pointers, W,\n"
    "actions, V, Q written where they lie), the held marks (bool[n]: states whose values were\n"
    "replaced, changed states of skips that gained transitions) and the row ends of the MDP,\n"
    "the product and the reverse graph (int64, one per row): a layout with gaps, row r is\n"
    "[ptr[r], end[r]) and ptr's last item the entries in use (the entry arrays that long;\n"
    "plain CSR when end = ptr[1:]).  A rewritten row that keeps its length stays where it\n"
    "lies, one that grows is written past the entries in use (ptr, end and the last item\n"
    "updated), so nothing else moves (shield/skipfused.Pending builds plain CSR from it).\n"
    "work = (prow, which, cost, half_d, e_row, e_succ, grows,\n"
    "e_prob, changed, new_ptr, new_col, new_prob, cone, q, changed_states, redo, added_succ,\n"
    "added_row): the outputs of the stages, kept by the caller (any contents; changed is\n"
    "cleared here).  params = (n_q, n_actions, initial, horizon, kind, threshold, lam, tie,\n"
    "eps, safe, sink, max_cone, bound_first) as changed_rows' and exact_check's.  Returns\n"
    "(status, rows, entries, size, code, by_bound, bound, graph, mdp entries, product entries,\n"
    "reverse entries, gained): status 0 absorbed (size 0: no value moved; graph 3: no row\n"
    "gained a successor, W, actions and reverse graph untouched); 1, 2 changed_rows' codes;\n"
    "10 to 14 exact_check's statuses (11: ask is_rounding_safe, call again); 20 a decision\n"
    "changes (code: call again with resume = (rows, entries, size, new_ptr[n_rows]) to absorb it\n"
    "all the same, the work arrays untouched since: the test is not run again); 21 an old\n"
    "successor lost all its mass; 22 no room in place; 30 the work\n"
    "arrays are too small (rows, entries: the sizes needed).  Nothing but work is written\n"
    "unless the status is 0.";

enum {
    F_MPTR, F_MSUCC, F_MPROB, F_KNOWN, F_ROWS, F_OWNER, F_NSUCC, F_NPROB, F_KEYS, F_INDEX,
    F_NEXTQ, F_V, F_Q, F_STARTS, F_PTR, F_SUCC, F_PROB, F_REGION, F_ACTIONS, F_RPTR, F_RROWS,
    F_MSUCC_BUF, F_MPROB_BUF, F_SUCC_BUF, F_PROB_BUF, F_RROWS_BUF, F_MARKED, F_GROWN, F_MEND,
    F_PEND, F_REND, N_F_IN,
    W_PROW = 0, W_WHICH, W_COST, W_HALFD, W_EROW, W_ESUCC, W_GROWS, W_EPROB, W_CHANGED,
    W_OVPTR, W_OVCOL, W_OVPROB, W_CONE, W_Q, W_CSTATES, W_REDO, W_ASUCC, W_AROW, N_W
};

/* A copy of b (not released: b is) cut to its first n items. */
static inline Buf cut_to(const Buf *b, Py_ssize_t n) {
    Buf c = *b;
    c.held = 0;
    if (n >= 0 && n < len_of(b)) c.view.len = n * c.view.itemsize;
    return c;
}

typedef struct {
    Buf *f, *w;
    int64_t n_q, n_a, initial, horizon, sink, max_cone;
    int kind, safe, bound_first;
    double threshold, lam, tie, eps;
    Py_ssize_t n, n_p, n_e, size, m_mdp, m_prod, m_rev, n_added;
    int code, by_bound, graph;
    double bound;
    int resume; /* absorb what a call that returned 20 left in the work arrays */
    /* the kept scratch (skip_absorb_scratch): depth -1 on every state on entry (depth_clean)
     * and on return (clean_after; 0: clear it all next time), finite_run's block, and
     * changed_rows' rows sorted (NULL: absorb_run sorts them) */
    int depth_clean, clean_after;
    void *finite;
    const RowAt *order;
} Fused;

/* The stages after changed_rows (no GIL): exact_run, absorb_run in place, the values.
 * Scratch as exact_check's and absorb_rows' wrappers allocate it.  The status, or -1 / -2
 * (an index out of range / no memory). */
static int fused_after(Fused *x, Py_ssize_t n_on, int64_t *words, unsigned char *bytes,
                       double *reals, Py_ssize_t cap_q, Py_ssize_t c1, int64_t *scratch,
                       Edge *edges, unsigned char *queued) {
    Buf *f = x->f, *w = x->w;
    Py_ssize_t n = x->n, n_a = x->n_a, n_p = x->n_p, n_e = x->n_e;
    Buf xin[N_X_IN], xout[N_X_OUT];
    xin[X_PTR] = cut_to(&f[F_PTR], -1);
    xin[X_SUCC] = cut_to(&f[F_SUCC], -1);
    xin[X_PROB] = cut_to(&f[F_PROB], -1);
    xin[X_NEXTQ] = cut_to(&f[F_NEXTQ], -1);
    xin[X_REGION] = cut_to(&f[F_REGION], -1);
    xin[X_Q] = cut_to(&f[F_Q], -1);
    xin[X_PROW] = cut_to(&w[W_PROW], n_p);
    xin[X_COST] = cut_to(&w[W_COST], n_p);
    xin[X_EROW] = cut_to(&w[W_EROW], n_e);
    xin[X_ESUCC] = cut_to(&w[W_ESUCC], n_e);
    xin[X_GROWS] = cut_to(&w[W_GROWS], n_e);
    xin[X_CHANGED] = cut_to(&w[W_CHANGED], -1);
    xin[X_OVPTR] = cut_to(&w[W_OVPTR], -1);
    xin[X_OVCOL] = cut_to(&w[W_OVCOL], n_on);
    xin[X_OVPROB] = cut_to(&w[W_OVPROB], n_on);
    xin[X_RPTR] = cut_to(&f[F_RPTR], -1);
    xin[X_RROWS] = cut_to(&f[F_RROWS], -1);
    xout[X_CONE] = cut_to(&w[W_CONE], -1);
    xout[X_QOUT] = cut_to(&w[W_Q], -1);
    int rc;
    if (!x->resume) { /* (resume: the work arrays hold this test's rows, cone and Q'_H) */
        Exact ex = {xin, xout, n, n_a, n_p, n_e, cap_q, x->horizon, x->sink, x->max_cone,
                    x->kind, x->safe, x->bound_first, x->threshold, x->lam, x->tie, x->eps,
                    0, 0, 0, 0.0, (const int64_t *)f[F_PEND].view.buf,
                    (const int64_t *)f[F_REND].view.buf, x->depth_clean, -1, x->finite};
        x->clean_after = 0;
        rc = exact_run(&ex, words, words + n, bytes, bytes + n, reals, reals + c1 * n_a,
                       bytes + n + n_p, bytes + n + n_p + c1 * n_a, reals + 2 * c1 * n_a,
                       reals + 3 * c1 * n_a);
        if (rc >= 0 && ex.dirty >= 0) { /* depth back to -1 where the searches left it */
            const int64_t *queue = words + n;
            for (Py_ssize_t i = 0; i < ex.dirty; i++) words[queue[i]] = -1;
            x->clean_after = 1;
        }
        if (rc < 0) return rc;
        x->size = ex.size;
        x->code = ex.code;
        x->by_bound = ex.by_bound;
        x->bound = ex.bound;
        if (rc == 13) x->size = 0; /* no row moves a value: absorbed with an empty cone */
        else if (rc) return rc;
        else if (ex.code && !ex.by_bound) return 20;
    }
    /* absorb_rows in place */
    Buf ain[N_IN_ARRAYS], aout[N_OUT_ARRAYS];
    ain[A_MPTR] = cut_to(&f[F_MPTR], -1);
    ain[A_MSUCC] = cut_to(&f[F_MSUCC], -1);
    ain[A_MPROB] = cut_to(&f[F_MPROB], -1);
    ain[A_ROWS] = cut_to(&f[F_ROWS], -1);
    ain[A_OWNER] = cut_to(&f[F_OWNER], -1);
    ain[A_NSUCC] = cut_to(&f[F_NSUCC], -1);
    ain[A_NPROB] = cut_to(&f[F_NPROB], -1);
    ain[A_PTR] = cut_to(&f[F_PTR], -1);
    ain[A_SUCC] = cut_to(&f[F_SUCC], -1);
    ain[A_PROB] = cut_to(&f[F_PROB], -1);
    ain[A_NEXTQ] = cut_to(&f[F_NEXTQ], -1);
    ain[A_PROW] = xin[X_PROW];
    ain[A_EROW] = xin[X_EROW];
    ain[A_ESUCC] = xin[X_ESUCC];
    ain[A_GROWS] = xin[X_GROWS];
    ain[A_EPROB] = cut_to(&w[W_EPROB], n_e);
    ain[A_OVPTR] = xin[X_OVPTR];
    ain[A_OVCOL] = xin[X_OVCOL];
    ain[A_OVPROB] = xin[X_OVPROB];
    ain[A_RPTR] = cut_to(&f[F_RPTR], -1);
    ain[A_RROWS] = cut_to(&f[F_RROWS], -1);
    ain[A_REGION] = cut_to(&f[F_REGION], -1);
    ain[A_ACTIONS] = cut_to(&f[F_ACTIONS], -1);
    aout[O_MPTR] = cut_to(&f[F_MPTR], -1);
    aout[O_MSUCC] = cut_to(&f[F_MSUCC_BUF], -1);
    aout[O_MPROB] = cut_to(&f[F_MPROB_BUF], -1);
    aout[O_PTR] = cut_to(&f[F_PTR], -1);
    aout[O_SUCC] = cut_to(&f[F_SUCC_BUF], -1);
    aout[O_PROB] = cut_to(&f[F_PROB_BUF], -1);
    aout[O_CHANGED] = cut_to(&w[W_CSTATES], -1);
    aout[O_RPTR] = cut_to(&f[F_RPTR], -1);
    aout[O_RROWS] = cut_to(&f[F_RROWS_BUF], -1);
    aout[O_REGION] = cut_to(&f[F_REGION], -1);
    aout[O_ACTIONS] = cut_to(&f[F_ACTIONS], -1);
    aout[O_REDO] = cut_to(&w[W_REDO], -1);
    aout[O_ASUCC] = cut_to(&w[W_ASUCC], -1);
    aout[O_AROW] = cut_to(&w[W_AROW], -1);
    Absorb ab = {ain, aout, n, n_a, len_of(&f[F_ROWS]), n_p, n_e, x->sink, 0, 0, 0, 0, 1,
                 (int64_t *)f[F_MEND].view.buf, (int64_t *)f[F_PEND].view.buf,
                 (int64_t *)f[F_REND].view.buf, x->order};
    rc = absorb_run(&ab, scratch, edges, queued, queued);
    if (rc < 0) return -1;
    if (rc == 1) return 21;
    if (rc == 4) return 22;
    x->graph = rc;
    x->m_mdp = ab.m_mdp;
    x->m_prod = ab.m_prod;
    x->m_rev = rc == 3 ? len_of(&f[F_RROWS]) : ab.m_rev;
    x->n_added = ab.n_added;
    /* absorb_deferred's writes: Q and V of the cone (V: the best action, 1 in the new W),
     * the held marks */
    const int64_t *cone = (const int64_t *)w[W_CONE].view.buf;
    const double *q = (const double *)w[W_Q].view.buf;
    double *Q = (double *)f[F_Q].view.buf, *V = (double *)f[F_V].view.buf;
    const unsigned char *region = (const unsigned char *)f[F_REGION].view.buf;
    unsigned char *marked = (unsigned char *)f[F_MARKED].view.buf;
    for (Py_ssize_t i = 0; i < x->size; i++) {
        int64_t p = cone[i];
        if (p < 0 || p >= n) return -1;
        double best = 0.0;
        for (Py_ssize_t a = 0; a < n_a; a++) {
            double v = q[i * n_a + a];
            Q[p * n_a + a] = v;
            if (v > best || v != v) best = v; /* (numpy's max: nan wins) */
        }
        V[p] = region[p] ? 1.0 : best;
        marked[p] = 1;
    }
    if (ab.n_added) {
        unsigned char *grown = (unsigned char *)f[F_GROWN].view.buf;
        const unsigned char *cs = (const unsigned char *)w[W_CSTATES].view.buf;
        for (Py_ssize_t p = 0; p < n; p++) grown[p] |= cs[p];
    }
    return 0;
}

/* skip_absorb's scratch, kept from one call to the next instead of ~1 MB allocated (fresh
 * pages) and freed per call at 300 000 MiniGrid steps: one block, the depth array its first
 * n int64 (kept at -1 on every state between calls when n_clean == n, so the cone's search
 * clears only the states it reached).  Taken and given back with the GIL held; a call that
 * finds it taken (another thread's) allocates its own.  Blocks over KEEP_MAX are not kept. */
#define KEEP_MAX ((size_t)64 << 20)
static struct {
    unsigned char *p;
    size_t cap;
    Py_ssize_t n_clean;
} kept = {NULL, 0, -1};

/* 8-byte aligned pieces of the scratch block: the next piece's offset after one of size b. */
static inline size_t piece(size_t *at, size_t b) {
    size_t here = *at;
    *at += (b + 7) / 8 * 8;
    return here;
}

/* The entry arrays that may be given as None (mdp_succ, mdp_prob, succ, prob, rev_rows):
 * the buffer each is then the first ptr[-1] items of, or -1 for the other inputs. */
static int in_view_of(int i) {
    switch (i) {
    case F_MSUCC: return F_MSUCC_BUF;
    case F_MPROB: return F_MPROB_BUF;
    case F_SUCC: return F_SUCC_BUF;
    case F_PROB: return F_PROB_BUF;
    case F_RROWS: return F_RROWS_BUF;
    default: return -1;
    }
}

/* The inputs given as None: their buffer's entries in use (its row pointer's last item,
 * checked against the buffer's length), not held (their buffer is).  0, or -1 with a
 * ValueError set. */
static int views_in_use(PyObject *ins, Buf *f) {
    static const int ptr_of[][2] = {{F_MSUCC, F_MPTR}, {F_MPROB, F_MPTR}, {F_SUCC, F_PTR},
                                    {F_PROB, F_PTR}, {F_RROWS, F_RPTR}};
    for (int j = 0; j < 5; j++) {
        int i = ptr_of[j][0], b = in_view_of(i);
        const Buf *ptr = &f[ptr_of[j][1]];
        if (PyTuple_GET_ITEM(ins, i) != Py_None) continue;
        Py_ssize_t used = len_of(ptr) >= 1 && ptr->view.itemsize == 8 ? at(ptr, len_of(ptr) - 1)
                                                                      : -1;
        if (used < 0 || used > len_of(&f[b])) {
            PyErr_SetString(PyExc_ValueError,
                            "skip_absorb: a row pointer's last item is not within its buffer");
            return -1;
        }
        f[i] = cut_to(&f[b], used);
    }
    return 0;
}

/* skip_absorb; n_est >= 0 (estimate_absorb): the new rows' entries are the first n_est items
 * of new_owner, new_succ and new_prob (longer buffers: the estimates' work arrays). */
static PyObject *skip_absorb_run(PyObject *args, Py_ssize_t n_est) {
    PyObject *ins, *works, *resume = Py_None;
    long long n_q, n_a, initial, horizon, sink, max_cone;
    int kind, safe, bound_first;
    double threshold, lam, tie, eps;
    if (!PyArg_ParseTuple(args, "O!O!(LLLLiddddiLLp)|O", &PyTuple_Type, &ins, &PyTuple_Type,
                          &works, &n_q, &n_a, &initial, &horizon, &kind, &threshold, &lam, &tie,
                          &eps, &safe, &sink, &max_cone, &bound_first, &resume))
        return NULL;
    Py_ssize_t r_np = 0, r_ne = 0, r_size = 0, r_on = 0;
    if (resume != Py_None && !PyTuple_Check(resume)) {
        PyErr_SetString(PyExc_TypeError, "skip_absorb: resume = (rows, entries, size, overlay)");
        return NULL;
    }
    if (resume != Py_None &&
        !PyArg_ParseTuple(resume, "nnnn;skip_absorb: resume = (rows, entries, size, overlay)",
                          &r_np, &r_ne, &r_size, &r_on))
        return NULL;
    if (PyTuple_GET_SIZE(ins) != N_F_IN || PyTuple_GET_SIZE(works) != N_W) {
        PyErr_SetString(PyExc_ValueError, "skip_absorb: expected 31 inputs and 18 work arrays");
        return NULL;
    }
    static const char in_kinds[] = "iidbiiidiiiddiiidbbiiididibbiii";
    static const char w_kinds[] = "iiddiibdbiidid" "bbii";
    static const char *in_names[] = {
        "mdp_ptr", "mdp_succ", "mdp_prob", "known", "rows", "new_owner", "new_succ", "new_prob",
        "sorted_keys", "sorted_index", "next_q", "V", "Q", "starts", "row_ptr", "succ", "prob",
        "region", "actions", "rev_ptr", "rev_rows", "mdp_succ_buf", "mdp_prob_buf", "succ_buf",
        "prob_buf", "rev_rows_buf", "marked", "grown", "mdp_end", "end", "rev_end"};
    static const char *w_names[] = {
        "prow", "which", "cost", "half_d", "e_row", "e_succ", "grows", "e_prob", "changed",
        "new_ptr", "new_col", "new_prob", "cone", "q", "changed_states", "redo", "added_succ",
        "added_row"};
    /* written in place: V, Q, the pointers, W, actions, the buffers, the marks */
    static const int in_written[N_F_IN] = {1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0, 1, 0,
                                           0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1};
    Buf f[N_F_IN], w[N_W];
    Arg table[N_F_IN + N_W];
    memset(f, 0, sizeof(f));
    memset(w, 0, sizeof(w));
    int n_args = 0;
    for (int i = 0; i < N_F_IN; i++) {
        PyObject *o = PyTuple_GET_ITEM(ins, i);
        if (i == F_STARTS && o == Py_None) continue; /* (f[F_STARTS].held stays 0: no table) */
        if (o == Py_None && in_view_of(i) >= 0) continue; /* (its buffer's entries in use) */
        table[n_args++] = (Arg){o, &f[i], in_kinds[i], in_written[i], in_names[i]};
    }
    for (int i = 0; i < N_W; i++)
        table[n_args++] = (Arg){PyTuple_GET_ITEM(works, i), &w[i], w_kinds[i], 1, w_names[i]};
    PyObject *result = NULL;
    Entry *ubuf = NULL;
    int64_t *counts = NULL, *words = NULL, *scratch = NULL;
    RowAt *order = NULL;
    unsigned char *bytes = NULL, *queued = NULL, *block = NULL;
    double *reals = NULL;
    Edge *edges = NULL;
    size_t cap_block = 0;
    Py_ssize_t n = 0;
    int depth_clean = 0, clean_after = 0;
    if (get_all(table, (size_t)n_args)) goto done;
    if (views_in_use(ins, f)) goto done;
    if (n_est >= 0) {
        for (int i = F_OWNER; i <= F_NPROB; i++) {
            if (len_of(&f[i]) < n_est) {
                PyErr_SetString(PyExc_ValueError, "skip_absorb: fewer estimates than entries");
                goto done;
            }
            f[i].view.len = n_est * f[i].view.itemsize; /* (still held: released whole) */
        }
    }
    n = len_of(&f[F_REGION]);
    Py_ssize_t k = len_of(&f[F_ROWS]), n_new = len_of(&f[F_OWNER]);
    Py_ssize_t n_rows = n * (n_a > 0 ? (Py_ssize_t)n_a : 1);
    Py_ssize_t cap_p = len_of(&w[W_PROW]), cap_e = len_of(&w[W_EROW]);
    Py_ssize_t cap_q = n_a > 0 ? len_of(&w[W_Q]) / (Py_ssize_t)n_a : 0;
    int ok = n_q >= 1 && n_a >= 1 && horizon >= 1 && horizon <= SKIP_MAX_HORIZON && kind >= 0 &&
             kind <= 2 && len_of(&f[F_V]) == n && len_of(&f[F_Q]) == n_rows &&
             len_of(&f[F_PTR]) == n_rows + 1 && len_of(&f[F_NEXTQ]) == n_rows &&
             len_of(&f[F_ACTIONS]) == n_rows && len_of(&f[F_PROB]) == len_of(&f[F_SUCC]) &&
             len_of(&f[F_MPTR]) >= 1 && len_of(&f[F_MPROB]) == len_of(&f[F_MSUCC]) &&
             len_of(&f[F_KNOWN]) == len_of(&f[F_MPTR]) - 1 &&
             len_of(&f[F_NSUCC]) == n_new && len_of(&f[F_NPROB]) == n_new &&
             len_of(&f[F_INDEX]) == len_of(&f[F_KEYS]) && f[F_KEYS].view.itemsize == 8 &&
             (!f[F_STARTS].held || f[F_STARTS].view.itemsize == 8) &&
             len_of(&f[F_RPTR]) == n + 1 && len_of(&f[F_MARKED]) == n &&
             f[F_MPTR].view.itemsize == 8 && f[F_PTR].view.itemsize == 8 &&
             f[F_RPTR].view.itemsize == 8 &&
             len_of(&f[F_GROWN]) == n &&
             /* the row ends (a layout with gaps: rows anywhere in the entries in use) */
             len_of(&f[F_MEND]) == len_of(&f[F_MPTR]) - 1 && f[F_MEND].view.itemsize == 8 &&
             len_of(&f[F_PEND]) == n_rows && f[F_PEND].view.itemsize == 8 &&
             len_of(&f[F_REND]) == n && f[F_REND].view.itemsize == 8 &&
             at(&f[F_MPTR], len_of(&f[F_MPTR]) - 1) == len_of(&f[F_MSUCC]) &&
             at(&f[F_PTR], n_rows) == len_of(&f[F_SUCC]) &&
             at(&f[F_RPTR], n) == len_of(&f[F_RROWS]) &&
             /* the buffers: the state's entry arrays are their beginnings */
             f[F_MSUCC_BUF].view.buf == f[F_MSUCC].view.buf &&
             len_of(&f[F_MSUCC_BUF]) >= len_of(&f[F_MSUCC]) &&
             f[F_MSUCC_BUF].view.itemsize == f[F_MSUCC].view.itemsize &&
             f[F_MPROB_BUF].view.buf == f[F_MPROB].view.buf &&
             len_of(&f[F_MPROB_BUF]) == len_of(&f[F_MSUCC_BUF]) &&
             f[F_SUCC_BUF].view.buf == f[F_SUCC].view.buf &&
             len_of(&f[F_SUCC_BUF]) >= len_of(&f[F_SUCC]) &&
             f[F_SUCC_BUF].view.itemsize == f[F_SUCC].view.itemsize &&
             f[F_PROB_BUF].view.buf == f[F_PROB].view.buf &&
             len_of(&f[F_PROB_BUF]) == len_of(&f[F_SUCC_BUF]) &&
             f[F_RROWS_BUF].view.buf == f[F_RROWS].view.buf &&
             len_of(&f[F_RROWS_BUF]) >= len_of(&f[F_RROWS]) &&
             f[F_RROWS_BUF].view.itemsize == f[F_RROWS].view.itemsize &&
             /* work */
             len_of(&w[W_WHICH]) >= cap_p && len_of(&w[W_COST]) >= cap_p &&
             len_of(&w[W_HALFD]) >= cap_p && len_of(&w[W_ESUCC]) >= cap_e &&
             len_of(&w[W_GROWS]) >= cap_e && len_of(&w[W_EPROB]) >= cap_e &&
             len_of(&w[W_OVCOL]) >= cap_e && len_of(&w[W_OVPROB]) >= cap_e &&
             len_of(&w[W_CHANGED]) == n_rows && len_of(&w[W_OVPTR]) == n_rows + 1 &&
             len_of(&w[W_CONE]) == n && len_of(&w[W_CSTATES]) == n &&
             len_of(&w[W_REDO]) == n && len_of(&w[W_ASUCC]) >= cap_e &&
             len_of(&w[W_AROW]) >= cap_e;
    for (int i = 0; i < N_W; i++)
        if (w_kinds[i] == 'i' && w[i].view.itemsize != 8) ok = 0;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError,
                        "skip_absorb: array lengths or dtypes do not match, or horizon outside 1..65536");
        goto done;
    }
    Py_ssize_t longest;
    const int64_t *mend = (const int64_t *)f[F_MEND].view.buf;
    if (changed_longest(&f[F_ROWS], &f[F_MPTR], mend, &f[F_MSUCC], &longest)) goto done;
    /* the sizes changed_rows needs (as skipbound._compiled_rows sizes them) */
    Py_ssize_t need_e = n_new;
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t r = at(&f[F_ROWS], i);
        need_e += (Py_ssize_t)(mend[r] - at(&f[F_MPTR], r));
    }
    if (k > PY_SSIZE_T_MAX / n_q || need_e > PY_SSIZE_T_MAX / n_q) {
        PyErr_SetString(PyExc_ValueError, "skip_absorb: too many rows");
        goto done;
    }
    Py_ssize_t need_p = k * (Py_ssize_t)n_q;
    need_e *= (Py_ssize_t)n_q;
    if (need_p > cap_p || need_e > cap_e) {
        result = Py_BuildValue("(innnnidnnnnn)", 30, need_p, need_e, (Py_ssize_t)0,
                               (Py_ssize_t)0, 0, 0.0, (Py_ssize_t)0, (Py_ssize_t)0,
                               (Py_ssize_t)0, (Py_ssize_t)0, (Py_ssize_t)0);
        goto done;
    }
    Py_ssize_t c1 = cap_q > 0 ? cap_q : 1, n1 = n > 0 ? n : 1;
    size_t n_words = (size_t)(k + 1) + (size_t)(k + 8) / 8 + (size_t)cap_p +
                     (size_t)(cap_p + 8) / 8 + 2 * (size_t)cap_e + 2 * (size_t)n + 1;
    size_t o_words, o_ubuf, o_counts, o_order, o_bytes, o_reals, o_scratch, o_edges, o_queued;
    size_t o_finite, need = 0;
    o_words = piece(&need, sizeof(int64_t) * (size_t)(2 * n1)); /* (first: the kept depth) */
    o_ubuf = piece(&need, sizeof(Entry) * (size_t)(longest + n_new + 1));
    o_counts = piece(&need, sizeof(int64_t) * (size_t)(cap_p > 0 ? cap_p : 1));
    o_order = piece(&need, sizeof(RowAt) * (size_t)(cap_p > 0 ? cap_p : 1));
    o_bytes = piece(&need, (size_t)(n + cap_p + c1 * n_a + c1 + 1));
    o_reals = piece(&need, sizeof(double) * (size_t)(4 * c1 * n_a + c1));
    o_scratch = piece(&need, n_words * sizeof(int64_t));
    o_edges = piece(&need, sizeof(Edge) * (size_t)(cap_e > 0 ? cap_e : 1));
    o_queued = piece(&need, (size_t)(n_rows > 0 ? n_rows : 1));
    o_finite = piece(&need, finite_bytes(n));
    if (kept.p && kept.cap >= need) { /* (the GIL is held: the block is this call's now) */
        block = kept.p;
        cap_block = kept.cap;
        depth_clean = kept.n_clean == n;
        kept.p = NULL;
    } else {
        free(kept.p);
        kept.p = NULL;
        cap_block = need + need / 4; /* (room for the next few calls' growth) */
        block = (unsigned char *)malloc(cap_block);
        if (!block) {
            PyErr_NoMemory();
            goto done;
        }
    }
    words = (int64_t *)(block + o_words);
    ubuf = (Entry *)(block + o_ubuf);
    counts = (int64_t *)(block + o_counts);
    order = (RowAt *)(block + o_order);
    bytes = block + o_bytes;
    reals = (double *)(block + o_reals);
    scratch = (int64_t *)(block + o_scratch);
    edges = (Edge *)(block + o_edges);
    queued = block + o_queued;
    clean_after = depth_clean;
    Changed c = {&f[F_MPTR], &f[F_MSUCC], &f[F_ROWS], &f[F_OWNER], &f[F_NSUCC], &f[F_KEYS],
                 &f[F_INDEX], &f[F_NEXTQ], &f[F_STARTS], (const double *)f[F_MPROB].view.buf,
                 (const double *)f[F_NPROB].view.buf, (const double *)f[F_V].view.buf,
                 (const unsigned char *)f[F_KNOWN].view.buf, k, n_new, n, n_rows, cap_p, cap_e,
                 (int64_t)n_q, (int64_t)n_a, (int64_t)initial,
                 (int64_t *)w[W_PROW].view.buf, (int64_t *)w[W_WHICH].view.buf,
                 (int64_t *)w[W_EROW].view.buf, (int64_t *)w[W_ESUCC].view.buf,
                 (int64_t *)w[W_OVPTR].view.buf, (int64_t *)w[W_OVCOL].view.buf,
                 (double *)w[W_COST].view.buf, (double *)w[W_HALFD].view.buf,
                 (double *)w[W_EPROB].view.buf, (double *)w[W_OVPROB].view.buf,
                 (unsigned char *)w[W_GROWS].view.buf, (unsigned char *)w[W_CHANGED].view.buf,
                 mend};
    Fused x = {f, w, n_q, n_a, initial, horizon, sink, max_cone, kind, safe, bound_first,
               threshold, lam, tie, eps, n, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, 0,
               depth_clean, depth_clean, block + o_finite, NULL};
    int code = 0, bad = 0, rc = 0;
    if (resume != Py_None) { /* the rows, entries, cone size and overlay of the call before */
        if (r_np < 0 || r_np > cap_p || r_ne < 0 || r_ne > cap_e || r_size < 0 || r_size > n ||
            r_size > cap_q || r_on < 0 || r_on > cap_e) {
            PyErr_SetString(PyExc_ValueError, "skip_absorb: resume sizes out of range");
            goto done;
        }
        x.resume = 1;
        x.n_p = r_np;
        x.n_e = r_ne;
        x.size = r_size;
    }
    Py_BEGIN_ALLOW_THREADS
    if (!x.resume) {
        memset(c.changed, 0, (size_t)n_rows);
        code = changed_core(&c, ubuf, counts, order, &x.n_p, &x.n_e, &bad);
        x.order = order; /* (sorted by row: absorb_run reads them, no pass over all rows) */
    }
    if (!code && !bad)
        rc = fused_after(&x, x.resume ? r_on : (Py_ssize_t)c.new_ptr[n_rows], words, bytes,
                         reals, cap_q, c1, scratch, edges, queued);
    Py_END_ALLOW_THREADS
    clean_after = x.clean_after;
    if (bad || rc == -1) {
        PyErr_SetString(PyExc_ValueError,
                        "skip_absorb: an index is out of range (or new_owner not ascending, "
                        "rows not ascending)");
        goto done;
    }
    if (rc == -2) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_BuildValue("(innnnidnnnnn)", code ? code : rc, x.n_p, x.n_e, x.size,
                           (Py_ssize_t)x.code, x.by_bound, x.bound, (Py_ssize_t)x.graph,
                           x.m_mdp, x.m_prod, x.m_rev, x.n_added);
done:
    if (block && !kept.p && cap_block <= KEEP_MAX) { /* kept for the next call */
        kept.p = block;
        kept.cap = cap_block;
        kept.n_clean = clean_after ? n : -1;
    } else {
        free(block);
    }
    release_all(table, (size_t)n_args);
    return result;
}

static PyObject *skip_absorb(PyObject *self, PyObject *args) {
    (void)self;
    return skip_absorb_run(args, -1);
}

/* ------------------------------------------------------------------ row_sums, list_put */
static const char row_sums_doc[] =
    "row_sums(r, w, gr, gc, rows, out) -> None\n\n"
    "Per item of rows (int, each >= 0) the sum of w over the entries of r with that row\n"
    "plus the sum of gc over the entries of gr with it, truncated to int64, into out (int64,\n"
    "room for len(rows)).  r and gr are int64 ascending (the kept observations' canonical\n"
    "rows and the grouped recorded pairs' rows: OnlineModel), w and gc float64 of their\n"
    "lengths.  Each row's entries are found by galloping from the last row's end, so rows in\n"
    "ascending order (a re-base's) read their own entries and a few around them, not every\n"
    "entry; a row not above the last one searches from the start.  The sums are those of\n"
    "online_base.row_totals' numpy path bit for bit (each summed in entry order from 0, the\n"
    "groups' added last).  A negative row, a sum that is not finite or out of int64's range,\n"
    "mismatched lengths or too small an out is a ValueError.";

/* The sum of v over the entries of a (ascending, n items) equal to key (from 0, in order),
 * searched from *from (galloping: rows asked in ascending order read a few nearby entries
 * each); *from becomes the end of key's entries. */
static double segment_sum(const int64_t *a, const double *v, Py_ssize_t n, int64_t key,
                          Py_ssize_t *from) {
    Py_ssize_t i = gallop(a, n, *from, key);
    double s = 0.0;
    for (; i < n && a[i] == key; i++) s += v[i];
    *from = i;
    return s;
}

static PyObject *row_sums(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    Buf r = {0}, w = {0}, gr = {0}, gc = {0}, rows = {0}, out = {0};
    Arg arrays[] = {
        {o[0], &r, 'i', 0, "r"},       {o[1], &w, 'd', 0, "w"},
        {o[2], &gr, 'i', 0, "gr"},     {o[3], &gc, 'd', 0, "gc"},
        {o[4], &rows, 'i', 0, "rows"}, {o[5], &out, 'i', 1, "out"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&r), g = len_of(&gr), k = len_of(&rows);
    if (r.view.itemsize != 8 || gr.view.itemsize != 8 || out.view.itemsize != 8 ||
        len_of(&w) != n || len_of(&gc) != g || len_of(&out) < k) {
        PyErr_SetString(PyExc_ValueError,
                        "row_sums: expected int64 r, gr and out, w and gc of r's and gr's "
                        "lengths, room in out for every row");
        goto done;
    }
    const int64_t *ra = (const int64_t *)r.view.buf, *ga = (const int64_t *)gr.view.buf;
    const double *wa = (const double *)w.view.buf, *ca = (const double *)gc.view.buf;
    int64_t *oa = (int64_t *)out.view.buf;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t row = at(&rows, i);
        if (row < 0) {
            bad = 1;
            break;
        }
    }
    Py_ssize_t pr = 0, pg = 0; /* where the last row's entries ended */
    for (Py_ssize_t i = 0; i < k && !bad; i++) {
        int64_t row = at(&rows, i);
        if (i && row <= at(&rows, i - 1)) pr = pg = 0; /* (not ascending: from the start) */
        double s = segment_sum(ra, wa, n, row, &pr);
        double total = s + segment_sum(ga, ca, g, row, &pg);
        /* (NaN fails both comparisons; 2^63 itself does not fit) */
        if (!(total > -9223372036854775808.0 && total < 9223372036854775808.0)) {
            bad = 2;
            break;
        }
        oa[i] = (int64_t)total;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError, bad == 1 ? "row_sums: a row is negative"
                                                   : "row_sums: a row's sum is not an int64");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char list_put_doc[] =
    "list_put(base, rows, values) -> None\n\n"
    "base[rows[i]] = int(values[i]) for every i (base a list; rows int, any order; values\n"
    "int64 of rows' length): the online value check's base re-set (online_base.rebase) by\n"
    "one call instead of a Python loop over thousands of rows.  Holds the GIL (it writes\n"
    "Python objects).  A row outside [0, len(base)) or mismatched lengths is a ValueError\n"
    "and a base that is not a list a TypeError (nothing written).";

static PyObject *list_put(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *base, *o[2];
    if (!PyArg_ParseTuple(args, "OOO", &base, &o[0], &o[1])) return NULL;
    if (!PyList_Check(base)) {
        PyErr_SetString(PyExc_TypeError, "list_put: base must be a list");
        return NULL;
    }
    Buf rows = {0}, values = {0};
    Arg arrays[] = {{o[0], &rows, 'i', 0, "rows"}, {o[1], &values, 'i', 0, "values"}};
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t k = len_of(&rows), size = PyList_GET_SIZE(base);
    if (values.view.itemsize != 8 || len_of(&values) != k) {
        PyErr_SetString(PyExc_ValueError, "list_put: expected int64 values, one per row");
        goto done;
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t row = at(&rows, i);
        if (row < 0 || row >= size) {
            PyErr_SetString(PyExc_ValueError, "list_put: a row is outside the list");
            goto done;
        }
    }
    const int64_t *va = (const int64_t *)values.view.buf;
    for (Py_ssize_t i = 0; i < k; i++) {
        PyObject *v = PyLong_FromLongLong(va[i]);
        if (v == NULL) goto done;
        /* (PyList_SetItem checks the index again: dropping an old item may run code) */
        if (PyList_SetItem(base, (Py_ssize_t)at(&rows, i), v) < 0) goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ take_marks, put_marks */

static const char take_marks_doc[] =
    "take_marks(marks) -> bytearray\n\n"
    "The marked rows of a row-mark array (shield/rowmarks.RowMarks: marks a writable bytes-like\n"
    "object, one byte per row, non-zero = marked), ascending, as the int64 items of a new\n"
    "bytearray, and every mark cleared: RowMarks.take by one pass over the bytes, eight at a\n"
    "time (the skip test takes the rows recorded since the last one, ~250 of ~23 000, at every\n"
    "test).  What nonzero() and clearing those bytes give.  A marks object that is not a\n"
    "writable one-byte buffer is a TypeError.";

/* Bit 8b of the result set where byte b of the word is non-zero (the others clear). */
static inline uint64_t marked_bytes(uint64_t word) {
    word |= word >> 4;
    word |= word >> 2;
    word |= word >> 1;
    return word & 0x0101010101010101ULL;
}

/* take_marks' rows, kept between calls (the GIL is held throughout: one caller at a time). */
static int64_t *marks_scratch = NULL;
static Py_ssize_t marks_room = 0;

/* Row i appended to the scratch (grown by doubling); -1 when out of memory. */
static inline int push_mark(Py_ssize_t *k, Py_ssize_t i) {
    if (*k >= marks_room) {
        Py_ssize_t room = marks_room ? 2 * marks_room : 1024;
        int64_t *grown = realloc(marks_scratch, (size_t)room * sizeof(int64_t));
        if (!grown) return -1;
        marks_scratch = grown;
        marks_room = room;
    }
    marks_scratch[(*k)++] = i;
    return 0;
}

/* The marked bytes of the word at p + i (eight bytes) appended as rows and cleared. */
static inline int take_word(unsigned char *p, Py_ssize_t i, Py_ssize_t *k) {
    uint64_t word;
    memcpy(&word, p + i, 8);
    if (!word) return 0;
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    /* (byte b of the word is its bits 8b..8b+7: the lowest set bit first, ascending) */
    for (uint64_t bits = marked_bytes(word); bits; bits &= bits - 1)
        if (push_mark(k, i + (__builtin_ctzll(bits) >> 3))) return -1;
#else
    for (int b = 0; b < 8; b++)
        if (p[i + b] && push_mark(k, i + b)) return -1;
#endif
    memset(p + i, 0, 8);
    return 0;
}

static PyObject *take_marks(PyObject *self, PyObject *arg) {
    (void)self;
    Buf m = {0};
    if (get(arg, &m, 'b', 1, "marks")) return NULL;
    unsigned char *p = m.view.buf;
    Py_ssize_t n = m.view.len, k = 0, i = 0;
    int bad = 0;
    for (; i + 32 <= n && !bad; i += 32) { /* (32 bytes at a time where none is marked) */
        uint64_t w[4];
        memcpy(w, p + i, 32);
        if (!(w[0] | w[1] | w[2] | w[3])) continue;
        for (int b = 0; b < 32 && !bad; b += 8) bad = take_word(p, i + b, &k);
    }
    for (; i + 8 <= n && !bad; i += 8) bad = take_word(p, i, &k);
    for (; i < n && !bad; i++)
        if (p[i]) {
            bad = push_mark(&k, i);
            p[i] = 0;
        }
    PyObject *out = bad ? NULL : PyByteArray_FromStringAndSize((const char *)marks_scratch, k * 8);
    if (!out) /* (out of memory: the rows taken so far marked again, nothing lost) */
        for (Py_ssize_t e = 0; e < k; e++) p[marks_scratch[e]] = 1;
    release(&m);
    if (bad) PyErr_NoMemory();
    return out;
}

static const char put_marks_doc[] =
    "put_marks(marks, rows) -> None\n\n"
    "marks[r] = 1 for every r of rows (int32 or int64, any order, repeats allowed; marks a\n"
    "writable one-byte buffer): RowMarks.add by one call.  Every row is checked before any is\n"
    "marked: a negative row is a ValueError, one at or past len(marks) an IndexError (the\n"
    "caller grows the marks and calls again), a bad buffer a TypeError.";

static PyObject *put_marks(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[2];
    if (!PyArg_ParseTuple(args, "OO", &o[0], &o[1])) return NULL;
    Buf m = {0}, rows = {0};
    Arg arrays[] = {{o[0], &m, 'b', 1, "marks"}, {o[1], &rows, 'i', 0, "rows"}};
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t k = len_of(&rows), n = m.view.len;
    int64_t low = 0, high = -1;
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t r = at(&rows, i);
        if (r < low) low = r;
        if (r > high) high = r;
    }
    if (low < 0) {
        PyErr_SetString(PyExc_ValueError, "put_marks: a negative row");
        goto done;
    }
    if (high >= n) {
        PyErr_SetString(PyExc_IndexError, "put_marks: a row past the marks");
        goto done;
    }
    unsigned char *p = m.view.buf;
    for (Py_ssize_t i = 0; i < k; i++) p[at(&rows, i)] = 1;
    result = Py_None;
    Py_INCREF(result);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ estimate_pairs */

static const char estimate_pairs_doc[] =
    "estimate_pairs(pr, pj, pv, r, j, w, dr, dj, dc, pairs, start, want, out_r, out_j, out_c,\n"
    "               est_o, est_s, est_p) -> (groups, entries)\n\n"
    "group_pairs followed by pair_estimates in one call, into the caller's arrays (the skip\n"
    "test's row estimates, OnlineModel.row_estimates: shield/online_arrays.EstimateWork).  The\n"
    "new pairs pairs[start:] (a list of non-negative ints, flat (row, successor)) are merged\n"
    "into the groups (dr, dj int64, dc float64; canonical), written to out_r / out_j / out_c\n"
    "(room for both, apart from every input); then Eq. 7's estimates of the rows want (int64,\n"
    "strictly ascending) from the prior (pr int64, pj, pv float64), the kept observations (r\n"
    "int64, j, w float64) and the merged groups, written to est_o / est_s (int64) / est_p\n"
    "(float64).  Returns the merged groups' length and the estimates' entries, or minus the\n"
    "entries needed when est_* have too little room (the groups are merged all the same).\n"
    "The arrays group_pairs and pair_estimates give, bit for bit.  Bad input (lengths, kinds,\n"
    "overlapping outputs, groups or rows out of order, a bad pair item) is a ValueError or\n"
    "TypeError.";

/* Whether the memory of two buffers overlaps. */
static inline int buffers_overlap(const Buf *x, const Buf *y) {
    const char *a = x->view.buf, *b = y->view.buf;
    return x->view.len > 0 && y->view.len > 0 && a < b + y->view.len && b < a + x->view.len;
}

static PyObject *estimate_pairs(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[17], *list;
    Py_ssize_t start;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO!nOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &PyList_Type, &list, &start, &o[9],
                          &o[10], &o[11], &o[12], &o[13], &o[14], &o[15]))
        return NULL;
    Buf pr = {0}, pj = {0}, pv = {0}, r = {0}, j = {0}, w = {0}, dr = {0}, dj = {0}, dc = {0};
    Buf want = {0}, gr = {0}, gj = {0}, gc = {0}, eo = {0}, es = {0}, ep = {0};
    Arg arrays[] = {
        {o[0], &pr, 'i', 0, "pr"},      {o[1], &pj, 'i', 0, "pj"},
        {o[2], &pv, 'd', 0, "pv"},      {o[3], &r, 'i', 0, "r"},
        {o[4], &j, 'i', 0, "j"},        {o[5], &w, 'd', 0, "w"},
        {o[6], &dr, 'i', 0, "dr"},      {o[7], &dj, 'i', 0, "dj"},
        {o[8], &dc, 'd', 0, "dc"},      {o[9], &want, 'i', 0, "want"},
        {o[10], &gr, 'i', 1, "out_r"},  {o[11], &gj, 'i', 1, "out_j"},
        {o[12], &gc, 'd', 1, "out_c"},  {o[13], &eo, 'i', 1, "est_o"},
        {o[14], &es, 'i', 1, "est_s"},  {o[15], &ep, 'd', 1, "est_p"},
    };
    enum { N_IN = 10, N_ALL = 16 };
    PyObject *result = NULL;
    Pair *t = NULL;
    uint64_t *keys = NULL;
    Py_ssize_t *seg = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n_p = len_of(&pr), n_o = len_of(&r), nd = len_of(&dr), nw = len_of(&want);
    Py_ssize_t size = PyList_GET_SIZE(list);
    Py_ssize_t nt = start >= 0 && start <= size ? (size - start) / 2 : 0;
    int bad_input = len_of(&pj) != n_p || len_of(&pv) != n_p || len_of(&j) != n_o ||
                    len_of(&w) != n_o || len_of(&dj) != nd || len_of(&dc) != nd ||
                    start < 0 || start > size || (size - start) % 2;
    for (int x = 0; x < N_ALL; x++)
        if (arrays[x].kind == 'i' && arrays[x].buf != &pj && arrays[x].buf != &j &&
            arrays[x].buf->view.itemsize != 8)
            bad_input = 1;
    if (!bad_input && (len_of(&gr) < nd + nt || len_of(&gj) < nd + nt || len_of(&gc) < nd + nt ||
                       len_of(&es) != len_of(&eo) || len_of(&ep) != len_of(&eo)))
        bad_input = 1;
    for (int x = N_IN; x < N_ALL && !bad_input; x++)
        for (int y = 0; y < N_ALL; y++)
            if (y != x && buffers_overlap(arrays[x].buf, arrays[y].buf)) bad_input = 1;
    if (bad_input) {
        PyErr_SetString(PyExc_ValueError,
                        "estimate_pairs: expected matching lengths per array triple, int64 rows, "
                        "dj, want and est_o / est_s, 0 <= start <= len(pairs) with an even number "
                        "of new items, group outputs with room for both and estimate outputs of "
                        "one length, every output apart from the other arrays");
        goto done;
    }
    t = malloc(((size_t)nt + 1) * sizeof(Pair));
    keys = malloc(((size_t)nt * 2 + 1) * sizeof(uint64_t));
    seg = malloc(((size_t)nw * 6 + 1) * sizeof(Py_ssize_t));
    if (!t || !keys || !seg) {
        PyErr_NoMemory();
        goto done;
    }
    int narrow = read_pairs(list, start, nt, t, "estimate_pairs");
    if (narrow < 0) goto done;
    int64_t *out_r = (int64_t *)gr.view.buf, *out_j = (int64_t *)gj.view.buf;
    double *out_c = (double *)gc.view.buf;
    Py_ssize_t cap = len_of(&eo), m = -1, room = 0, k = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    sort_pairs(t, keys, nt, narrow);
    m = merge_groups(dr.view.buf, dj.view.buf, dc.view.buf, nd, t, nt, out_r, out_j, out_c);
    if (m < 0) {
        bad = 1;
    } else {
        EstIn x = {
            (const int64_t *)pr.view.buf, (const int64_t *)r.view.buf, out_r, out_j,
            (const double *)pv.view.buf, (const double *)w.view.buf, out_c, &pj, &j,
            n_p, n_o, m,
        };
        if (est_segments(&x, want.view.buf, nw, seg, &room)) bad = 2;
        else if (room <= cap && est_write(&x, nw, seg, room, eo.view.buf, es.view.buf,
                                          ep.view.buf, &k))
            bad = 3;
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        bad == 1 ? "estimate_pairs: groups not canonical (sorted by (row, "
                                   "successor), counts > 0, non-negative)"
                        : bad == 2 ? "estimate_pairs: want not strictly ascending and "
                                     "non-negative, or an array not sorted by row"
                                   : "estimate_pairs: a row's successors not strictly ascending "
                                     "or negative");
        goto done;
    }
    result = Py_BuildValue("nn", m, room <= cap ? k : -room);
done:
    free(t);
    free(keys);
    free(seg);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ prior_rows */

static const char prior_rows_doc[] =
    "prior_rows(rows, lo, hi, n_actions, stay, n) -> (r, j, w) as bytearrays\n\n"
    "The prior's pseudo-counts of the MDP rows lo..hi-1 (online_arrays.prior_arrays) read\n"
    "from rows, a dict row -> {successor: weight} (ints to floats, successors below n), as\n"
    "canonical COO arrays: int64 rows, int32 successors, float64 weights, sorted by (row,\n"
    "successor), weights of 0 left out; a row without a dict or with an empty one gets the\n"
    "unknown-row rule's entry (row, row // n_actions, stay) unless stay is None.  The arrays\n"
    "prior_arrays' numpy path gives, bit for bit, read in one pass over the dicts (the GIL\n"
    "is held: they are Python objects).  A successor that is not an int in [0, n), a weight\n"
    "that is not a number or a row's value that is not a dict is a ValueError / TypeError.";

typedef struct {
    int64_t succ;
    double w;
} PriorEntry;

static PyObject *prior_rows(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *rows, *stay_obj;
    Py_ssize_t lo, hi, n_a, n;
    if (!PyArg_ParseTuple(args, "O!nnnOn", &PyDict_Type, &rows, &lo, &hi, &n_a, &stay_obj, &n))
        return NULL;
    double stay = 0.0;
    int has_stay = stay_obj != Py_None;
    if (has_stay) {
        stay = PyFloat_AsDouble(stay_obj);
        if (stay == -1.0 && PyErr_Occurred()) return NULL;
    }
    if (lo < 0 || hi < lo || n_a < 1 || n < 1 || hi > ((Py_ssize_t)1 << 50) ||
        (n - 1) > INT32_MAX) {
        PyErr_SetString(PyExc_ValueError,
                        "prior_rows: expected 0 <= lo <= hi, n_actions >= 1 and 1 <= n <= 2^31");
        return NULL;
    }
    Py_ssize_t cap = (hi - lo) + 16, m = 0, row_cap = 16;
    int64_t *out_r = malloc((size_t)cap * 8), *out_j = malloc((size_t)cap * 8);
    double *out_w = malloc((size_t)cap * 8);
    PriorEntry *row = malloc((size_t)row_cap * sizeof(PriorEntry));
    PyObject *result = NULL;
    if (!out_r || !out_j || !out_w || !row) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t r = lo; r < hi; r++) {
        PyObject *key = PyLong_FromSsize_t(r);
        if (!key) goto done;
        PyObject *d = PyDict_GetItemWithError(rows, key); /* borrowed */
        Py_DECREF(key);
        if (!d && PyErr_Occurred()) goto done;
        Py_ssize_t size = 0;
        if (d) {
            if (!PyDict_Check(d)) {
                PyErr_SetString(PyExc_TypeError, "prior_rows: a row's value is not a dict");
                goto done;
            }
            size = PyDict_GET_SIZE(d);
        }
        if (size > row_cap) {
            row_cap = 2 * size;
            PriorEntry *more = realloc(row, (size_t)row_cap * sizeof(PriorEntry));
            if (!more) {
                PyErr_NoMemory();
                goto done;
            }
            row = more;
        }
        Py_ssize_t k = 0, pos = 0;
        PyObject *sk, *sv;
        while (size && PyDict_Next(d, &pos, &sk, &sv)) {
            if (k >= size) break; /* (the dict grew: not possible with the GIL held) */
            long long j = PyLong_Check(sk) ? PyLong_AsLongLong(sk) : -1;
            if (j == -1 && PyErr_Occurred()) PyErr_Clear();
            if (j < 0 || j >= n) {
                PyErr_SetString(PyExc_ValueError,
                                "prior_rows: a successor is not an int in [0, n)");
                goto done;
            }
            double w = PyFloat_AsDouble(sv);
            if (w == -1.0 && PyErr_Occurred()) goto done;
            /* insertion by successor (a row holds a few distinct keys) */
            Py_ssize_t at_k = k;
            while (at_k > 0 && row[at_k - 1].succ > j) {
                row[at_k] = row[at_k - 1];
                at_k--;
            }
            row[at_k].succ = j;
            row[at_k].w = w;
            k++;
        }
        Py_ssize_t need = m + (k ? k : 1);
        if (need > cap) {
            cap = 2 * need;
            int64_t *a = realloc(out_r, (size_t)cap * 8);
            if (a) out_r = a;
            int64_t *b = a ? realloc(out_j, (size_t)cap * 8) : NULL;
            if (b) out_j = b;
            double *c = b ? realloc(out_w, (size_t)cap * 8) : NULL;
            if (c) out_w = c;
            if (!c) {
                PyErr_NoMemory();
                goto done;
            }
        }
        if (!k) {
            if (has_stay && stay != 0.0) {
                out_r[m] = r;
                out_j[m] = r / n_a;
                out_w[m++] = stay;
            }
            continue;
        }
        for (Py_ssize_t e = 0; e < k; e++) {
            if (row[e].w == 0.0) continue;
            out_r[m] = r;
            out_j[m] = row[e].succ;
            out_w[m++] = row[e].w;
        }
    }
    for (Py_ssize_t e = 0; e < m; e++) {
        if (out_j[e] > INT32_MAX) { /* (n <= 2^31: not reached) */
            PyErr_SetString(PyExc_ValueError, "prior_rows: a successor past int32");
            goto done;
        }
    }
    {
        PyObject *x = PyByteArray_FromStringAndSize((const char *)out_r, m * 8);
        PyObject *y = x ? PyByteArray_FromStringAndSize(NULL, m * 4) : NULL;
        PyObject *z = y ? PyByteArray_FromStringAndSize((const char *)out_w, m * 8) : NULL;
        if (z) {
            int32_t *j32 = (int32_t *)PyByteArray_AS_STRING(y);
            for (Py_ssize_t e = 0; e < m; e++) j32[e] = (int32_t)out_j[e];
        }
        result = z ? PyTuple_Pack(3, x, y, z) : NULL;
        Py_XDECREF(x);
        Py_XDECREF(y);
        Py_XDECREF(z);
    }
done:
    free(out_r);
    free(out_j);
    free(out_w);
    free(row);
    return result;
}

/* ------------------------------------------------------------------ rows with gaps */

/* rewrite_inplace on a layout with gaps (skip_absorb): row r of the CSR is [ptr[r], end[r]),
 * ptr[n_rows] == nnz the entries in use (room for cap).  The rows prow[0:k] (ascending) are
 * replaced by nptr/ncol/nv's entries (per_row as rewrite_inplace's): a row as long as before
 * is rewritten where it lies, a longer one is written past the entries in use (its old
 * place left unused), so nothing else moves.  -3 (nothing written) when a row would shrink
 * or the entries not fit, -1 on an index out of range, else 0 with the entries in use in
 * *m_out.  differs as rewrite_core's (compared before anything is written). */
static int relocate_rows(int64_t *ptr, int64_t *end, const Buf *succ, double *pv,
                         Py_ssize_t n_rows, Py_ssize_t nnz, Py_ssize_t cap, const Ints *prow,
                         Py_ssize_t k, const Ints *nptr, int per_row, const Buf *ncol,
                         const double *nv, unsigned char *df, Py_ssize_t *m_out, int check_only) {
    Py_ssize_t n_new = len_of(ncol);
    if (ptr[n_rows] != nnz || nnz > cap) return -1;
    int64_t grow = 0, prev = -1;
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t r = ints_at(prow, i);
        if (r <= prev || r >= n_rows) return -1;
        int64_t lo = ptr[r], hi = end[r];
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        if (lo < 0 || hi < lo || hi > nnz || a < 0 || b < a || b > n_new) return -1;
        if (b - a < hi - lo) return -3;
        if (b - a > hi - lo) grow += b - a;
        if (grow > cap - nnz) return -3;
        prev = r;
    }
    if (check_only) return 0;
    for (Py_ssize_t i = 0; i < k; i++) { /* differs, before anything is written */
        int64_t r = ints_at(prow, i), lo = ptr[r], hi = end[r];
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        int differ = (b - a) != (hi - lo);
        for (int64_t j = 0; j < b - a && !differ; j++) {
            double x = nv[a + j];
            differ = at(ncol, a + j) != at(succ, lo + j) || memcmp(&x, &pv[lo + j], 8) != 0;
        }
        df[i] = (unsigned char)differ;
    }
    int64_t used = nnz;
    for (Py_ssize_t i = 0; i < k; i++) {
        int64_t r = ints_at(prow, i), lo = ptr[r], hi = end[r];
        int64_t a = per_row ? ints_at(nptr, r) : ints_at(nptr, i);
        int64_t b = per_row ? ints_at(nptr, r + 1) : ints_at(nptr, i + 1);
        if (b - a > hi - lo) { /* moved past the entries in use */
            lo = used;
            used += b - a;
            ptr[r] = lo;
            end[r] = used;
        }
        for (int64_t j = 0; j < b - a; j++) {
            put(succ, lo + j, at(ncol, a + j));
            pv[lo + j] = nv[a + j];
        }
    }
    ptr[n_rows] = used;
    *m_out = used;
    return 0;
}

/* extend_inplace on a layout with gaps: target t's rows are [ptr[t], end[t]), ptr[n] == nnz
 * the entries in use (room for cap).  The k transitions (tg[i] <- nr[i], sorted by (target,
 * row)) are merged into their targets' rows, each merged list written past the entries in
 * use (extend_inplace's backward merge: old rows first on a tie).  -3 (nothing written) when
 * they do not fit, -1 on an index out of range or unsorted transitions. */
static int relocate_reverse(int64_t *ptr, int64_t *end, const Buf *rows, Py_ssize_t n,
                            Py_ssize_t nnz, Py_ssize_t cap, const int64_t *tg, const int64_t *nr,
                            Py_ssize_t k, Py_ssize_t *m_out, int check_only) {
    if (ptr[n] != nnz || nnz > cap) return -1;
    int64_t need = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (tg[i] < 0 || tg[i] >= n || (i && (tg[i] < tg[i - 1] ||
                                               (tg[i] == tg[i - 1] && nr[i] < nr[i - 1]))))
            return -1;
        if (!i || tg[i] != tg[i - 1]) {
            int64_t lo = ptr[tg[i]], hi = end[tg[i]];
            if (lo < 0 || hi < lo || hi > nnz) return -1;
            need += hi - lo;
        }
        need += 1;
        if (need > cap - nnz) return -3;
    }
    if (check_only) return 0;
    int64_t used = nnz;
    for (Py_ssize_t j0 = 0; j0 < k;) {
        int64_t t = tg[j0];
        Py_ssize_t j1 = j0;
        while (j1 < k && tg[j1] == t) j1++;
        int64_t lo = ptr[t], hi = end[t], start = used;
        Py_ssize_t a = hi, b = j1, w = start + (hi - lo) + (j1 - j0);
        used = w;
        while (w > start) { /* backward merge: the larger last, new after old on a tie */
            if (b > j0 && (a == lo || nr[b - 1] >= at(rows, a - 1))) put(rows, --w, nr[--b]);
            else put(rows, --w, at(rows, --a));
        }
        ptr[t] = start;
        end[t] = used;
        j0 = j1;
    }
    ptr[n] = used;
    *m_out = used;
    return 0;
}

static const char gap_compact_doc[] =
    "gap_compact(ptr, end, succ, prob) -> int\n\n"
    "A CSR laid out with gaps (skip_absorb's: row r is succ[ptr[r]:end[r]], ptr's last item\n"
    "the entries in use, rows anywhere below it) made plain CSR where it lies, rows in order:\n"
    "ptr (len(end) + 1 items) and end are rewritten (end = ptr[1:]), the entries moved (prob\n"
    "may be None: the reverse graph has no probabilities; succ and prob of the same length).\n"
    "A row lying after its place in the result (one moved past the entries in use) or out of\n"
    "order is copied aside first, the others are moved right from the last one down, in runs.\n"
    "Returns the entries in use after it.  ValueError (nothing written) when a row lies\n"
    "outside the entries in use or the rows would not fit (they overlap).";

/* The run of rows [r0, r1) lying one after the other at [lo, hi), all moved by shift. */
static void move_run(char *sb, double *pv, Py_ssize_t isz, int64_t lo, int64_t hi,
                     int64_t shift) {
    if (!shift || hi <= lo) return;
    memmove(sb + (lo + shift) * isz, sb + lo * isz, (size_t)((hi - lo) * isz));
    if (pv) memmove(pv + lo + shift, pv + lo, (size_t)(hi - lo) * sizeof(double));
}

/* A growable list of int64 items (gap_compact's rows aside and runs: a few hundred of
 * ~10^4 rows, so no array per row). -1 when out of memory. */
typedef struct {
    int64_t *v;
    Py_ssize_t n, cap;
} I64List;

static int i64_push(I64List *l, int64_t x) {
    if (l->n == l->cap) {
        Py_ssize_t cap = l->cap ? 2 * l->cap : 256;
        int64_t *v = (int64_t *)realloc(l->v, (size_t)cap * sizeof(int64_t));
        if (!v) return -1;
        l->v = v;
        l->cap = cap;
    }
    l->v[l->n++] = x;
    return 0;
}

/* One pass forward from the first row f not in place (rows before it lie in place, one after
 * the other): every row's bounds checked (nothing is written before all are), each row's place
 * w in the result a running sum, the rows copied aside listed as (row, place) pairs (a row
 * after its place, or before the end of the last row moved in place: the ones moved in place
 * are then in row order, so moving them from the last one down never overwrites one not moved
 * yet; an empty row not at its place) and the others grouped in runs (first row, row past the
 * last, lo, hi, shift) of rows lying one after the other, which move by the same shift (a run's
 * rows are found by a tight loop: each starts where the last one ends). Runs already in place
 * (shift 0) are not listed. Returns the entries in the result, -1 on bad bounds, -2 out of
 * memory. */
static int64_t gap_plan(const int64_t *ptr, const int64_t *end, Py_ssize_t n, int64_t used,
                        I64List *aside, I64List *runs, int64_t *n_aside) {
    Py_ssize_t f = 0;
    int64_t w = 0;
    while (f < n && ptr[f] == w && end[f] >= w && end[f] <= used &&
           (f + 1 == n || ptr[f + 1] == end[f]))
        w = end[f++];
    int64_t last_end = w;
    int oom = 0;
    for (Py_ssize_t r = f; r < n;) {
        int64_t lo = ptr[r], hi = end[r];
        if (lo < 0 || hi < lo || hi > used) return -1;
        if (lo > w || lo < last_end || (hi == lo && lo != w)) {
            oom |= i64_push(aside, r) | i64_push(aside, w);
            *n_aside += hi - lo;
            w += hi - lo;
            r++;
            continue;
        }
        Py_ssize_t r0 = r++;
        int64_t run_hi = hi;
        while (r < n && ptr[r] == run_hi && end[r] >= run_hi && end[r] <= used) run_hi = end[r++];
        if (w != lo) /* (shift w - lo > 0) */
            oom |= i64_push(runs, r0) | i64_push(runs, r) | i64_push(runs, lo) |
                   i64_push(runs, run_hi) | i64_push(runs, w - lo);
        w += run_hi - lo;
        last_end = run_hi;
    }
    if (oom) return -2;
    return w > used ? -1 : w; /* (rows overlap: the result would not fit) */
}

/* The rows aside (listed as (row, place) pairs, at the pointers given) into keep or out of it
 * (back). */
static void gap_aside(const I64List *aside, const int64_t *ptr, const int64_t *end, char *sb,
                      double *pv, char *keep, double *keep_p, Py_ssize_t isz, int back) {
    int64_t k = 0;
    for (Py_ssize_t i = 0; i < aside->n; i += 2) {
        int64_t r = aside->v[i], len = end[r] - ptr[r];
        char *at = sb + ptr[r] * isz, *kept = keep + k * isz;
        memcpy(back ? at : kept, back ? kept : at, (size_t)(len * isz));
        if (pv) {
            double *pat = pv + ptr[r], *pk = keep_p + k;
            memcpy(back ? pat : pk, back ? pk : pat, (size_t)len * sizeof(double));
        }
        k += len;
    }
}

/* The runs moved right, from the last one down, their rows' pointers shifted on the way; then
 * the rows aside given their places (their entries are copied back after). */
static void gap_move(const I64List *aside, const I64List *runs, int64_t *ptr, int64_t *end,
                     char *sb, double *pv, Py_ssize_t isz) {
    for (Py_ssize_t i = runs->n - 5; i >= 0; i -= 5) {
        int64_t r0 = runs->v[i], r1 = runs->v[i + 1], shift = runs->v[i + 4];
        move_run(sb, pv, isz, runs->v[i + 2], runs->v[i + 3], shift);
        for (int64_t r = r0; r < r1; r++) {
            ptr[r] += shift;
            end[r] += shift;
        }
    }
    for (Py_ssize_t i = 0; i < aside->n; i += 2) {
        int64_t r = aside->v[i], len = end[r] - ptr[r];
        ptr[r] = aside->v[i + 1];
        end[r] = aside->v[i + 1] + len;
    }
}

static PyObject *gap_compact(PyObject *self, PyObject *args) {
    PyObject *o[4];
    if (!PyArg_ParseTuple(args, "OOOO", &o[0], &o[1], &o[2], &o[3])) return NULL;
    static const char kinds[] = "iiid";
    static const char *names[] = {"ptr", "end", "succ", "prob"};
    Buf b[4];
    Arg table[4];
    memset(b, 0, sizeof(b));
    size_t n_args = 0;
    for (int i = 0; i < 4; i++)
        if (i != 3 || o[i] != Py_None)
            table[n_args++] = (Arg){o[i], &b[i], kinds[i], 1, names[i]};
    PyObject *result = NULL;
    I64List aside = {NULL, 0, 0}, runs = {NULL, 0, 0};
    char *keep = NULL;
    double *keep_p = NULL;
    if (get_all(table, n_args)) goto done;
    Py_ssize_t n = len_of(&b[1]), cap = len_of(&b[2]), isz = b[2].view.itemsize;
    int with_prob = n_args == 4;
    if (len_of(&b[0]) != n + 1 || b[0].view.itemsize != 8 || b[1].view.itemsize != 8 ||
        (with_prob && len_of(&b[3]) != cap)) {
        PyErr_SetString(PyExc_ValueError, "gap_compact: array lengths or dtypes do not match");
        goto done;
    }
    int64_t *ptr = (int64_t *)b[0].view.buf, *end = (int64_t *)b[1].view.buf;
    char *sb = (char *)b[2].view.buf;
    double *pv = with_prob ? (double *)b[3].view.buf : NULL;
    int64_t used = ptr[n], n_aside = 0;
    int64_t total =
        used < 0 || used > cap ? -1 : gap_plan(ptr, end, n, used, &aside, &runs, &n_aside);
    if (total == -2) {
        PyErr_NoMemory();
        goto done;
    }
    if (total < 0) {
        PyErr_SetString(PyExc_ValueError,
                        "gap_compact: a row lies outside the entries in use or rows overlap");
        goto done;
    }
    keep = (char *)malloc((size_t)(n_aside > 0 ? n_aside : 1) * (size_t)isz);
    keep_p = (double *)malloc(sizeof(double) * (size_t)(n_aside > 0 ? n_aside : 1));
    if (!keep || !keep_p) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    gap_aside(&aside, ptr, end, sb, pv, keep, keep_p, isz, 0); /* before anything moves */
    gap_move(&aside, &runs, ptr, end, sb, pv, isz);
    gap_aside(&aside, ptr, end, sb, pv, keep, keep_p, isz, 1); /* to their places */
    ptr[n] = total;
    Py_END_ALLOW_THREADS
    result = PyLong_FromLongLong((long long)total);
done:
    free(aside.v);
    free(runs.v);
    free(keep);
    free(keep_p);
    release_all(table, n_args);
    return result;
}

/* ------------------------------------------------------------------ estimate_absorb */

static const char estimate_absorb_doc[] =
    "estimate_absorb(est, ins, works, params) -> (groups, entries, out)\n\n"
    "estimate_pairs(*est) and skip_absorb on its estimates in one call (the H = 5 skip test's\n"
    "estimate and check: shield/skipfused.Estimated).  est is estimate_pairs' 18 arguments;\n"
    "ins is skip_absorb's inputs with None for rows, new_owner, new_succ and new_prob, which\n"
    "become est's want and est_o / est_s / est_p cut to the estimates' entries; works and\n"
    "params are skip_absorb's.  Returns estimate_pairs' (groups, entries) and skip_absorb's\n"
    "result, or None for it when the estimates had no room (entries < 0: nothing tested, the\n"
    "groups merged all the same).  What the two calls give one after the other, bit for bit;\n"
    "bad input is either kernel's ValueError / TypeError.";

static PyObject *estimate_absorb(PyObject *self, PyObject *args) {
    PyObject *est, *ins, *works, *params;
    if (!PyArg_ParseTuple(args, "O!O!O!O!", &PyTuple_Type, &est, &PyTuple_Type, &ins,
                          &PyTuple_Type, &works, &PyTuple_Type, &params))
        return NULL;
    enum { E_WANT = 11, E_EO = 15, E_ES = 16, E_EP = 17, N_EST = 18 };
    int ok = PyTuple_GET_SIZE(est) == N_EST && PyTuple_GET_SIZE(ins) == N_F_IN;
    for (int i = F_ROWS; ok && i <= F_NPROB; i++)
        if (PyTuple_GET_ITEM(ins, i) != Py_None) ok = 0;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError,
                        "estimate_absorb: expected estimate_pairs' 18 arguments and skip_absorb's "
                        "31 inputs with None for rows, new_owner, new_succ and new_prob");
        return NULL;
    }
    PyObject *got = estimate_pairs(self, est);
    if (!got) return NULL;
    Py_ssize_t m = 0, k = 0;
    int parsed = PyArg_ParseTuple(got, "nn", &m, &k);
    Py_DECREF(got);
    if (!parsed) return NULL;
    if (k < 0) return Py_BuildValue("(nnO)", m, k, Py_None);
    PyObject *full = PyTuple_New(N_F_IN), *call = NULL, *out = NULL;
    if (!full) return NULL;
    for (Py_ssize_t i = 0; i < N_F_IN; i++) { /* (the estimates whole: cut to k by the test) */
        PyObject *item = i == F_ROWS    ? PyTuple_GET_ITEM(est, E_WANT)
                         : i == F_OWNER ? PyTuple_GET_ITEM(est, E_EO)
                         : i == F_NSUCC ? PyTuple_GET_ITEM(est, E_ES)
                         : i == F_NPROB ? PyTuple_GET_ITEM(est, E_EP)
                                        : PyTuple_GET_ITEM(ins, i);
        Py_INCREF(item);
        PyTuple_SET_ITEM(full, i, item);
    }
    call = PyTuple_Pack(3, full, works, params);
    if (call) out = skip_absorb_run(call, k);
    Py_DECREF(full);
    Py_XDECREF(call);
    return out ? Py_BuildValue("(nnN)", m, k, out) : NULL;
}

static PyMethodDef methods[] = {
    {"backward_depth", (PyCFunction)(void (*)(void))backward_depth, METH_VARARGS | METH_KEYWORDS,
     backward_depth_doc},
    {"cone_start", cone_start, METH_VARARGS, cone_start_doc},
    {"finite_q", (PyCFunction)(void (*)(void))finite_q, METH_VARARGS | METH_KEYWORDS,
     finite_q_doc},
    {"changed_rows", changed_rows, METH_VARARGS, changed_rows_doc},
    {"rewrite_rows", rewrite_rows, METH_VARARGS, rewrite_rows_doc},
    {"extend_reverse", extend_reverse, METH_VARARGS, extend_reverse_doc},
    {"row_leaves", row_leaves, METH_VARARGS, row_leaves_doc},
    {"cone_rows", cone_rows, METH_VARARGS, cone_rows_doc},
    {"positive_update", positive_update, METH_VARARGS, positive_update_doc},
    {"row_estimates", row_estimates, METH_VARARGS, row_estimates_doc},
    {"merge_coo", merge_coo, METH_VARARGS, merge_coo_doc},
    {"same_decisions", same_decisions, METH_VARARGS, same_decisions_doc},
    {"absorb_rows", absorb_rows, METH_VARARGS, absorb_rows_doc},
    {"exact_check", exact_check, METH_VARARGS, exact_check_doc},
    {"fold_pairs", fold_pairs, METH_VARARGS, fold_pairs_doc},
    {"pair_rows", pair_rows, METH_VARARGS, pair_rows_doc},
    {"group_pairs", group_pairs, METH_VARARGS, group_pairs_doc},
    {"pair_estimates", pair_estimates, METH_VARARGS, pair_estimates_doc},
    {"skip_absorb", skip_absorb, METH_VARARGS, skip_absorb_doc},
    {"row_sums", row_sums, METH_VARARGS, row_sums_doc},
    {"list_put", list_put, METH_VARARGS, list_put_doc},
    {"estimate_pairs", estimate_pairs, METH_VARARGS, estimate_pairs_doc},
    {"take_marks", take_marks, METH_O, take_marks_doc},
    {"put_marks", put_marks, METH_VARARGS, put_marks_doc},
    {"prior_rows", prior_rows, METH_VARARGS, prior_rows_doc},
    {"gap_compact", gap_compact, METH_VARARGS, gap_compact_doc},
    {"estimate_absorb", estimate_absorb, METH_VARARGS, estimate_absorb_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "ltlshield._online",
    "Compiled kernels of the online skip test (optional; ltlshield/solve/native.py: online()).",
    -1, methods,
};

PyMODINIT_FUNC PyInit__online(void) { return PyModule_Create(&module); }
