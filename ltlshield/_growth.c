/* Compiled kernels of the incremental re-synthesis (shield/resynth.py, product_update.py).
 *
 * Optional, like ltlshield/_kernels.c: `pip install` builds it when a C compiler is present,
 * ltlshield/solve/native.py: growth() loads it or gives None, and every caller keeps its
 * numpy path (same results, array for array; the tests run both).
 *
 * `grow` is a breadth-first search.  In numpy each search level costs a few dozen array
 * operations whatever its size, and a product that grows by a new component (an online
 * shield's new layout) takes ~20 levels: on products of ~10^4 states the search costs
 * milliseconds of call overhead for microseconds of work.  (The reachable set that grows
 * from a few changed states, resynth._search, runs _kernels.c's `reach_rows`.)
 *
 * - `grow`: the product growth of product_update._Growth.expand -- the rows of the states
 *   found so far and of every state they reach, numbered exactly as the numpy path numbers
 *   them (per level: the unseen successor keys in key order, then the unseen restart keys
 *   in key order).
 * - `equal_outside`, `copy_outside`, `splice_ptr`: CSR arrays with some rows replaced
 *   (mdp/splice.py, the counts check of mdp/estimate_rows.py): the untouched stretches
 *   between the replaced rows compared or copied by memcmp/memcpy in one call, where numpy
 *   pays a few array operations per stretch (or a masked pass with temporaries).
 * - `estimate`: mdp/estimate_rows' counts check (the counts outside the changed rows equal
 *   the previous ones) and the changed rows' estimates in one call (~25 array operations
 *   and two binary searches per row and part in numpy); `differing`: which of those rows'
 *   estimates moved from the previous MDP's.
 * - `splice`: mdp/splice.splice_rows whole (row pointer, stretches, replaced rows' entries).
 * - `owned_rows`, `row_news`: product_update's previous rows of the changed MDP rows, and
 *   their rewrites' kept-successor check and new transitions.
 * - `forward_marks`, `warm_sweeps`: solve/warm.py's forward closure and restricted sweeps
 *   (each row summed in entry order from 0.0: the floats of rows.rows_matvec);
 *   `region_fixpoint`: solve/region_update.update_region's removal rounds as one worklist.
 * - `reach_after`: shield/reach.reachable_after (the reachable set after allowed rows
 *   changed at some states and transitions were added: a re-tabled table's) in one call.
 * - `table_rows`: resynth.table_update's value rows (copied, clipped and rounded) and the
 *   ranked allowed lists' keys of the rewritten states in one call.
 * - `decide_rows`: resynth.decide_update (the previous decision copied, the rule and its
 *   fallback on the recomputed states) in one call, for the max-risk and threshold rules;
 *   `key_codes`: table_update's pattern numbers from table_rows' keys (new lists numbered
 *   in key order) written into the pattern index in one call.
 * - `pattern_changes`: online_diff.table_changes of a re-tabled table (the states whose
 *   pattern number / set changed) in one call.
 *
 * Only the Python buffer protocol is used (no numpy C API).  Every index is checked before
 * it is used (ValueError, never a crash); the loops run without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define SINK (-1) /* automata.safety.SINK */

#include "_buffers.h"
#include "_ranked.h"



/* ------------------------------------------------------------------ growable arrays */

typedef struct {
    char *data;
    size_t len, cap, item;
} Vec;

static int grow_to(Vec *v, size_t want) {
    if (want <= v->cap) return 0;
    size_t cap = v->cap ? v->cap : 64;
    while (cap < want) cap *= 2;
    char *d = realloc(v->data, cap * v->item);
    if (!d) return -1;
    v->data = d;
    v->cap = cap;
    return 0;
}

#define PUSH(v, T, x)                                                                      \
    do {                                                                                   \
        if ((v)->len == (v)->cap && grow_to((v), (v)->len + 1)) return -2;                 \
        ((T *)(v)->data)[(v)->len++] = (x);                                                \
    } while (0)

static int cmp64(const void *a, const void *b) {
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

static size_t sort_distinct(int64_t *x, size_t n) {
    if (n < 2) return n;
    qsort(x, n, sizeof(int64_t), cmp64);
    size_t m = 1;
    for (size_t i = 1; i < n; i++)
        if (x[i] != x[m - 1]) x[m++] = x[i];
    return m;
}

/* ------------------------------------------------------------------------------ grow */

typedef struct {
    const int64_t *row_ptr;
    Py_ssize_t n_rows, nnz;
    const Buf *succ;
    const double *prob;
    const uint8_t *known;
    const Buf *label_of;
    Py_ssize_t n_s;
    const Buf *table;
    Py_ssize_t n_letters;
    int64_t n_q, n_labels, n_a, base, q0;
    int restarts;
    int64_t *window;
    Py_ssize_t w_len;
    const int64_t *pkeys; /* the previous product's sorted keys and their indices */
    const Buf *pindex;
    Py_ssize_t n_prev;
    const int64_t *okeys; /* new pairs of previous MDP states found before, sorted */
    const Buf *oindex;
    Py_ssize_t n_okeys;
    Vec keys, next_q, known_out, lengths, succ_out, prob_out; /* the results */
    Vec front, next, miss;
    int64_t n;
} Grow;

static int64_t search(const int64_t *keys, Py_ssize_t n, int64_t key) {
    Py_ssize_t lo = 0, hi = n;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (keys[mid] < key)
            lo = mid + 1;
        else
            hi = mid;
    }
    return (lo < n && keys[lo] == key) ? (int64_t)lo : -1;
}

/* The product index of a key below `base` (a previous MDP state), -1 if it has none yet. */
static int64_t head(const Grow *g, int64_t key) {
    int64_t i = search(g->pkeys, g->n_prev, key);
    if (i >= 0) return at(g->pindex, i);
    i = search(g->okeys, g->n_okeys, key);
    return i >= 0 ? at(g->oindex, i) : -1;
}

/* Return codes: 0 done, 1 give up (a new pair of a previous MDP state: the numpy path
 * indexes those), -1 index out of range, -2 out of memory. */

/* A key met: -1 if out of range, 1 give up, else 0 (window misses pushed to g->miss). */
static int meet(Grow *g, int64_t key) {
    if (key < g->base) return head(g, key) < 0 ? 1 : 0;
    int64_t local = key - g->base;
    if (local >= g->w_len) return -1;
    if (g->window[local] < 0) PUSH(&g->miss, int64_t, local);
    return 0;
}

/* The misses collected since the last call, indexed in key order (appended to g->next). */
static int index_misses(Grow *g) {
    int64_t *m = (int64_t *)g->miss.data;
    size_t k = sort_distinct(m, g->miss.len);
    for (size_t i = 0; i < k; i++) {
        if (g->window[m[i]] >= 0) continue;
        g->window[m[i]] = g->n++;
        PUSH(&g->next, int64_t, m[i] + g->base);
    }
    g->miss.len = 0;
    return g->n > INT32_MAX ? -1 : 0;
}

/* State key -> its letter row in the table (-1 out of range). */
static int64_t letter_of(const Grow *g, int64_t key, int64_t *s) {
    *s = key / g->n_q;
    if (key < 0 || *s >= g->n_s) return -1;
    int64_t lab = at(g->label_of, *s);
    int64_t letter = (key % g->n_q) * g->n_labels + lab;
    return (lab < 0 || lab >= g->n_labels || letter >= g->n_letters) ? -1 : letter;
}

/* Pass over the frontier's rows: mode 0 meets live successors, 1 writes the rows, 2 meets
 * restart states. */
static int rows_pass(Grow *g, int mode) {
    const int64_t *front = (const int64_t *)g->front.data;
    for (size_t k = 0; k < g->front.len; k++) {
        int64_t s, letter = letter_of(g, front[k], &s);
        if (letter < 0) return -1;
        for (int64_t a = 0; a < g->n_a; a++) {
            int64_t nq = at(g->table, letter * g->n_a + a), row = s * g->n_a + a;
            if (row >= g->n_rows || nq < SINK || nq >= g->n_q) return -1;
            int64_t lo = g->row_ptr[row], hi = g->row_ptr[row + 1];
            if (lo < 0 || hi < lo || hi > g->nnz) return -1;
            int live = g->known[row] && nq != SINK;
            if (mode == 1) {
                PUSH(&g->next_q, int64_t, nq);
                PUSH(&g->known_out, uint8_t, g->known[row] ? 1 : 0);
                PUSH(&g->lengths, int64_t, live ? hi - lo : 0);
            }
            if (mode == 2 ? !(g->known[row] && nq == SINK) : !live) continue;
            for (int64_t j = lo; j < hi; j++) {
                int64_t s2 = at(g->succ, j);
                if (s2 < 0 || s2 >= g->n_s) return -1;
                int64_t key = s2 * g->n_q + (mode == 2 ? g->q0 : nq);
                if (mode != 1) {
                    int rc = meet(g, key);
                    if (rc) return rc;
                    continue;
                }
                if (key >= g->base && key - g->base >= g->w_len) return -1;
                int64_t idx = key < g->base ? head(g, key) : g->window[key - g->base];
                if (idx < 0) return -1;
                PUSH(&g->succ_out, int32_t, (int32_t)idx);
                PUSH(&g->prob_out, double, g->prob[j]);
            }
        }
    }
    return 0;
}

static int grow_all(Grow *g) {
    int rc;
    while (g->front.len) {
        const int64_t *f = (const int64_t *)g->front.data;
        for (size_t k = 0; k < g->front.len; k++) PUSH(&g->keys, int64_t, f[k]);
        g->next.len = 0;
        if ((rc = rows_pass(g, 0)) || (rc = index_misses(g)) || (rc = rows_pass(g, 1)))
            return rc;
        if (g->restarts && ((rc = rows_pass(g, 2)) || (rc = index_misses(g)))) return rc;
        Vec t = g->front;
        g->front = g->next;
        g->next = t;
    }
    return 0;
}

static PyObject *bytes_of(const Vec *v) {
    return PyBytes_FromStringAndSize(v->data ? v->data : "", (Py_ssize_t)(v->len * v->item));
}

static const char grow_doc[] =
    "grow(front, n, row_ptr, succ, prob, known, label_of, table, n_q, n_labels, n_actions,\n"
    "     base, window, prev_keys, prev_index, old_keys, old_index, restarts, q0)\n"
    "    -> (n, keys, next_q, known, lengths, succ, prob) | None\n\n"
    "The product growth of product_update._Growth.expand from the frontier `front` (keys\n"
    "s * n_q + q of the product states numbered n - len(front) .. n - 1, in that order):\n"
    "breadth-first, each level's rows built from the MDP (row_ptr int64, succ, prob float64,\n"
    "known bool, label_of) and the letter table (int32, row q * n_labels + label, n_actions\n"
    "columns); successors' keys below `base` are looked up among prev_keys/prev_index and\n"
    "old_keys/old_index (sorted), the others in `window` (int64, key - base -> index or -1;\n"
    "updated in place), unseen ones numbered per level in key order (the successors first,\n"
    "then with `restarts` the states (s', q0) after violating rows).  Returns the number of\n"
    "states, the keys of the states expanded (int64 bytes), their rows' automaton successors\n"
    "(int64), known flags (uint8), lengths (int64), successors (int32) and probabilities\n"
    "(float64), in product order; None if a key below `base` has no index (the numpy path\n"
    "indexes those).  Indices are range-checked (ValueError).";

static PyObject *grow(PyObject *self, PyObject *args) {
    PyObject *o[19];
    Py_ssize_t n_start, n_q, n_labels, n_a, base, restarts, q0;
    if (!PyArg_ParseTuple(args, "OnOOOOOOnnnnOOOOOnn", &o[0], &n_start, &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &n_q, &n_labels, &n_a, &base, &o[12], &o[13],
                          &o[14], &o[15], &o[16], &restarts, &q0))
        return NULL;
    Buf front = {0}, ptr = {0}, succ = {0}, prob = {0}, known = {0}, label = {0}, table = {0};
    Buf window = {0}, pkeys = {0}, pindex = {0}, okeys = {0}, oindex = {0};
    PyObject *result = NULL;
    Grow g;
    memset(&g, 0, sizeof g);
    const Arg arrays[] = {
        {o[0], &front, 'i', 0, "front"},        {o[2], &ptr, 'i', 0, "row_ptr"},
        {o[3], &succ, 'i', 0, "succ"},          {o[4], &prob, 'd', 0, "prob"},
        {o[5], &known, 'b', 0, "known"},        {o[6], &label, 'i', 0, "label_of"},
        {o[7], &table, 'i', 0, "table"},        {o[12], &window, 'i', 1, "window"},
        {o[13], &pkeys, 'i', 0, "prev_keys"},   {o[14], &pindex, 'i', 0, "prev_index"},
        {o[15], &okeys, 'i', 0, "old_keys"},    {o[16], &oindex, 'i', 0, "old_index"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    if (ptr.view.itemsize != 8 || window.view.itemsize != 8 || pkeys.view.itemsize != 8 ||
        okeys.view.itemsize != 8 || front.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "grow: front, row_ptr, window, prev_keys, old_keys must be int64");
        goto done;
    }
    if (n_q < 1 || n_a < 1 || n_labels < 1 || base < 0 || q0 < 0 || q0 >= n_q ||
        len_of(&ptr) < 1 || len_of(&known) != len_of(&ptr) - 1 || len_of(&prob) != len_of(&succ) ||
        len_of(&pindex) != len_of(&pkeys) || len_of(&oindex) != len_of(&okeys) ||
        n_start < len_of(&front)) {
        PyErr_SetString(PyExc_ValueError, "grow: inconsistent array sizes or parameters");
        goto done;
    }
    g.row_ptr = (const int64_t *)ptr.view.buf;
    g.n_rows = len_of(&ptr) - 1;
    g.nnz = len_of(&succ);
    g.succ = &succ;
    g.prob = (const double *)prob.view.buf;
    g.known = (const uint8_t *)known.view.buf;
    g.label_of = &label;
    g.n_s = len_of(&label);
    g.table = &table;
    g.n_letters = len_of(&table) / n_a;
    g.n_q = n_q, g.n_labels = n_labels, g.n_a = n_a, g.base = base, g.q0 = q0;
    g.restarts = restarts != 0;
    g.window = (int64_t *)window.view.buf;
    g.w_len = len_of(&window);
    g.pkeys = (const int64_t *)pkeys.view.buf;
    g.pindex = &pindex;
    g.n_prev = len_of(&pkeys);
    g.okeys = (const int64_t *)okeys.view.buf;
    g.oindex = &oindex;
    g.n_okeys = len_of(&okeys);
    g.n = n_start;
    g.keys.item = g.next_q.item = g.lengths.item = g.front.item = g.next.item = 8;
    g.miss.item = g.prob_out.item = 8;
    g.known_out.item = 1;
    g.succ_out.item = 4;
    int rc = grow_to(&g.front, (size_t)len_of(&front) + 1);
    if (!rc) {
        memcpy(g.front.data, front.view.buf, (size_t)front.view.len);
        g.front.len = (size_t)len_of(&front);
        Py_BEGIN_ALLOW_THREADS
        rc = grow_all(&g);
        Py_END_ALLOW_THREADS
    }
    if (rc == 1) {
        result = Py_NewRef(Py_None);
    } else if (rc == -2) {
        PyErr_NoMemory();
    } else if (rc != 0) {
        PyErr_SetString(PyExc_ValueError, "grow: index out of range");
    } else {
        result = Py_BuildValue("(LNNNNNN)", (long long)g.n, bytes_of(&g.keys),
                               bytes_of(&g.next_q), bytes_of(&g.known_out), bytes_of(&g.lengths),
                               bytes_of(&g.succ_out), bytes_of(&g.prob_out));
    }
done:
    free(g.keys.data), free(g.next_q.data), free(g.known_out.data), free(g.lengths.data);
    free(g.succ_out.data), free(g.prob_out.data), free(g.front.data), free(g.next.data);
    free(g.miss.data);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* -------------------------------------------------------------- stretches of CSR data */

/* The segments [lo_old[i], hi_old[i]) of `old` and [lo_new[i], hi_new[i]) of `new` (sorted,
 * disjoint, one pair per replaced row) and the stretches between them: stretch i runs from
 * the end of segment i - 1 (0 for i = 0) to the start of segment i (the array's end for
 * i = m; copying, the last stretch of `new` is as long as the last of `old`: entries past it
 * belong to appended rows).  mode 0 compares the stretches bytewise (1 equal, 0 not), mode
 * 1 copies each old stretch into `new`.  -1: bad segments. */
static int stretches(const char *old, Py_ssize_t n_old, char *new, Py_ssize_t n_new,
                     Py_ssize_t item, const Buf *lo_o, const Buf *hi_o, const Buf *lo_n,
                     const Buf *hi_n, int mode) {
    Py_ssize_t m = len_of(lo_o);
    int64_t end_o = 0, end_n = 0;
    for (Py_ssize_t i = 0; i < m; i++) { /* the segments first: sorted, disjoint, in range */
        int64_t a = at(lo_o, i), b = at(hi_o, i), c = at(lo_n, i), d = at(hi_n, i);
        if (a < end_o || b < a || b > n_old || c < end_n || d < c || d > n_new) return -1;
        end_o = b, end_n = d;
    }
    end_o = 0, end_n = 0;
    for (Py_ssize_t i = 0; i <= m; i++) {
        int64_t a_o = i < m ? at(lo_o, i) : n_old;
        int64_t a_n = i < m ? at(lo_n, i) : (mode == 0 ? n_new : end_n + (n_old - end_o));
        if (a_o < end_o || a_n < end_n || a_o > n_old || a_n > n_new) return -1;
        int64_t len = a_o - end_o;
        if (a_n - end_n != len) {
            if (mode == 0) return 0;
            return -1;
        }
        if (len) {
            const char *src = old + end_o * item;
            char *dst = new + end_n * item;
            if (mode == 0) {
                if (memcmp(src, dst, (size_t)(len * item)) != 0) return 0;
            } else {
                memcpy(dst, src, (size_t)(len * item));
            }
        }
        if (i < m) {
            end_o = at(hi_o, i), end_n = at(hi_n, i);
            if (end_o < a_o || end_n < a_n || end_o > n_old || end_n > n_new) return -1;
        }
    }
    return 1;
}

static PyObject *stretch_call(PyObject *args, int mode, const char *name) {
    PyObject *o_old, *o_new, *o_lo, *o_hi, *o_lo2, *o_hi2;
    if (!PyArg_ParseTuple(args, "OOOOOO", &o_old, &o_new, &o_lo, &o_hi, &o_lo2, &o_hi2))
        return NULL;
    Buf old = {0}, new = {0}, lo = {0}, hi = {0}, lo2 = {0}, hi2 = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o_old, &old, '*', 0, "old"},     {o_new, &new, '*', mode, "new"},
        {o_lo, &lo, 'i', 0, "lo_old"},    {o_hi, &hi, 'i', 0, "hi_old"},
        {o_lo2, &lo2, 'i', 0, "lo_new"},  {o_hi2, &hi2, 'i', 0, "hi_new"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    const char *f1 = old.view.format ? old.view.format : "B";
    const char *f2 = new.view.format ? new.view.format : "B";
    if (old.view.itemsize != new.view.itemsize || strcmp(f1, f2) != 0 ||
        old.view.itemsize < 1) {
        PyErr_Format(PyExc_TypeError, "%s: the two arrays must have the same dtype", name);
        goto done;
    }
    Py_ssize_t m = len_of(&lo);
    if (len_of(&hi) != m || len_of(&lo2) != m || len_of(&hi2) != m) {
        PyErr_Format(PyExc_ValueError, "%s: expected four segment arrays of one length", name);
        goto done;
    }
    Py_ssize_t item = old.view.itemsize;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = stretches((const char *)old.view.buf, old.view.len / item, (char *)new.view.buf,
                   new.view.len / item, item, &lo, &hi, &lo2, &hi2, mode);
    Py_END_ALLOW_THREADS
    if (rc < 0)
        PyErr_Format(PyExc_ValueError, "%s: segments out of order or out of range", name);
    else
        result = mode ? Py_NewRef(Py_None) : PyBool_FromLong(rc);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char equal_outside_doc[] =
    "equal_outside(old, new, lo_old, hi_old, lo_new, hi_new) -> bool\n\n"
    "Whether `old` and `new` (one-dimensional, the same dtype) hold the same bytes outside\n"
    "the segments [lo_old[i], hi_old[i]) of `old` and [lo_new[i], hi_new[i]) of `new`\n"
    "(sorted, disjoint; int32/int64): the stretches between consecutive segments, and before\n"
    "the first and after the last, must have equal lengths and bytes.  Bytewise, so -0.0 and\n"
    "0.0 differ and equal NaNs agree.  ValueError for segments out of order or range.";

static PyObject *equal_outside(PyObject *self, PyObject *args) {
    (void)self;
    return stretch_call(args, 0, "equal_outside");
}

static const char copy_outside_doc[] =
    "copy_outside(old, new, lo_old, hi_old, lo_new, hi_new) -> None\n\n"
    "Copies each stretch of `old` outside its segments (as in equal_outside) to the\n"
    "matching stretch of `new` (writable, the same dtype); the stretches must have equal\n"
    "lengths, except that `new` may go on after its last stretch (appended rows).  The\n"
    "segments of `new` and what follows are left as they are.  ValueError otherwise.";

static PyObject *copy_outside(PyObject *self, PyObject *args) {
    (void)self;
    return stretch_call(args, 1, "copy_outside");
}

static const char splice_ptr_doc[] =
    "splice_ptr(row_ptr, rows, lengths, out) -> None\n\n"
    "The row pointer of a CSR whose rows `rows` (sorted, distinct; int32/int64) get\n"
    "`lengths` entries and whose other rows keep theirs (row_ptr int64); rows past the old\n"
    "end that `rows` does not name are empty.  Written into `out` (int64, writable, one more\n"
    "than the new number of rows).  ValueError for rows out of order or range.";

static PyObject *splice_ptr(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o_ptr, *o_rows, *o_len, *o_out;
    if (!PyArg_ParseTuple(args, "OOOO", &o_ptr, &o_rows, &o_len, &o_out)) return NULL;
    Buf ptr = {0}, rows = {0}, len = {0}, out = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o_ptr, &ptr, 'i', 0, "row_ptr"},  {o_rows, &rows, 'i', 0, "rows"},
        {o_len, &len, 'i', 0, "lengths"},  {o_out, &out, 'i', 1, "out"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    if (ptr.view.itemsize != 8 || out.view.itemsize != 8 || len_of(&ptr) < 1 ||
        len_of(&out) < len_of(&ptr) || len_of(&len) != len_of(&rows)) {
        PyErr_SetString(PyExc_ValueError,
                        "splice_ptr: expected int64 row_ptr and out (out at least as long), "
                        "one length per row");
        goto done;
    }
    const int64_t *p = (const int64_t *)ptr.view.buf;
    int64_t *o = (int64_t *)out.view.buf;
    Py_ssize_t n_old = len_of(&ptr) - 1, n_new = len_of(&out) - 1, m = len_of(&rows), k = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    o[0] = 0;
    int64_t last = -1;
    for (Py_ssize_t r = 0; r < n_new && !bad; r++) {
        int64_t size = r < n_old ? p[r + 1] - p[r] : 0;
        if (k < m && at(&rows, k) == r) {
            size = at(&len, k++);
            last = r;
        } else if (k < m && at(&rows, k) <= last) {
            bad = 1;
        }
        if (size < 0) bad = 1;
        o[r + 1] = o[r] + size;
    }
    if (k != m) bad = 1;
    Py_END_ALLOW_THREADS
    if (bad)
        PyErr_SetString(PyExc_ValueError, "splice_ptr: rows out of order or range");
    else
        result = Py_NewRef(Py_None);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}


static const char splice_doc[] =
    "splice(row_ptr, rows, lengths, out_ptr, old, new, values) -> None\n\n"
    "mdp/splice.splice_rows in one call: the row pointer (as splice_ptr, into `out_ptr`:\n"
    "int64, writable, the new number of rows + 1) and, per column, the entries outside the\n"
    "replaced rows copied from `old[c]` (the stretches between them, memcpy) and the replaced\n"
    "rows' entries from `values[c]` (concatenated in row order) into `new[c]` (writable, as\n"
    "long as out_ptr's last entry).  `old`, `new`, `values`: tuples of 1 to 4 one-dimensional\n"
    "arrays, column c of one item size and format in all three.  `rows` sorted, distinct\n"
    "(int32/int64), `lengths` one per row; row_ptr int64, non-decreasing from 0 within the\n"
    "old columns (checked before any entry is copied).  ValueError / TypeError otherwise.";

#define SPLICE_MAX 4

static PyObject *splice(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o_ptr, *o_rows, *o_len, *o_out, *t[3];
    if (!PyArg_ParseTuple(args, "OOOOO!O!O!", &o_ptr, &o_rows, &o_len, &o_out, &PyTuple_Type,
                          &t[0], &PyTuple_Type, &t[1], &PyTuple_Type, &t[2]))
        return NULL;
    Py_ssize_t k = PyTuple_GET_SIZE(t[0]);
    if (k < 1 || k > SPLICE_MAX || PyTuple_GET_SIZE(t[1]) != k || PyTuple_GET_SIZE(t[2]) != k) {
        PyErr_SetString(PyExc_ValueError, "splice: expected 1 to 4 columns in each tuple");
        return NULL;
    }
    Buf ptr = {0}, rows = {0}, len = {0}, out = {0}, col[3 * SPLICE_MAX] = {{{0}}};
    PyObject *result = NULL;
    Arg arrays[4 + 3 * SPLICE_MAX] = {
        {o_ptr, &ptr, 'i', 0, "row_ptr"}, {o_rows, &rows, 'i', 0, "rows"},
        {o_len, &len, 'i', 0, "lengths"}, {o_out, &out, 'i', 1, "out_ptr"},
    };
    const char *names[3] = {"old", "new", "values"};
    for (int j = 0; j < 3; j++)
        for (Py_ssize_t c = 0; c < k; c++)
            arrays[4 + j * k + c] =
                (Arg){PyTuple_GET_ITEM(t[j], c), &col[j * k + c], '*', j == 1, names[j]};
    size_t n_args = 4 + 3 * (size_t)k;
    if (get_all(arrays, n_args)) goto done;
    for (Py_ssize_t c = 0; c < k; c++) {
        const Buf *a = &col[c], *b = &col[k + c], *v = &col[2 * k + c];
        const char *fa = a->view.format ? a->view.format : "B";
        const char *fb = b->view.format ? b->view.format : "B";
        const char *fv = v->view.format ? v->view.format : "B";
        if (a->view.itemsize < 1 || a->view.itemsize != b->view.itemsize ||
            a->view.itemsize != v->view.itemsize || strcmp(fa, fb) || strcmp(fa, fv)) {
            PyErr_SetString(PyExc_TypeError, "splice: a column's three arrays differ in dtype");
            goto done;
        }
    }
    Py_ssize_t n_old = len_of(&ptr) - 1, n_new = len_of(&out) - 1, m = len_of(&rows);
    if (ptr.view.itemsize != 8 || out.view.itemsize != 8 || n_old < 0 || n_new < n_old ||
        len_of(&len) != m) {
        PyErr_SetString(PyExc_ValueError,
                        "splice: expected int64 row_ptr and out_ptr (out_ptr at least as long), "
                        "one length per row");
        goto done;
    }
    const int64_t *p = (const int64_t *)ptr.view.buf;
    int64_t *o = (int64_t *)out.view.buf;
    Py_ssize_t total_vals = len_of(&col[2 * k]);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    /* the old pointer: from 0, non-decreasing, within every old column (a branch-free
     * pass the compiler vectorizes) */
    int down = p[0] != 0;
    for (Py_ssize_t r = 0; r < n_old; r++) down |= p[r + 1] < p[r];
    bad = down;
    for (Py_ssize_t c = 0; c < k && !bad; c++)
        if (p[n_old] > len_of(&col[c]) || len_of(&col[2 * k + c]) != total_vals) bad = 1;
    /* the new pointer, stretch by stretch between the replaced rows (rows sorted, distinct,
     * below n_new; lengths >= 0): old rows shifted, appended rows empty unless replaced */
    int64_t last = -1, sum = 0, shift = 0, cur = 0;
    Py_ssize_t next = 0; /* the first entry of o not written yet */
    for (Py_ssize_t j = 0; j < m && !bad; j++) {
        int64_t x = at(&rows, j), size = at(&len, j);
        if (x <= last || x >= n_new || size < 0 || size > INT64_MAX / 4 - sum) {
            bad = 1;
            break;
        }
        last = x, sum += size;
        if (x < n_old) {
            for (Py_ssize_t r = next; r <= x; r++) o[r] = p[r] + shift;
            shift += size - (p[x + 1] - p[x]);
            next = x + 1;
        } else {
            if (next <= n_old) {
                for (Py_ssize_t r = next; r <= n_old; r++) o[r] = p[r] + shift;
                cur = o[n_old], next = n_old + 1;
            }
            for (Py_ssize_t r = next; r <= x; r++) o[r] = cur;
            cur += size;
            o[x + 1] = cur;
            next = x + 2;
        }
    }
    if (!bad) {
        if (next <= n_old) {
            for (Py_ssize_t r = next; r <= n_old; r++) o[r] = p[r] + shift;
            cur = o[n_old], next = n_old + 1;
        }
        for (Py_ssize_t r = next; r <= n_new; r++) o[r] = cur;
        if (sum != total_vals) bad = 1;
    }
    for (Py_ssize_t c = 0; c < k && !bad; c++)
        if (len_of(&col[k + c]) != o[n_new]) bad = 1;
    /* the entries: old stretches between replaced rows, then each replaced row's values */
    if (!bad) {
        int64_t co = 0, cn = 0, cv = 0; /* cursors: old entries, new entries, values */
        int flushed = 0;
        for (Py_ssize_t j = 0; j <= m; j++) {
            int64_t row = j < m ? at(&rows, j) : n_new;
            if (!flushed) {
                int64_t upto = row < n_old ? p[row] : p[n_old];
                for (Py_ssize_t c = 0; c < k && upto > co; c++) {
                    Py_ssize_t item = col[c].view.itemsize;
                    memmove((char *)col[k + c].view.buf + cn * item,
                           (const char *)col[c].view.buf + co * item, (size_t)((upto - co) * item));
                }
                cn += upto - co, co = upto;
                if (row >= n_old) flushed = 1;
            }
            if (j == m) break;
            int64_t lo = o[row], n = o[row + 1] - o[row];
            for (Py_ssize_t c = 0; c < k && n; c++) {
                Py_ssize_t item = col[c].view.itemsize;
                memmove((char *)col[k + c].view.buf + lo * item,
                       (const char *)col[2 * k + c].view.buf + cv * item, (size_t)(n * item));
            }
            cv += n;
            if (row < n_old) co = p[row + 1], cn = o[row + 1];
        }
    }
    Py_END_ALLOW_THREADS
    if (bad)
        PyErr_SetString(PyExc_ValueError,
                        "splice: row_ptr not non-decreasing from 0 within the old columns, rows "
                        "out of order or range, or lengths not matching the arrays");
    else
        result = Py_NewRef(Py_None);
done:
    release_all(arrays, n_args);
    return result;
}

/* -------------------------------------------------------------------------- estimate */

/* One COO part (a Counts' observations or pseudo-counts): row, successor and value arrays
 * (values int32/int64 counts, or float64 pseudo-counts when `real`). */
typedef struct {
    const Buf *row, *succ, *val;
    int real;
} Part;

static inline double value_at(const Part *p, Py_ssize_t k) {
    return p->real ? ((const double *)p->val->view.buf)[k] : (double)at(p->val, k);
}

/* numpy's searchsorted on a sorted int array: the first position whose item is >= x
 * (`right`: > x). */
static Py_ssize_t bound(const Buf *a, int64_t x, int right) {
    Py_ssize_t lo = 0, hi = len_of(a);
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        int64_t v = at(a, mid);
        if (v < x || (right && v == x))
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* The segment [lo, hi) of each of the sorted `rows` in the row array `a` (written to
 * seg[4 * i + off], seg[4 * i + off + 1]): binary searches for few rows, else one pass over
 * `a` (sequential: many binary searches over a cold array cost more).  -3: the pass met `a`
 * out of order (the caller declines). */
static int locate(const Buf *a, const int64_t *rows, Py_ssize_t m, int64_t *seg, int off) {
    Py_ssize_t n = len_of(a);
    if (m <= n / 32) {
        for (Py_ssize_t i = 0; i < m; i++)
            seg[4 * i + off] = bound(a, rows[i], 0), seg[4 * i + off + 1] = bound(a, rows[i], 1);
        return 1;
    }
    Py_ssize_t k = 0;
    int64_t last = INT64_MIN;
    for (Py_ssize_t i = 0; i < m; i++) {
        for (; k < n; k++) {
            int64_t v = at(a, k);
            if (v < last) return -3;
            last = v;
            if (v >= rows[i]) break;
        }
        seg[4 * i + off] = k;
        for (; k < n && at(a, k) == rows[i]; k++) {}
        seg[4 * i + off + 1] = k;
    }
    return 1;
}

static int same_bytes(const Buf *a, Py_ssize_t i, const Buf *b, Py_ssize_t j, Py_ssize_t n) {
    Py_ssize_t item = a->view.itemsize;
    return !n || memcmp((const char *)a->view.buf + i * item, (const char *)b->view.buf + j * item,
                        (size_t)(n * item)) == 0;
}

/* mdp/estimate_rows._same_outside for one part: the segments of `rows` in the old and new
 * row arrays (written to seg: lo_old, hi_old, lo_new, hi_new per row), checked as there.
 * 1: the new entries equal the old ones outside the segments and each new segment holds its
 * row only; 0: not; -3: arrays of other item sizes (the caller declines). */
static int part_outside(const Part *o, const Part *n, const int64_t *rows, Py_ssize_t m,
                        int64_t *seg, int check) {
    const Buf *arr_o[3] = {o->row, o->succ, o->val}, *arr_n[3] = {n->row, n->succ, n->val};
    for (int c = 0; c < 3; c++)
        if (arr_o[c]->view.itemsize != arr_n[c]->view.itemsize) return -3;
    Py_ssize_t len_o = len_of(o->row), len_n = len_of(n->row);
    if (len_of(o->succ) != len_o || len_of(o->val) != len_o || len_of(n->succ) != len_n ||
        len_of(n->val) != len_n)
        return -3;
    if (locate(n->row, rows, m, seg, 2) != 1 || (check && locate(o->row, rows, m, seg, 0) != 1))
        return -3;
    if (!check) { /* recorded equal outside the rows: each new segment checked only */
        for (Py_ssize_t i = 0; i < m; i++) {
            const int64_t *s = seg + 4 * i;
            if (s[3] < s[2] || (i && s[2] < s[-1])) return 0;
            for (int64_t k = s[2]; k < s[3]; k++)
                if (at(n->row, k) != rows[i]) return 0;
        }
        return 1;
    }
    int64_t end_o = 0, end_n = 0;
    for (Py_ssize_t i = 0; i <= m; i++) { /* stretch i: from segment i - 1 to segment i */
        int64_t start_o = i < m ? seg[4 * i] : len_o, start_n = i < m ? seg[4 * i + 2] : len_n;
        if (start_n < end_n || start_o < end_o || start_n - end_n != start_o - end_o) return 0;
        if (i < m && (seg[4 * i + 3] < seg[4 * i + 2] || seg[4 * i + 1] < seg[4 * i])) return 0;
        for (int c = 0; c < 3; c++)
            if (arr_o[c]->view.buf != arr_n[c]->view.buf || end_o != end_n)
                if (!same_bytes(arr_o[c], end_o, arr_n[c], end_n, start_o - end_o)) return 0;
        if (i < m) {
            for (int64_t k = seg[4 * i + 2]; k < seg[4 * i + 3]; k++)
                if (at(n->row, k) != rows[i]) return 0;
            end_o = seg[4 * i + 1], end_n = seg[4 * i + 3];
        }
    }
    return 1;
}

/* Whether the successors of part p in [lo, hi) increase strictly and lie in [0, n_s). */
static int ordered(const Part *p, int64_t lo, int64_t hi, int64_t n_s) {
    int64_t last = -1;
    for (int64_t k = lo; k < hi; k++) {
        int64_t s = at(p->succ, k);
        if (s <= last || s >= n_s || s > INT32_MAX) return 0;
        last = s;
    }
    return 1;
}

/* The estimate of every row (mdp/estimate_rows): per row its observations and pseudo-counts
 * merged by successor (a pair in both: count + pseudo-count, in that order), zeros dropped,
 * divided by the row's sum (added in successor order); without pseudo-counts (p NULL) the
 * observations as they are.  -3: a segment not strictly ordered or out of range (the caller
 * declines). */
static int merge_rows(const Part *c, const Part *p, Py_ssize_t m, const int64_t *seg_c,
                      const int64_t *seg_p, int64_t n_s, int64_t *lengths, int32_t *succ,
                      double *prob, uint8_t *known) {
    Py_ssize_t out = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t a = seg_c[4 * i + 2], a_end = seg_c[4 * i + 3];
        int64_t b = p ? seg_p[4 * i + 2] : 0, b_end = p ? seg_p[4 * i + 3] : 0;
        Py_ssize_t first = out;
        double total = 0.0;
        if (!p) { /* observations only: the entries as they are (zeros kept, as numpy) */
            for (; a < a_end; a++, out++) {
                int64_t s = at(c->succ, a);
                if (s < 0 || s > INT32_MAX) return -3;
                succ[out] = (int32_t)s, prob[out] = value_at(c, a), total += prob[out];
            }
        } else if (!ordered(c, a, a_end, n_s) || !ordered(p, b, b_end, n_s)) {
            return -3;
        }
        while (a < a_end || b < b_end) {
            int64_t sa = a < a_end ? at(c->succ, a) : INT64_MAX;
            int64_t sb = b < b_end ? at(p->succ, b) : INT64_MAX;
            double v;
            int64_t s;
            if (sa < sb) {
                s = sa, v = value_at(c, a++);
            } else if (sb < sa) {
                s = sb, v = value_at(p, b++);
            } else {
                s = sa, v = value_at(c, a++);
                v += value_at(p, b++);
            }
            if (v != 0.0) {
                succ[out] = (int32_t)s, prob[out] = v, total += v;
                out++;
            }
        }
        for (Py_ssize_t k = first; k < out; k++) prob[k] /= total;
        lengths[i] = out - first;
        known[i] = total > 0.0;
    }
    return (int)(out >= 0);
}

static const char estimate_doc[] =
    "estimate(rows, n_states, old, new, old_prior, new_prior, check)\n"
    "    -> (lengths, succ, prob, known) | None\n\n"
    "mdp/estimate_rows.estimate_rows' counts check and new rows in one call.  `old`, `new`,\n"
    "`old_prior`, `new_prior` are (row, successor, value) triples of COO arrays (counts: int\n"
    "values; pseudo-counts: float64; the prior pair may be None, None).  Checks, as\n"
    "_same_outside, that each new part equals the old one outside the segments of `rows`\n"
    "(sorted, distinct; the old rows sorted) bytewise and that each new segment holds its row\n"
    "only; then, per row, merges observations and pseudo-counts by successor (count +\n"
    "pseudo-count), drops zeros and normalizes (without the prior pair: the observations as\n"
    "they are, normalized).  Returns the rows' lengths (int64 bytes), successors (int32),\n"
    "probabilities (float64) and known flags (uint8); None if the parts differ outside the\n"
    "rows, a merged segment's successors do not increase strictly within [0, n_states), or\n"
    "item sizes differ (the numpy path decides then).  check=0: the parts are known to be\n"
    "equal outside the rows (mdp/counts_lineage.py): only each new segment is located and\n"
    "checked to hold its row.";

static PyObject *estimate(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o_rows, *t[4];
    Py_ssize_t n_s, check;
    if (!PyArg_ParseTuple(args, "OnOOOOn", &o_rows, &n_s, &t[0], &t[1], &t[2], &t[3], &check))
        return NULL;
    Buf rows = {0}, b[12] = {{{0}}};
    int n_parts = t[2] == Py_None && t[3] == Py_None ? 2 : 4;
    const char *names[3] = {"row", "succ", "value"};
    PyObject *result = NULL;
    int64_t *seg = NULL, *lengths = NULL;
    int32_t *succ = NULL;
    double *prob = NULL;
    uint8_t *known = NULL;
    Arg arrays[13] = {{o_rows, &rows, 'i', 0, "rows"}};
    for (int k = 0; k < n_parts; k++) {
        if (!PyTuple_Check(t[k]) || PyTuple_GET_SIZE(t[k]) != 3) {
            PyErr_SetString(PyExc_TypeError, "estimate: expected (row, successor, value) triples");
            goto done;
        }
        for (int c = 0; c < 3; c++)
            arrays[1 + 3 * k + c] = (Arg){PyTuple_GET_ITEM(t[k], c), &b[3 * k + c],
                                          c == 2 && k >= 2 ? 'd' : 'i', 0, names[c]};
    }
    if (get_all(arrays, 1 + 3 * (size_t)n_parts)) goto done;
    Py_ssize_t m = len_of(&rows);
    if (n_s < 0 || m > PY_SSIZE_T_MAX / 64) {
        PyErr_SetString(PyExc_ValueError, "estimate: bad n_states or too many rows");
        goto done;
    }
    Part parts[4];
    for (int k = 0; k < n_parts; k++)
        parts[k] = (Part){&b[3 * k], &b[3 * k + 1], &b[3 * k + 2], k >= 2};
    int64_t *row_list = malloc((size_t)(m ? m : 1) * sizeof(int64_t));
    seg = malloc((size_t)(m ? m : 1) * 8 * sizeof(int64_t));
    lengths = malloc((size_t)(m ? m : 1) * sizeof(int64_t));
    known = malloc((size_t)(m ? m : 1));
    if (!row_list || !seg || !lengths || !known) {
        free(row_list);
        PyErr_NoMemory();
        goto done;
    }
    int rc = 1;
    Py_ssize_t room = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m && rc == 1; i++) {
        row_list[i] = at(&rows, i);
        if (i && row_list[i] <= row_list[i - 1]) rc = -1;
    }
    for (int k = 0; k < n_parts && rc == 1; k += 2)
        rc = part_outside(&parts[k], &parts[k + 1], row_list, m, seg + 4 * m * (k / 2),
                          check != 0);
    for (Py_ssize_t i = 0; i < m && rc == 1; i++)
        for (int k = 0; k < n_parts / 2; k++)
            room += seg[4 * m * k + 4 * i + 3] - seg[4 * m * k + 4 * i + 2];
    Py_END_ALLOW_THREADS
    free(row_list);
    if (rc == -1) {
        PyErr_SetString(PyExc_ValueError, "estimate: rows not sorted and distinct");
        goto done;
    }
    if (rc != 1) {
        result = Py_NewRef(Py_None);
        goto done;
    }
    succ = malloc((size_t)(room ? room : 1) * sizeof(int32_t));
    prob = malloc((size_t)(room ? room : 1) * sizeof(double));
    if (!succ || !prob) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    rc = merge_rows(&parts[1], n_parts == 4 ? &parts[3] : NULL, m, seg, seg + 4 * m, n_s,
                    lengths, succ, prob, known);
    Py_END_ALLOW_THREADS
    if (rc != 1) {
        result = Py_NewRef(Py_None);
        goto done;
    }
    Py_ssize_t total = 0;
    for (Py_ssize_t i = 0; i < m; i++) total += lengths[i];
    result = Py_BuildValue(
        "(y#y#y#y#)", (const char *)lengths, (Py_ssize_t)(m * sizeof(int64_t)), (const char *)succ,
        (Py_ssize_t)(total * sizeof(int32_t)), (const char *)prob,
        (Py_ssize_t)(total * sizeof(double)), (const char *)known, m);
done:
    free(seg), free(lengths), free(succ), free(prob), free(known);
    release(&rows);
    for (int k = 0; k < 12; k++) release(&b[k]);  /* (held or not: arrays may be cut short) */
    return result;
}

static const char differing_doc[] =
    "differing(rows, row_ptr, succ, prob, known, lengths, new_succ, new_prob, new_known)\n"
    "    -> bytes\n\n"
    "Per row of `rows` (sorted, distinct) whether its new data -- `lengths` entries each\n"
    "(int64), concatenated in row order in `new_succ` (int32/int64) and `new_prob` (float64),\n"
    "known flag `new_known` (bool) -- differ from the row of the CSR (row_ptr int64, succ,\n"
    "prob float64, known bool): in length, known flag, a successor or a probability's bits;\n"
    "rows past the CSR's end differ.  One uint8 flag per row (mdp/estimate_rows._differing).\n"
    "ValueError for inconsistent sizes or rows out of order.";

static PyObject *differing(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[9];
    if (!PyArg_ParseTuple(args, "OOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8]))
        return NULL;
    Buf rows = {0}, ptr = {0}, succ = {0}, prob = {0}, known = {0}, len = {0}, nsucc = {0};
    Buf nprob = {0}, nknown = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o[0], &rows, 'i', 0, "rows"},        {o[1], &ptr, 'i', 0, "row_ptr"},
        {o[2], &succ, 'i', 0, "succ"},        {o[3], &prob, 'd', 0, "prob"},
        {o[4], &known, 'b', 0, "known"},      {o[5], &len, 'i', 0, "lengths"},
        {o[6], &nsucc, 'i', 0, "new_succ"},   {o[7], &nprob, 'd', 0, "new_prob"},
        {o[8], &nknown, 'b', 0, "new_known"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t m = len_of(&rows), n_rows = len_of(&ptr) - 1, nnz = len_of(&succ);
    if (ptr.view.itemsize != 8 || n_rows < 0 || len_of(&known) != n_rows ||
        len_of(&prob) != nnz || len_of(&len) != m || len_of(&nknown) != m ||
        len_of(&nprob) != len_of(&nsucc)) {
        PyErr_SetString(PyExc_ValueError, "differing: inconsistent array sizes");
        goto done;
    }
    PyObject *flags = PyBytes_FromStringAndSize(NULL, m);
    if (!flags) goto done;
    uint8_t *out = (uint8_t *)PyBytes_AS_STRING(flags);
    const int64_t *p = (const int64_t *)ptr.view.buf;
    const double *pr = (const double *)prob.view.buf, *npr = (const double *)nprob.view.buf;
    const uint8_t *kn = (const uint8_t *)known.view.buf, *nkn = (const uint8_t *)nknown.view.buf;
    Py_ssize_t total = len_of(&nsucc), k = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    int64_t last = -1;
    for (Py_ssize_t i = 0; i < m && !bad; i++) {
        int64_t r = at(&rows, i), n = at(&len, i);
        if (r <= last || n < 0 || n > total - k) {
            bad = 1;
            break;
        }
        last = r;
        int d = 1;
        if (r < n_rows) {
            int64_t lo = p[r], hi = p[r + 1];
            if (lo < 0 || hi < lo || hi > nnz) {
                bad = 1;
                break;
            }
            d = hi - lo != n || (kn[r] != 0) != (nkn[i] != 0);
            for (int64_t e = 0; !d && e < n; e++)
                d = at(&succ, lo + e) != at(&nsucc, k + e) ||
                    memcmp(pr + lo + e, npr + k + e, sizeof(double)) != 0;
        }
        out[i] = (uint8_t)d;
        k += n;
    }
    if (k != total) bad = 1;
    Py_END_ALLOW_THREADS
    if (bad) {
        Py_DECREF(flags);
        PyErr_SetString(PyExc_ValueError, "differing: rows out of order or lengths out of range");
    } else {
        result = flags;
    }
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ---------------------------------------------------------------- forward marks / region */

/* The entries [lo, hi) of row r of a CSR (row_ptr int64 over n_rows rows, nnz entries):
 * 0, or -1 when the pointer pair is out of order or outside the entry array. */
static inline int row_span(const int64_t *ptr, int64_t r, Py_ssize_t nnz, int64_t *lo,
                           int64_t *hi) {
    *lo = ptr[r], *hi = ptr[r + 1];
    return (*lo < 0 || *hi < *lo || *hi > nnz) ? -1 : 0;
}

static const char forward_marks_doc[] =
    "forward_marks(row_ptr, succ, n_actions, mark, steps) -> int\n\n"
    "solve/warm.forward_closure in one call: marks (in place, `mark` bool[n], n = len(row_ptr)\n"
    "- 1 over n_actions) every state reachable from the marked ones in at most `steps`\n"
    "transitions over every row of the product's CSR (row_ptr int64, succ int32/int64), level\n"
    "by level.  Returns how many states are marked then.  ValueError (mark may be partly\n"
    "written) for inconsistent sizes, a row's pointer pair out of order or outside succ, or a\n"
    "successor outside [0, n).";

static PyObject *forward_marks(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[2], *o_mark;
    Py_ssize_t n_a, steps;
    if (!PyArg_ParseTuple(args, "OOnOn", &o[0], &o[1], &n_a, &o_mark, &steps)) return NULL;
    Buf ptr = {0}, succ = {0}, mark = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},
        {o[1], &succ, 'i', 0, "succ"},
        {o_mark, &mark, 'b', 1, "mark"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n_rows = len_of(&ptr) - 1, nnz = len_of(&succ), n = len_of(&mark);
    if (ptr.view.itemsize != 8 || n_a < 1 || n_rows < 0 || n > PY_SSIZE_T_MAX / n_a ||
        n * n_a != n_rows || steps < 0) {
        PyErr_SetString(PyExc_ValueError, "forward_marks: inconsistent array sizes");
        goto done;
    }
    int64_t *queue = malloc((size_t)(n ? n : 1) * sizeof(int64_t));
    if (!queue) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *p = (const int64_t *)ptr.view.buf;
    uint8_t *m = (uint8_t *)mark.view.buf;
    Py_ssize_t size = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t s = 0; s < n; s++)
        if (m[s]) queue[size++] = s;
    Py_ssize_t level = 0;
    for (Py_ssize_t d = 0; d < steps && level < size && !bad; d++) {
        Py_ssize_t end = size;
        for (Py_ssize_t i = level; i < end && !bad; i++) {
            for (int64_t r = queue[i] * n_a, stop = r + n_a; r < stop && !bad; r++) {
                int64_t lo, hi;
                if (row_span(p, r, nnz, &lo, &hi)) {
                    bad = 1;
                    break;
                }
                for (int64_t e = lo; e < hi; e++) {
                    int64_t t = at(&succ, e);
                    if (t < 0 || t >= n) {
                        bad = 1;
                        break;
                    }
                    if (!m[t]) m[t] = 1, queue[size++] = t;
                }
            }
        }
        level = end;
    }
    Py_END_ALLOW_THREADS
    free(queue);
    if (bad)
        PyErr_SetString(PyExc_ValueError,
                        "forward_marks: a row's entries or a successor out of range");
    else
        result = PyLong_FromSsize_t(size);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char region_fixpoint_doc[] =
    "region_fixpoint(row_ptr, succ, rev_ptr, rev_rows, n_actions, region, check) -> int\n\n"
    "solve/region_update.update_region's removal loop in one call: from the states `check`\n"
    "(int32/int64), removes from `region` (bool[n], in place) every state that has no\n"
    "enabled action (a non-empty row of the product's CSR row_ptr int64 / succ) whose\n"
    "successors all lie in `region`, and re-checks the predecessors still in `region` of each\n"
    "removed state (rev_ptr int64[n + 1] / rev_rows: predecessor product rows, row //\n"
    "n_actions the state), until none fails: the same greatest fixpoint as the numpy rounds.\n"
    "Returns how many states were removed.  ValueError (region may be partly written) for\n"
    "inconsistent sizes or any pointer pair, successor, predecessor row or checked state out\n"
    "of range.";

/* Whether state s keeps an enabled action into the region: 1 yes, 0 no, -1 out of range. */
static int keeps(const int64_t *p, const Buf *succ, Py_ssize_t nnz, Py_ssize_t n_a,
                 const uint8_t *region, Py_ssize_t n, int64_t s) {
    for (int64_t r = s * n_a, stop = r + n_a; r < stop; r++) {
        int64_t lo, hi;
        if (row_span(p, r, nnz, &lo, &hi)) return -1;
        if (lo == hi) continue;
        int all = 1;
        for (int64_t e = lo; e < hi; e++) {
            int64_t t = at(succ, e);
            if (t < 0 || t >= n) return -1;
            if (!region[t]) {
                all = 0;
                break;
            }
        }
        if (all) return 1;
    }
    return 0;
}

static PyObject *region_fixpoint(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[4], *o_region, *o_check;
    Py_ssize_t n_a;
    if (!PyArg_ParseTuple(args, "OOOOnOO", &o[0], &o[1], &o[2], &o[3], &n_a, &o_region,
                          &o_check))
        return NULL;
    Buf ptr = {0}, succ = {0}, rptr = {0}, rrows = {0}, region = {0}, check = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},      {o[1], &succ, 'i', 0, "succ"},
        {o[2], &rptr, 'i', 0, "rev_ptr"},     {o[3], &rrows, 'i', 0, "rev_rows"},
        {o_region, &region, 'b', 1, "region"}, {o_check, &check, 'i', 0, "check"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&region), n_rows = len_of(&ptr) - 1, nnz = len_of(&succ);
    Py_ssize_t n_rev = len_of(&rrows), m = len_of(&check);
    if (ptr.view.itemsize != 8 || rptr.view.itemsize != 8 || n_a < 1 || n_rows < 0 ||
        n > PY_SSIZE_T_MAX / n_a || n * n_a != n_rows || len_of(&rptr) != n + 1) {
        PyErr_SetString(PyExc_ValueError, "region_fixpoint: inconsistent array sizes");
        goto done;
    }
    /* a state is queued at most once per removal of a successor: a growable stack */
    size_t cap = (size_t)(m > 64 ? m : 64);
    int64_t *stack = malloc(cap * sizeof(int64_t));
    if (!stack) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *p = (const int64_t *)ptr.view.buf, *rp = (const int64_t *)rptr.view.buf;
    uint8_t *w = (uint8_t *)region.view.buf;
    Py_ssize_t removed = 0;
    size_t top = 0;
    int bad = 0, oom = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t s = at(&check, i);
        if (s < 0 || s >= n) {
            bad = 1;
            break;
        }
        stack[top++] = s;
    }
    while (top && !bad && !oom) {
        int64_t s = stack[--top];
        if (!w[s]) continue;
        int k = keeps(p, &succ, nnz, n_a, w, n, s);
        if (k < 0) {
            bad = 1;
            break;
        }
        if (k) continue;
        w[s] = 0;
        removed++;
        int64_t lo, hi;
        if (row_span(rp, s, n_rev, &lo, &hi)) {
            bad = 1;
            break;
        }
        for (int64_t e = lo; e < hi; e++) {
            int64_t row = at(&rrows, e);
            if (row < 0 || row >= n_rows) {
                bad = 1;
                break;
            }
            int64_t u = row / n_a;
            if (!w[u]) continue;
            if (top == cap) {
                int64_t *more = realloc(stack, 2 * cap * sizeof(int64_t));
                if (!more) {
                    oom = 1;
                    break;
                }
                stack = more, cap *= 2;
            }
            stack[top++] = u;
        }
    }
    Py_END_ALLOW_THREADS
    free(stack);
    if (oom)
        PyErr_NoMemory();
    else if (bad)
        PyErr_SetString(PyExc_ValueError,
                        "region_fixpoint: a pointer pair, successor, predecessor row or checked "
                        "state out of range");
    else
        result = PyLong_FromSsize_t(removed);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char warm_sweeps_doc[] =
    "warm_sweeps(row_ptr, succ, prob, n_actions, upd, values, steps, states, q) -> int\n\n"
    "solve/warm.warm_safety_values' restricted sweeps and final backup in one call: up to\n"
    "`steps` Jacobi sweeps `values[upd] = max over actions of P values` (each product row's\n"
    "products summed in entry order from 0.0, as rows.rows_matvec), stopping at a fixpoint\n"
    "(a sweep that changes no value); then q[j * n_actions + a] = the row sum of state\n"
    "states[j]'s action a on the final values.  CSR row_ptr int64 (n * n_actions + 1), succ\n"
    "int32/int64, prob float64; `values` float64[n] (in place), upd / states int32/int64 in\n"
    "[0, n), q float64 writable of len(states) * n_actions; steps an int (< 2^31: the\n"
    "caller sweeps longer horizons by numpy).  Returns the sweeps run.\n"
    "ValueError (values may be partly written) for inconsistent sizes, a state out of range,\n"
    "a row's pointer pair out of order or outside succ, or a successor outside [0, n).";

/* The sum of row r's products prob * values[succ] in entry order from 0.0; -1 in *bad when
 * the row or a successor is out of range. */
static inline double row_sum(const int64_t *p, const Buf *succ, const double *pr,
                             Py_ssize_t nnz, const double *v, Py_ssize_t n, int64_t r, int *bad) {
    int64_t lo, hi;
    if (row_span(p, r, nnz, &lo, &hi)) {
        *bad = 1;
        return 0.0;
    }
    double sum = 0.0;
    for (int64_t e = lo; e < hi; e++) {
        int64_t t = at(succ, e);
        if (t < 0 || t >= n) {
            *bad = 1;
            return 0.0;
        }
        sum += pr[e] * v[t];
    }
    return sum;
}

static PyObject *warm_sweeps(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[3], *o_upd, *o_values, *o_states, *o_q;
    Py_ssize_t n_a;
    int steps; /* (an int: at most 2^31 - 1 sweeps per call) */
    if (!PyArg_ParseTuple(args, "OOOnOOiOO", &o[0], &o[1], &o[2], &n_a, &o_upd, &o_values,
                          &steps, &o_states, &o_q))
        return NULL;
    Buf ptr = {0}, succ = {0}, prob = {0}, upd = {0}, values = {0}, states = {0}, q = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},        {o[1], &succ, 'i', 0, "succ"},
        {o[2], &prob, 'd', 0, "prob"},          {o_upd, &upd, 'i', 0, "upd"},
        {o_values, &values, 'd', 1, "values"},  {o_states, &states, 'i', 0, "states"},
        {o_q, &q, 'd', 1, "q"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&values), n_rows = len_of(&ptr) - 1, nnz = len_of(&succ);
    Py_ssize_t m = len_of(&upd), k = len_of(&states);
    if (ptr.view.itemsize != 8 || n_a < 1 || n_rows < 0 || n > PY_SSIZE_T_MAX / n_a ||
        n * n_a != n_rows || len_of(&prob) != nnz || steps < 0 || k > PY_SSIZE_T_MAX / n_a ||
        len_of(&q) != k * n_a) {
        PyErr_SetString(PyExc_ValueError, "warm_sweeps: inconsistent array sizes");
        goto done;
    }
    double *next = malloc((size_t)(m ? m : 1) * sizeof(double));
    if (!next) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *p = (const int64_t *)ptr.view.buf;
    const double *pr = (const double *)prob.view.buf;
    double *v = (double *)values.view.buf, *out = (double *)q.view.buf;
    int bad = 0;
    Py_ssize_t done_steps = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m && !bad; i++)
        if (at(&upd, i) < 0 || at(&upd, i) >= n) bad = 1;
    for (Py_ssize_t j = 0; j < k && !bad; j++)
        if (at(&states, j) < 0 || at(&states, j) >= n) bad = 1;
    for (int d = 0; d < steps && m && !bad; d++) {
        int moved = 0;
        for (Py_ssize_t i = 0; i < m && !bad; i++) {
            int64_t r = at(&upd, i) * n_a;
            double best = row_sum(p, &succ, pr, nnz, v, n, r, &bad);
            for (Py_ssize_t a = 1; a < n_a; a++) {
                double x = row_sum(p, &succ, pr, nnz, v, n, r + a, &bad);
                if (x > best) best = x;
            }
            next[i] = best;
            moved |= best != v[at(&upd, i)];
        }
        if (bad || !moved) break; /* a fixpoint: every later sweep gives the same floats */
        for (Py_ssize_t i = 0; i < m; i++) v[at(&upd, i)] = next[i];
        done_steps++;
    }
    for (Py_ssize_t j = 0; j < k && !bad; j++) {
        int64_t r = at(&states, j) * n_a;
        for (Py_ssize_t a = 0; a < n_a; a++)
            out[j * n_a + a] = row_sum(p, &succ, pr, nnz, v, n, r + a, &bad);
    }
    Py_END_ALLOW_THREADS
    free(next);
    if (bad)
        PyErr_SetString(PyExc_ValueError,
                        "warm_sweeps: a state, a row's entries or a successor out of range");
    else
        result = PyLong_FromSsize_t(done_steps);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------ product update: old rows */

static const char owned_rows_doc[] =
    "owned_rows(rows, n_actions, n_q, sorted_keys, sorted_index, n_states)\n"
    "    -> (product_rows, mdp_rows)\n\n"
    "product_update.update_product's previous product rows built from the changed MDP rows\n"
    "`rows` (sorted, distinct, int32/int64): for each MDP state s of them, in order, the\n"
    "product states of the keys s * n_q .. (s + 1) * n_q - 1 of the previous product\n"
    "(`sorted_keys` ascending, int64, and their product indices `sorted_index`, in\n"
    "[0, n_states)), in key order, and per such state p each action a whose MDP row s *\n"
    "n_actions + a is in `rows`: the product row p * n_actions + a and that MDP row (int64\n"
    "bytes each).  ValueError for rows out of order or range, sizes that differ or a product\n"
    "index out of range (a disordered sorted_keys gives other rows, never a read out of\n"
    "range).";

/* The first position of sorted `keys` (n of them) from `from` on holding a key >= x: a
 * galloping search (the states come in increasing order, so the next range is usually
 * near the last). */
static Py_ssize_t lower_from(const int64_t *keys, Py_ssize_t n, Py_ssize_t from, int64_t x) {
    Py_ssize_t lo = from, step = 1, hi = from;
    while (hi < n && keys[hi] < x) lo = hi + 1, hi += step, step *= 2;
    if (hi > n) hi = n;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (keys[mid] < x)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

static PyObject *owned_rows(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o_rows, *o_keys, *o_index;
    Py_ssize_t n_a, n_q, n_states;
    if (!PyArg_ParseTuple(args, "OnnOOn", &o_rows, &n_a, &n_q, &o_keys, &o_index, &n_states))
        return NULL;
    Buf rows = {0}, keys = {0}, index = {0};
    PyObject *result = NULL;
    int64_t *out = NULL;
    const Arg arrays[] = {
        {o_rows, &rows, 'i', 0, "rows"},
        {o_keys, &keys, 'i', 0, "sorted_keys"},
        {o_index, &index, 'i', 0, "sorted_index"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t m = len_of(&rows), n_keys = len_of(&keys);
    if (keys.view.itemsize != 8 || len_of(&index) != n_keys || n_a < 1 || n_q < 1 ||
        n_states < 0 || n_a > 4096 || n_q > ((int64_t)1 << 31)) {
        PyErr_SetString(PyExc_ValueError, "owned_rows: inconsistent sizes");
        goto done;
    }
    /* at most one product row per changed row and key of its state: m * n_q, and at most
     * every key's rows */
    size_t cap = (size_t)n_keys * (size_t)n_a;
    if ((size_t)m <= cap / (size_t)n_q) cap = (size_t)m * (size_t)n_q;
    out = malloc((cap ? 2 * cap : 1) * sizeof(int64_t));
    if (!out) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *k = (const int64_t *)keys.view.buf;
    const int64_t limit = INT64_MAX / n_q / n_a - 1; /* states below: their keys fit */
    int bad = 0;
    size_t w = 0;
    Py_BEGIN_ALLOW_THREADS
    int64_t last = -1;
    Py_ssize_t from = 0;
    uint8_t present[4096];
    for (Py_ssize_t i = 0; i < m && !bad;) {
        int64_t r = at(&rows, i);
        if (r <= last || r < 0 || r / n_a > limit) {
            bad = 1;
            break;
        }
        int64_t st = r / n_a;
        memset(present, 0, (size_t)n_a);
        Py_ssize_t j = i;
        for (; j < m; j++) { /* the rows of state st: consecutive */
            int64_t x = at(&rows, j);
            if (x / n_a != st) break;
            if (j > i && x <= at(&rows, j - 1)) {
                bad = 1;
                break;
            }
            present[x % n_a] = 1;
        }
        if (bad) break;
        last = at(&rows, j - 1);
        i = j;
        Py_ssize_t lo = lower_from(k, n_keys, from, st * n_q);
        Py_ssize_t hi = lower_from(k, n_keys, lo, (st + 1) * n_q);
        from = hi;
        for (Py_ssize_t e = lo; e < hi && !bad; e++) {
            int64_t p = at(&index, e);
            if (p < 0 || p >= n_states || p > INT64_MAX / n_a - n_a) {
                bad = 1;
                break;
            }
            for (Py_ssize_t a = 0; a < n_a; a++) {
                if (!present[a]) continue;
                if (w >= cap) { /* (a disordered sorted_keys: more keys in range) */
                    bad = 1;
                    break;
                }
                out[w] = p * n_a + a, out[cap + w] = st * n_a + a;
                w++;
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "owned_rows: rows out of order or range, or a product index out of range");
        goto done;
    }
    result = Py_BuildValue("(y#y#)", (const char *)out, (Py_ssize_t)(w * sizeof(int64_t)),
                           (const char *)(out + cap), (Py_ssize_t)(w * sizeof(int64_t)));
done:
    free(out);
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char row_news_doc[] =
    "row_news(row_ptr, succ, rows, new_succ, lengths) -> (kept, fresh)\n\n"
    "product_update's successor checks of rewritten rows in one pass: for each row rows[i] of\n"
    "the previous product's CSR (row_ptr int64, succ) and its new successors (`lengths[i]`\n"
    "of them, concatenated in row order in new_succ), whether every previous successor is\n"
    "still one (`kept`: True when all rows keep theirs) and, per new entry, whether its\n"
    "successor is new to the row (`fresh`: uint8 bytes, one per entry of new_succ).  Pairwise\n"
    "per row (the caller hands over short rows only).  ValueError for inconsistent sizes or a\n"
    "row, pointer pair or length out of range.";

static PyObject *row_news(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "OOOOO", &o[0], &o[1], &o[2], &o[3], &o[4])) return NULL;
    Buf ptr = {0}, succ = {0}, rows = {0}, nsucc = {0}, len = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},    {o[1], &succ, 'i', 0, "succ"},
        {o[2], &rows, 'i', 0, "rows"},      {o[3], &nsucc, 'i', 0, "new_succ"},
        {o[4], &len, 'i', 0, "lengths"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n_rows = len_of(&ptr) - 1, nnz = len_of(&succ), m = len_of(&rows);
    Py_ssize_t total = len_of(&nsucc);
    if (ptr.view.itemsize != 8 || n_rows < 0 || len_of(&len) != m) {
        PyErr_SetString(PyExc_ValueError, "row_news: inconsistent array sizes");
        goto done;
    }
    PyObject *fresh = PyBytes_FromStringAndSize(NULL, total);
    if (!fresh) goto done;
    uint8_t *f = (uint8_t *)PyBytes_AS_STRING(fresh);
    const int64_t *p = (const int64_t *)ptr.view.buf;
    int bad = 0, kept = 1;
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t at_new = 0;
    for (Py_ssize_t i = 0; i < m && !bad; i++) {
        int64_t r = at(&rows, i), n = at(&len, i), lo, hi;
        if (r < 0 || r >= n_rows || n < 0 || n > total - at_new || row_span(p, r, nnz, &lo, &hi)) {
            bad = 1;
            break;
        }
        for (int64_t e = lo; e < hi && kept; e++) { /* every old successor still one */
            int64_t t = at(&succ, e), found = 0;
            for (int64_t x = 0; x < n && !found; x++) found = at(&nsucc, at_new + x) == t;
            kept = (int)found;
        }
        for (int64_t x = 0; x < n; x++) { /* new entries whose successor the row lacked */
            int64_t t = at(&nsucc, at_new + x), found = 0;
            for (int64_t e = lo; e < hi && !found; e++) found = at(&succ, e) == t;
            f[at_new + x] = (uint8_t)!found;
        }
        at_new += n;
    }
    if (!bad && at_new != total) bad = 1;
    Py_END_ALLOW_THREADS
    if (bad) {
        Py_DECREF(fresh);
        PyErr_SetString(PyExc_ValueError,
                        "row_news: a row, its pointer pair or a length out of range");
        goto done;
    }
    result = Py_BuildValue("(ON)", kept ? Py_True : Py_False, fresh);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

static const char reach_after_doc[] =
    "reach_after(row_ptr, succ, n_actions, old_allowed, allowed, old_seen, states, rev_ptr,\n"
    "            rev_rows, starts, added_succ, added_row, seen) -> None\n\n"
    "shield/reach.reachable_after given the added transitions, in one call: writes into\n"
    "`seen` (bool[n], n = len(old_seen)) the product states reachable from `starts` under\n"
    "the rows `allowed` marks (bool[n * n_actions]), from `old_seen` = the set reachable\n"
    "under `old_allowed` before the allowed rows changed at `states` and the transitions\n"
    "(`added_succ`, `added_row`) were added.  At risk: what the successors of the rows of\n"
    "`states` that lost their allowance reach under `old_allowed`; the others of `old_seen`\n"
    "are kept; then searched on under `allowed`, skipping kept states, from the states at\n"
    "risk entered from a kept state by an allowed row (the predecessor rows `rev_ptr`\n"
    "(n + 1) / `rev_rows` of each state, each edge checked in its row), the start states not\n"
    "kept, the kept states of `states` with a newly allowed row and the targets of the added\n"
    "transitions from marked states by allowed rows.  row_ptr int64 (n * n_actions + 1),\n"
    "succ, states, rev_ptr, rev_rows, starts, added_* int32/int64.  Every index is checked\n"
    "(ValueError); no GIL.";

/* reach_after's breadth-first search under `allow` from the states queued in q[head, tail):
 * marks (in `mark`) and queues every unmarked successor; -1 on an index out of range. */
static int bfs_rows(const int64_t *p, Py_ssize_t nnz, const Buf *succ, Py_ssize_t n,
                    int64_t n_a, const uint8_t *allow, uint8_t *mark, int64_t *q,
                    Py_ssize_t head, Py_ssize_t *tail) {
    while (head < *tail) {
        int64_t u = q[head++], lo, hi;
        for (int64_t a = 0; a < n_a; a++) {
            int64_t r = u * n_a + a;
            if (!allow[r]) continue;
            if (row_span(p, r, nnz, &lo, &hi)) return -1;
            for (int64_t e = lo; e < hi; e++) {
                int64_t t = at(succ, e);
                if (t < 0 || t >= n) return -1;
                if (!mark[t]) {
                    mark[t] = 1;
                    q[(*tail)++] = t;
                }
            }
        }
    }
    return 0;
}

/* Whether row r (in range) has an entry t; -1 on a bad pointer pair. */
static int row_has(const int64_t *p, Py_ssize_t nnz, const Buf *succ, int64_t r, int64_t t) {
    int64_t lo, hi;
    if (row_span(p, r, nnz, &lo, &hi)) return -1;
    for (int64_t e = lo; e < hi; e++)
        if (at(succ, e) == t) return 1;
    return 0;
}

static int after_search(const int64_t *p, Py_ssize_t nnz, const Buf *succ, Py_ssize_t n,
                        int64_t n_a, const uint8_t *old_ok, const uint8_t *ok,
                        const uint8_t *old_seen, const Buf *states, const Buf *rptr,
                        const Buf *rrows, const Buf *starts, const Buf *asucc, const Buf *arow,
                        uint8_t *seen, uint8_t *risk, int64_t *q, int64_t *q2) {
    Py_ssize_t m = len_of(states), n_rows = n * n_a, n_pred = len_of(rrows), tail = 0;
    for (Py_ssize_t i = 0; i < m; i++) { /* at risk: the lost rows' successors ... */
        int64_t s = at(states, i), lo, hi;
        if (s < 0 || s >= n) return -1;
        if (!old_seen[s]) continue;
        for (int64_t a = 0; a < n_a; a++) {
            int64_t r = s * n_a + a;
            if (!(old_ok[r] && !ok[r])) continue;
            if (row_span(p, r, nnz, &lo, &hi)) return -1;
            for (int64_t e = lo; e < hi; e++) {
                int64_t t = at(succ, e);
                if (t < 0 || t >= n) return -1;
                if (!risk[t]) {
                    risk[t] = 1;
                    q[tail++] = t;
                }
            }
        }
    }
    /* ... and what they reach under the old rows (q[0, tail) lists every state at risk) */
    if (bfs_rows(p, nnz, succ, n, n_a, old_ok, risk, q, 0, &tail)) return -1;
    for (Py_ssize_t v = 0; v < n; v++) seen[v] = old_seen[v] && !risk[v]; /* kept */
    Py_ssize_t t2 = 0;
    for (Py_ssize_t i = 0; i < tail; i++) { /* at risk, entered from a kept state */
        int64_t v = q[i], lo = at(rptr, v), hi = at(rptr, v + 1);
        if (lo < 0 || hi < lo || hi > n_pred) return -1;
        for (int64_t k = lo; k < hi && !seen[v]; k++) {
            int64_t pr = at(rrows, k);
            if (pr < 0 || pr >= n_rows) return -1;
            if (!ok[pr] || !seen[pr / n_a] || risk[pr / n_a]) continue;
            int has = row_has(p, nnz, succ, pr, v);
            if (has < 0) return -1;
            if (has) {
                seen[v] = 1;
                q2[t2++] = v;
            }
        }
    }
    for (Py_ssize_t i = 0; i < len_of(starts); i++) { /* start states not kept */
        int64_t s = at(starts, i);
        if (s < 0 || s >= n) return -1;
        if (!seen[s]) {
            seen[s] = 1;
            q2[t2++] = s;
        }
    }
    for (Py_ssize_t i = 0; i < m; i++) { /* kept states with a newly allowed row */
        int64_t s = at(states, i);
        if (!seen[s] || risk[s] || !old_seen[s]) continue;
        for (int64_t a = 0; a < n_a; a++) {
            int64_t r = s * n_a + a;
            if (!old_ok[r] && ok[r]) {
                risk[s] = 1; /* (queued once: the flag is free for kept states now) */
                q2[t2++] = s;
                break;
            }
        }
    }
    for (Py_ssize_t i = 0; i < len_of(asucc); i++) { /* added transitions of marked states */
        int64_t t = at(asucc, i), r = at(arow, i);
        if (t < 0 || t >= n || r < 0 || r >= n_rows) return -1;
        if (ok[r] && seen[r / n_a] && !seen[t]) {
            seen[t] = 1;
            q2[t2++] = t;
        }
    }
    return bfs_rows(p, nnz, succ, n, n_a, ok, seen, q2, 0, &t2);
}

static PyObject *reach_after(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[13];
    Py_ssize_t n_a = 0;
    if (!PyArg_ParseTuple(args, "OOnOOOOOOOOOO", &o[0], &o[1], &n_a, &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11]))
        return NULL;
    Buf ptr = {0}, succ = {0}, old_ok = {0}, ok = {0}, old_seen = {0}, states = {0};
    Buf rptr = {0}, rrows = {0}, starts = {0}, asucc = {0}, arow = {0}, seen = {0};
    PyObject *result = NULL;
    const Arg arrays[] = {
        {o[0], &ptr, 'i', 0, "row_ptr"},        {o[1], &succ, 'i', 0, "succ"},
        {o[2], &old_ok, 'b', 0, "old_allowed"}, {o[3], &ok, 'b', 0, "allowed"},
        {o[4], &old_seen, 'b', 0, "old_seen"},  {o[5], &states, 'i', 0, "states"},
        {o[6], &rptr, 'i', 0, "rev_ptr"},       {o[7], &rrows, 'i', 0, "rev_rows"},
        {o[8], &starts, 'i', 0, "starts"},      {o[9], &asucc, 'i', 0, "added_succ"},
        {o[10], &arow, 'i', 0, "added_row"},    {o[11], &seen, 'b', 1, "seen"},
    };
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t n = len_of(&old_seen);
    if (ptr.view.itemsize != 8 || n_a < 1 || n > PY_SSIZE_T_MAX / 8 / (n_a + 2) ||
        len_of(&ptr) != n * n_a + 1 || len_of(&old_ok) != n * n_a || len_of(&ok) != n * n_a ||
        len_of(&seen) != n || len_of(&rptr) != n + 1 || len_of(&asucc) != len_of(&arow)) {
        PyErr_SetString(PyExc_ValueError, "reach_after: inconsistent array sizes");
        goto done;
    }
    Py_ssize_t m = len_of(&states);
    uint8_t *risk = calloc((size_t)n + 1, 1);
    int64_t *q = malloc(((size_t)n + 1) * sizeof(int64_t));
    int64_t *q2 = malloc(((size_t)2 * n + 1) * sizeof(int64_t));
    (void)m;
    if (!risk || !q || !q2) {
        free(risk), free(q), free(q2);
        PyErr_NoMemory();
        goto done;
    }
    int bad;
    Py_BEGIN_ALLOW_THREADS
    bad = after_search((const int64_t *)ptr.view.buf, len_of(&succ), &succ, n, (int64_t)n_a,
                       (const uint8_t *)old_ok.view.buf, (const uint8_t *)ok.view.buf,
                       (const uint8_t *)old_seen.view.buf, &states, &rptr, &rrows, &starts,
                       &asucc, &arow, (uint8_t *)seen.view.buf, risk, q, q2);
    Py_END_ALLOW_THREADS
    free(risk), free(q), free(q2);
    if (bad) {
        PyErr_SetString(PyExc_ValueError,
                        "reach_after: a state, row, successor or pointer pair out of range");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ table_rows */
/* 0 when every item of `b` (int32 or int64) lies in [0, n); else -1 with a ValueError
 * "`name`: a `what` is out of range" (table_rows, decide_rows, key_codes: before writing). */
static int all_below(const Buf *b, int64_t n, const char *name, const char *what) {
    for (Py_ssize_t i = 0; i < len_of(b); i++) {
        int64_t v = at(b, i);
        if (v < 0 || v >= n) {
            PyErr_Format(PyExc_ValueError, "%s: a %s is out of range", name, what);
            return -1;
        }
    }
    return 0;
}

static const char table_rows_doc[] =
    "table_rows(prev_values, q, states, allowed, n_actions, scale, values, keys) -> None\n\n"
    "resynth.table_update's arrays in one call: values (float64[n * n_actions], writable)\n"
    "gets prev_values (float64[n_old * n_actions], n_old <= n) on the first n_old rows, 0\n"
    "past them, and on every row of states (int, each in [0, n)) q's row (float64[n *\n"
    "n_actions]) clipped to [0, 1] and rounded as numpy's round(decimals) does it\n"
    "(rint(x * scale) / scale, scale = 10^decimals); keys (int64[len(states)]) gets each\n"
    "such row's ranked allowed list as ranked_keys gives it (digit r, base n_actions + 1:\n"
    "1 + the action of rank r among the row's allowed ones in allowed, bool[n * n_actions],\n"
    "by rounded value, highest first, ties in action order).  1 <= n_actions <= 8.  A state\n"
    "out of range or mismatched lengths is a ValueError.";

static PyObject *table_rows(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[6];
    Py_ssize_t n_a;
    double scale;
    if (!PyArg_ParseTuple(args, "OOOOndOO", &o[0], &o[1], &o[2], &o[3], &n_a, &scale, &o[4],
                          &o[5]))
        return NULL;
    Buf prev = {0}, q = {0}, states = {0}, ok = {0}, values = {0}, keys = {0};
    Arg arrays[] = {
        {o[0], &prev, 'd', 0, "prev_values"}, {o[1], &q, 'd', 0, "q"},
        {o[2], &states, 'i', 0, "states"},    {o[3], &ok, 'b', 0, "allowed"},
        {o[4], &values, 'd', 1, "values"},    {o[5], &keys, 'i', 1, "keys"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t total = len_of(&q), k = len_of(&states);
    if (n_a < 1 || n_a > 8 || total % n_a || len_of(&prev) % n_a || len_of(&prev) > total ||
        len_of(&ok) != total || len_of(&values) != total || keys.view.itemsize != 8 ||
        len_of(&keys) != k) {
        PyErr_SetString(PyExc_ValueError,
                        "table_rows: expected 1 <= n_actions <= 8, q, allowed and values of "
                        "n * n_actions, prev_values of at most that (whole rows), int64 keys "
                        "of len(states)");
        goto done;
    }
    Py_ssize_t n = total / n_a;
    if (all_below(&states, n, "table_rows", "state")) goto done;
    const double *pv = prev.view.buf, *qv = q.view.buf;
    const unsigned char *okv = ok.view.buf;
    double *out = values.view.buf;
    int64_t *kv = keys.view.buf, weight[9];
    rank_weights(n_a, weight);
    Py_ssize_t n_prev = len_of(&prev);
    Py_BEGIN_ALLOW_THREADS
    memcpy(out, pv, (size_t)n_prev * sizeof(double));
    for (Py_ssize_t i = n_prev; i < total; i++) out[i] = 0.0;
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t s = (Py_ssize_t)at(&states, i);
        const double *src = qv + s * n_a;
        double *row = out + s * n_a;
        const unsigned char *allowed = okv + s * n_a;
        for (Py_ssize_t a = 0; a < n_a; a++) {
            double v = src[a];
            v = v < 0.0 ? 0.0 : v > 1.0 ? 1.0 : v; /* (numpy's clip; NaN stays NaN) */
            row[a] = rint(v * scale) / scale;
        }
        kv[i] = ranked_key(row, allowed, n_a, weight);
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ decide_rows */
static const char decide_rows_doc[] =
    "decide_rows(prev_allowed, prev_fallback, q, states, n_actions, kind, threshold, lam,\n"
    "            tie, allowed, fallback) -> None\n\n"
    "resynth.decide_update for the max-risk (kind 0) and threshold (kind 1) rules in one\n"
    "call: allowed (bool[n * n_actions], writable) and fallback (bool[n], writable) get\n"
    "prev_allowed (bool[n_old * n_actions]) and prev_fallback (bool[n_old], n_old <= n) on\n"
    "the first n_old rows, False past them, and on every row of states (int, each in [0, n))\n"
    "table.decide of q's row (float64[n * n_actions]): kind 0 admits q >= threshold, kind 1\n"
    "q >= lam * max(0, row's max) - tie; a row admitting none is a fallback row, its\n"
    "actions q >= row's max - tie (numpy's max: NaN when the row has one).  A state out of\n"
    "range, another kind or mismatched lengths is a ValueError.";

/* numpy's max of a row, NaN propagated: from 0.0 (`from_zero`: initial=0.0) or its first item. */
static inline double row_max(const double *row, Py_ssize_t n_a, int from_zero) {
    double m = from_zero ? 0.0 : row[0];
    for (Py_ssize_t a = from_zero ? 0 : 1; a < n_a; a++) {
        double v = row[a];
        if (v != v) return v;
        if (v > m) m = v;
    }
    return m;
}

static PyObject *decide_rows(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[7];
    Py_ssize_t n_a;
    int kind;
    double threshold, lam, tie;
    if (!PyArg_ParseTuple(args, "OOOOnidddOO", &o[0], &o[1], &o[2], &o[3], &n_a, &kind,
                          &threshold, &lam, &tie, &o[4], &o[5]))
        return NULL;
    Buf pa = {0}, pf = {0}, q = {0}, states = {0}, al = {0}, fb = {0};
    Arg arrays[] = {
        {o[0], &pa, 'b', 0, "prev_allowed"}, {o[1], &pf, 'b', 0, "prev_fallback"},
        {o[2], &q, 'd', 0, "q"},             {o[3], &states, 'i', 0, "states"},
        {o[4], &al, 'b', 1, "allowed"},      {o[5], &fb, 'b', 1, "fallback"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t total = len_of(&q), k = len_of(&states);
    Py_ssize_t n = n_a > 0 ? total / n_a : 0, n_old = len_of(&pf);
    if (n_a < 1 || total % n_a || (kind != 0 && kind != 1) || n_old > n ||
        len_of(&pa) != n_old * n_a || len_of(&al) != total || len_of(&fb) != n) {
        PyErr_SetString(PyExc_ValueError,
                        "decide_rows: expected n_actions >= 1, kind 0 or 1, q and allowed of n "
                        "* n_actions, fallback of n, prev_fallback of n_old <= n and "
                        "prev_allowed of n_old * n_actions");
        goto done;
    }
    if (all_below(&states, n, "decide_rows", "state")) goto done;
    const double *qv = q.view.buf;
    unsigned char *out = al.view.buf, *fall = fb.view.buf;
    Py_BEGIN_ALLOW_THREADS
    memcpy(out, pa.view.buf, (size_t)(n_old * n_a));
    memset(out + n_old * n_a, 0, (size_t)(total - n_old * n_a));
    memcpy(fall, pf.view.buf, (size_t)n_old);
    memset(fall + n_old, 0, (size_t)(n - n_old));
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t s = (Py_ssize_t)at(&states, i);
        const double *row = qv + s * n_a;
        unsigned char *ok = out + s * n_a;
        double bar = kind == 0 ? threshold : lam * row_max(row, n_a, 1) - tie;
        int any = 0;
        for (Py_ssize_t a = 0; a < n_a; a++) {
            ok[a] = row[a] >= bar;
            any |= ok[a];
        }
        fall[s] = !any;
        if (!any) {
            double best = row_max(row, n_a, 0) - tie;
            for (Py_ssize_t a = 0; a < n_a; a++) ok[a] = row[a] >= best;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ key_codes */
static const char key_codes_doc[] =
    "key_codes(keys, states, code_of, new_keys, pattern_of) -> int\n\n"
    "resynth.table_update's pattern numbers from table_rows' keys in one call: code_of\n"
    "(int64[m], writable) holds each key's pattern number, -1 for a key with none yet; the\n"
    "keys (int64, each in [0, m)) without one get the next numbers in ascending key order\n"
    "(from max(code_of) + 1), listed in new_keys (int64[m], writable; their count returned),\n"
    "and pattern_of (int64, writable) gets at states[i] (int, each in range) the number of\n"
    "keys[i].  A key or state out of range, a code below -1 or mismatched lengths is a\n"
    "ValueError (nothing written).";

static PyObject *key_codes(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "OOOOO", &o[0], &o[1], &o[2], &o[3], &o[4])) return NULL;
    Buf keys = {0}, states = {0}, codes = {0}, fresh = {0}, out = {0};
    Arg arrays[] = {
        {o[0], &keys, 'i', 0, "keys"},         {o[1], &states, 'i', 0, "states"},
        {o[2], &codes, 'i', 1, "code_of"},     {o[3], &fresh, 'i', 1, "new_keys"},
        {o[4], &out, 'i', 1, "pattern_of"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t k = len_of(&keys), m = len_of(&codes), n = len_of(&out);
    if (len_of(&states) != k || len_of(&fresh) != m || keys.view.itemsize != 8 ||
        codes.view.itemsize != 8 || fresh.view.itemsize != 8 || out.view.itemsize != 8) {
        PyErr_SetString(PyExc_ValueError,
                        "key_codes: expected int64 keys of len(states), int64 code_of and "
                        "new_keys of one length, int64 pattern_of");
        goto done;
    }
    const int64_t *kv = keys.view.buf;
    int64_t *cv = codes.view.buf, *nv = fresh.view.buf, *pv = out.view.buf, next = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        if (cv[i] < -1) {
            PyErr_SetString(PyExc_ValueError, "key_codes: a code below -1");
            goto done;
        }
        if (cv[i] >= next) next = cv[i] + 1;
    }
    if (all_below(&keys, m, "key_codes", "key") || all_below(&states, n, "key_codes", "state"))
        goto done;
    Py_ssize_t n_new = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < k; i++)
        if (cv[kv[i]] == -1) cv[kv[i]] = -2; /* (a key without a number: marked) */
    for (Py_ssize_t key = 0; key < m; key++)
        if (cv[key] == -2) {
            cv[key] = next++;
            nv[n_new++] = key;
        }
    for (Py_ssize_t i = 0; i < k; i++) pv[at(&states, i)] = cv[kv[i]];
    Py_END_ALLOW_THREADS
    result = PyLong_FromSsize_t(n_new);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ pattern_changes */
static const char pattern_changes_doc[] =
    "pattern_changes(old_of, new_of, states, set_code) -> (changed, decisions)\n\n"
    "online_diff.table_changes of a re-tabled table in one call: over states (int, each\n"
    "below len(old_of) and len(new_of)) the count of those whose pattern number differs\n"
    "(old_of, new_of: int, the old and new tables' pattern index, numbered alike) and of\n"
    "those whose patterns' set codes (set_code: int, one per pattern) differ.  A state or\n"
    "a pattern number out of range is a ValueError (nothing counted).";

static PyObject *pattern_changes(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[4];
    if (!PyArg_ParseTuple(args, "OOOO", &o[0], &o[1], &o[2], &o[3])) return NULL;
    Buf old_of = {0}, new_of = {0}, states = {0}, codes = {0};
    Arg arrays[] = {
        {o[0], &old_of, 'i', 0, "old_of"}, {o[1], &new_of, 'i', 0, "new_of"},
        {o[2], &states, 'i', 0, "states"}, {o[3], &codes, 'i', 0, "set_code"},
    };
    PyObject *result = NULL;
    if (get_all(arrays, N_ARGS(arrays))) goto done;
    Py_ssize_t k = len_of(&states), m = len_of(&codes);
    int64_t n = len_of(&old_of) < len_of(&new_of) ? len_of(&old_of) : len_of(&new_of);
    if (all_below(&states, n, "pattern_changes", "state")) goto done;
    Py_ssize_t changed = 0, decisions = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t s = (Py_ssize_t)at(&states, i);
        int64_t a = at(&old_of, s), b = at(&new_of, s);
        if (a == b) continue;
        if (a < 0 || a >= m || b < 0 || b >= m) {
            bad = 1;
            break;
        }
        changed++;
        decisions += at(&codes, (Py_ssize_t)a) != at(&codes, (Py_ssize_t)b);
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "pattern_changes: a pattern number is out of range");
        goto done;
    }
    result = Py_BuildValue("(nn)", changed, decisions);
done:
    release_all(arrays, N_ARGS(arrays));
    return result;
}

/* ------------------------------------------------------------------ data_start */
static const char data_start_doc[] =
    "data_start(array) -> int\n\n"
    "The address of the first item of an object with the buffer protocol (a numpy array: its\n"
    "__array_interface__['data'][0], read without building that dict): mdp/appended.py\n"
    "compares views with the buffers it knows by it.  TypeError (or numpy's error) for an\n"
    "object that gives no strided buffer.";

static PyObject *data_start(PyObject *self, PyObject *arg) {
    (void)self;
    Py_buffer view;
    if (PyObject_GetBuffer(arg, &view, PyBUF_STRIDED_RO) < 0) return NULL;
    PyObject *out = PyLong_FromVoidPtr(view.buf);
    PyBuffer_Release(&view);
    return out;
}

static PyMethodDef methods[] = {
    {"grow", grow, METH_VARARGS, grow_doc},
    {"equal_outside", equal_outside, METH_VARARGS, equal_outside_doc},
    {"copy_outside", copy_outside, METH_VARARGS, copy_outside_doc},
    {"splice_ptr", splice_ptr, METH_VARARGS, splice_ptr_doc},
    {"splice", splice, METH_VARARGS, splice_doc},
    {"estimate", estimate, METH_VARARGS, estimate_doc},
    {"differing", differing, METH_VARARGS, differing_doc},
    {"forward_marks", forward_marks, METH_VARARGS, forward_marks_doc},
    {"region_fixpoint", region_fixpoint, METH_VARARGS, region_fixpoint_doc},
    {"warm_sweeps", warm_sweeps, METH_VARARGS, warm_sweeps_doc},
    {"owned_rows", owned_rows, METH_VARARGS, owned_rows_doc},
    {"row_news", row_news, METH_VARARGS, row_news_doc},
    {"reach_after", reach_after, METH_VARARGS, reach_after_doc},
    {"table_rows", table_rows, METH_VARARGS, table_rows_doc},
    {"decide_rows", decide_rows, METH_VARARGS, decide_rows_doc},
    {"key_codes", key_codes, METH_VARARGS, key_codes_doc},
    {"pattern_changes", pattern_changes, METH_VARARGS, pattern_changes_doc},
    {"data_start", data_start, METH_O, data_start_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "ltlshield._growth",
    "Compiled kernels of the incremental re-synthesis (optional; ltlshield/solve/native.py).",
    -1, methods,
};

PyMODINIT_FUNC PyInit__growth(void) { return PyModule_Create(&module); }
