/* Compiled JSON byte kernels of ltlshield's large files (optional; ltlshield/jsonio.py).
 *
 * Optional like ltlshield/_kernels.c: `pip install` builds it when a C compiler is present,
 * ltlshield/jsonio.py: compiled() loads it or gives None, and every caller keeps its
 * pure-Python path (the same results; the tests run both).
 *
 * - `table_end`, `scan_counts`: counts.json's big table `{state: {action: {successor: n}}}`
 *   read straight from the file's bytes (mdp/counts_scan.py is the numpy version of the same
 *   accept-only reader).  They only *accept*: a byte that is not exactly what the reader
 *   expects at its place -- a backslash, a control character in a key, an unknown name, a
 *   duplicate key, an empty object, a count with a sign, a fraction, an exponent, a leading
 *   zero or over 15 digits, a count above the caller's maximum -- returns -1, and the caller
 *   reads the file the general way (which gives the exact message).
 * - `gather`: the concatenation of texts picked by codes from one blob (shield.json's
 *   fixed-vocabulary records, shield/document.py).
 *
 * Only the Python buffer protocol is used (no numpy C API).  Every offset and index is
 * checked before it is used (-1 or ValueError, never a crash); the loops run without the GIL.
 */
#include "_buffers.h"

#include <stdlib.h>
#include <string.h>

#define IS_WS(c) ((c) == ' ' || (c) == '\t' || (c) == '\n' || (c) == '\r')

/* ------------------------------------------------------------------ names (hash table) */

typedef struct {
    uint64_t head; /* the name's first 8 bytes, zero-padded */
    int32_t index; /* -1: empty */
    int32_t len;
} Slot;

typedef struct {
    const uint8_t **ptr; /* each name's UTF-8 bytes */
    Slot *slot;          /* open addressing, linear probing */
    uint64_t mask;
    Py_ssize_t n;
} Names;

static inline uint64_t head_of(const uint8_t *p, Py_ssize_t n) {
    uint64_t w = 0;
    memcpy(&w, p, (size_t)(n < 8 ? n : 8));
    return w;
}

static inline uint64_t hash_of(uint64_t head, const uint8_t *p, Py_ssize_t n) {
    uint64_t h = (head ^ (uint64_t)n) * 0x9E3779B97F4A7C15ull;
    for (Py_ssize_t i = 8; i < n; i += 8) {
        uint64_t w = 0;
        memcpy(&w, p + i, (size_t)(n - i < 8 ? n - i : 8));
        h = (h ^ (h >> 29) ^ w) * 0xFF51AFD7ED558CCDull;
    }
    return h ^ (h >> 32);
}

static void names_free(Names *t) {
    free(t->ptr);
    free(t->slot);
    t->ptr = NULL;
    t->slot = NULL;
}

/* The names of a tuple of str (with the GIL): 0, or -1 when an item is not a str, has no
 * UTF-8 form (a lone surrogate), is empty or repeats another (no exception left set). */
static int names_build(Names *t, PyObject *tuple) {
    memset(t, 0, sizeof(*t));
    if (!PyTuple_Check(tuple)) return -1;
    Py_ssize_t n = PyTuple_GET_SIZE(tuple);
    if (n <= 0 || n >= (Py_ssize_t)1 << 30) return -1;
    uint64_t size = 16;
    while (size < 2 * (uint64_t)n) size <<= 1;
    t->n = n;
    t->mask = size - 1;
    t->ptr = malloc(sizeof(*t->ptr) * (size_t)n);
    t->slot = malloc(sizeof(*t->slot) * (size_t)size);
    if (!t->ptr || !t->slot) goto fail;
    for (uint64_t k = 0; k < size; k++) t->slot[k].index = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *s = PyTuple_GET_ITEM(tuple, i);
        if (!PyUnicode_Check(s)) goto fail;
        Py_ssize_t len;
        const char *u = PyUnicode_AsUTF8AndSize(s, &len);
        if (u == NULL) {
            PyErr_Clear();
            goto fail;
        }
        if (len == 0 || len > INT32_MAX) goto fail;
        const uint8_t *p = (const uint8_t *)u;
        t->ptr[i] = p;
        uint64_t head = head_of(p, len);
        uint64_t k = hash_of(head, p, len) & t->mask;
        while (t->slot[k].index >= 0) {
            const Slot *o = &t->slot[k];
            if (o->head == head && o->len == len && memcmp(t->ptr[o->index], p, (size_t)len) == 0)
                goto fail;
            k = (k + 1) & t->mask;
        }
        t->slot[k].head = head;
        t->slot[k].index = (int32_t)i;
        t->slot[k].len = (int32_t)len;
    }
    return 0;
fail:
    names_free(t);
    return -1;
}

#define RECENT 256 /* names_find's cache of recent finds (4 KiB: stays in L1) */

/* The index of the name equal to p[0:n], or -1.  `recent` (RECENT slots, or NULL) keeps the
 * last find per hash bucket: the successors of a state's actions are mostly the same few
 * names, and the hash table of 10^5 names (4 MB) misses the cache at every probe. */
static inline int64_t names_find(const Names *t, const uint8_t *p, Py_ssize_t n, Slot *recent) {
    uint64_t head = head_of(p, n);
    uint64_t h = hash_of(head, p, n);
    Slot *r = recent ? &recent[(h >> 40) & (RECENT - 1)] : NULL;
    if (r && r->index >= 0 && r->head == head && r->len == n &&
        (n <= 8 || memcmp(t->ptr[r->index] + 8, p + 8, (size_t)(n - 8)) == 0))
        return r->index;
    uint64_t k = h & t->mask;
    for (;;) {
        const Slot *o = &t->slot[k];
        if (o->index < 0) return -1;
        if (o->head == head && o->len == n &&
            (n <= 8 || memcmp(t->ptr[o->index] + 8, p + 8, (size_t)(n - 8)) == 0)) {
            if (r) *r = *o;
            return o->index;
        }
        k = (k + 1) & t->mask;
    }
}

/* ------------------------------------------------------------------ the counts table */

PyDoc_STRVAR(table_end_doc,
"table_end(data, start) -> int\n\n"
"The offset just past the '}' closing the JSON object whose '{' is at data[start] (strings\n"
"skipped by their quotes), or -1: data[start] is not '{', the object does not close, or a\n"
"backslash appears (the quotes would no longer delimit every string).");

static PyObject *table_end(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer data;
    Py_ssize_t start;
    if (!PyArg_ParseTuple(args, "y*n", &data, &start)) return NULL;
    const uint8_t *d = data.buf;
    Py_ssize_t n = data.len, end = -1;
    if (start >= 0 && start < n && d[start] == '{') {
        Py_BEGIN_ALLOW_THREADS
        Py_ssize_t depth = 0, i = start;
        while (i < n) {
            uint8_t c = d[i];
            if (c == '"') {
                const uint8_t *q = memchr(d + i + 1, '"', (size_t)(n - i - 1));
                if (q == NULL) break;
                Py_ssize_t close = q - d;
                if (memchr(d + i + 1, '\\', (size_t)(close - i - 1)) != NULL) break;
                i = close + 1;
                continue;
            }
            if (c == '\\') break;
            if (c == '{') {
                depth++;
            } else if (c == '}') {
                if (--depth == 0) {
                    end = i + 1;
                    break;
                }
            }
            i++;
        }
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&data);
    return PyLong_FromSsize_t(end);
}

typedef struct {
    const uint8_t *d;
    Py_ssize_t n; /* the data's length: nothing at or past it is read */
    Names states, actions;
    int64_t max_count;
    int64_t *row;
    int32_t *succ;
    int64_t *count;
    Py_ssize_t cap;
    int64_t *succ_stamp; /* per state: the (state, action) object it last keyed */
    int64_t *action_stamp; /* per action: the state object it last keyed */
    uint8_t *state_seen;
    Slot recent[RECENT]; /* names_find's cache for the successor keys */
    int64_t last_row, last_succ;
    int ordered; /* so far: (row, succ) strictly increasing, no count 0 */
    Py_ssize_t end; /* after the table's '}' */
} Scan;

static inline Py_ssize_t skip_ws(const Scan *s, Py_ssize_t i) {
    while (i < s->n && IS_WS(s->d[i])) i++;
    return i;
}

/* The key string at i (d[i] must be '"'): its bytes [*ks, *ke), the offset after the closing
 * quote; -1 for a missing quote, a backslash or a control character. */
static inline Py_ssize_t key_at(const Scan *s, Py_ssize_t i, Py_ssize_t *ks, Py_ssize_t *ke) {
    if (i >= s->n || s->d[i] != '"') return -1;
    Py_ssize_t j = i + 1;
    while (j < s->n) {
        uint8_t c = s->d[j];
        if (c == '"') {
            *ks = i + 1;
            *ke = j;
            return j + 1;
        }
        if (c == '\\' || c < 0x20) return -1;
        j++;
    }
    return -1;
}

/* After a key: whitespace, ':', whitespace; the offset of the value (inside the table), or
 * -1. */
static inline Py_ssize_t colon_at(const Scan *s, Py_ssize_t i) {
    i = skip_ws(s, i);
    if (i >= s->n || s->d[i] != ':') return -1;
    i = skip_ws(s, i + 1);
    return i < s->n ? i : -1;
}

/* After a member: whitespace then ',' (1, *next after it and its whitespace) or '}' (0,
 * *next after it); -1 otherwise. */
static inline int member_end(const Scan *s, Py_ssize_t i, Py_ssize_t *next) {
    i = skip_ws(s, i);
    if (i >= s->n) return -1;
    if (s->d[i] == ',') {
        *next = skip_ws(s, i + 1);
        return 1;
    }
    if (s->d[i] == '}') {
        *next = i + 1;
        return 0;
    }
    return -1;
}

/* A count at i: digits only, no leading zero, at most 15, at most max_count; the offset
 * after it (which must not be a digit), or -1. */
static inline Py_ssize_t count_at(const Scan *s, Py_ssize_t i, int64_t *out) {
    Py_ssize_t j = i;
    int64_t v = 0;
    while (j < s->n && s->d[j] >= '0' && s->d[j] <= '9') {
        if (j - i == 15) return -1;
        v = v * 10 + (s->d[j] - '0');
        j++;
    }
    if (j == i || (s->d[i] == '0' && j - i > 1) || v > s->max_count) return -1;
    *out = v;
    return j;
}

/* The successors of one (state, action) object, from its first key at i: the offset after
 * its '}', or -1.  Entries go to the outputs from *k on. */
static Py_ssize_t scan_row(Scan *s, Py_ssize_t i, int64_t row, int64_t serial, Py_ssize_t *k) {
    for (;;) {
        Py_ssize_t ks, ke, next;
        i = key_at(s, i, &ks, &ke);
        if (i < 0) return -1;
        int64_t t = names_find(&s->states, s->d + ks, ke - ks, s->recent);
        if (t < 0 || s->succ_stamp[t] == serial) return -1;
        s->succ_stamp[t] = serial;
        i = colon_at(s, i);
        if (i < 0 || *k >= s->cap) return -1;
        int64_t v;
        i = count_at(s, i, &v);
        if (i < 0) return -1;
        if (row < s->last_row || (row == s->last_row && t <= s->last_succ) || v == 0)
            s->ordered = 0;
        s->last_row = row;
        s->last_succ = t;
        s->row[*k] = row;
        s->succ[*k] = (int32_t)t;
        s->count[*k] = v;
        (*k)++;
        int more = member_end(s, i, &next);
        if (more < 0) return -1;
        i = next;
        if (!more) return i;
    }
}

/* The actions of one state object, from its first key at i: the offset after its '}'. */
static Py_ssize_t scan_state(Scan *s, Py_ssize_t i, int64_t state, int64_t *serial,
                             Py_ssize_t *k) {
    int64_t n_a = s->actions.n;
    for (;;) {
        Py_ssize_t ks, ke, next;
        i = key_at(s, i, &ks, &ke);
        if (i < 0) return -1;
        int64_t a = names_find(&s->actions, s->d + ks, ke - ks, NULL);
        if (a < 0 || s->action_stamp[a] == state) return -1;
        s->action_stamp[a] = state;
        i = colon_at(s, i);
        if (i < 0 || s->d[i] != '{') return -1;
        i = skip_ws(s, i + 1);
        i = scan_row(s, i, state * n_a + a, (*serial)++, k);
        if (i < 0) return -1;
        int more = member_end(s, i, &next);
        if (more < 0) return -1;
        i = next;
        if (!more) return i;
    }
}

/* The whole table from its '{' at i: the number of entries, or -1. */
static Py_ssize_t scan_table(Scan *s, Py_ssize_t i) {
    Py_ssize_t k = 0;
    int64_t serial = 0;
    if (i >= s->n || s->d[i] != '{') return -1;
    i = skip_ws(s, i + 1);
    for (;;) {
        Py_ssize_t ks, ke, next;
        i = key_at(s, i, &ks, &ke);
        if (i < 0) return -1;
        int64_t st = names_find(&s->states, s->d + ks, ke - ks, NULL);
        if (st < 0 || s->state_seen[st]) return -1;
        s->state_seen[st] = 1;
        i = colon_at(s, i);
        if (i < 0 || s->d[i] != '{') return -1;
        i = skip_ws(s, i + 1);
        i = scan_state(s, i, st, &serial, &k);
        if (i < 0) return -1;
        int more = member_end(s, i, &next);
        if (more < 0) return -1;
        i = next;
        if (!more) break;
    }
    s->end = i;
    return k;
}

PyDoc_STRVAR(scan_counts_doc,
"scan_counts(data, start, states, actions, max_count, row, succ, count) -> tuple | None\n\n"
"Reads counts.json's table {state: {action: {successor: n}}} whose '{' is at data[start]\n"
"into row (int64: state * len(actions) + action), succ (int32) and count (int64), in file\n"
"order.  Returns (entries, end, ordered): end just past the table's '}', ordered True when\n"
"the (row, succ) pairs strictly increase and no count is 0 (what canonical_coo would leave\n"
"as it is).  None when the table is not exactly such an object with JSON whitespace between\n"
"tokens, keys that are names of their level (the tuples of str states and actions, compared\n"
"as UTF-8 bytes; no backslash, no control character), no key twice in an object, no empty\n"
"object, and counts of plain digits (no leading zero, at most 15, at most max_count); or\n"
"when the outputs have too few items.");

static PyObject *scan_counts(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer data;
    Py_ssize_t start;
    long long max_count;
    PyObject *states, *actions, *o_row, *o_succ, *o_count;
    if (!PyArg_ParseTuple(args, "y*nOOLOOO", &data, &start, &states, &actions, &max_count,
                          &o_row, &o_succ, &o_count))
        return NULL;
    Buf row = {0}, succ = {0}, count = {0};
    const Arg bufs[] = {{o_row, &row, 'i', 1, "row"}, {o_succ, &succ, 'i', 1, "succ"},
                        {o_count, &count, 'i', 1, "count"}};
    Scan *s = calloc(1, sizeof(Scan));
    Py_ssize_t got = -1;
    if (s == NULL) {
        PyBuffer_Release(&data);
        return PyErr_NoMemory();
    }
    for (int r = 0; r < RECENT; r++) s->recent[r].index = -1;
    if (get_all(bufs, N_ARGS(bufs))) goto done;
    if (row.view.itemsize != 8 || succ.view.itemsize != 4 || count.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError, "row and count: int64, succ: int32");
        goto done;
    }
    if (start < 0 || start >= data.len) goto done;
    if (names_build(&s->states, states) || names_build(&s->actions, actions)) goto done;
    s->d = data.buf;
    s->n = data.len;
    s->max_count = max_count;
    s->row = row.view.buf;
    s->succ = succ.view.buf;
    s->count = count.view.buf;
    s->cap = len_of(&row) < len_of(&succ) ? len_of(&row) : len_of(&succ);
    if (len_of(&count) < s->cap) s->cap = len_of(&count);
    s->last_row = -1;
    s->ordered = 1;
    Py_BEGIN_ALLOW_THREADS
    s->succ_stamp = malloc(sizeof(int64_t) * (size_t)s->states.n);
    s->action_stamp = malloc(sizeof(int64_t) * (size_t)s->actions.n);
    s->state_seen = calloc((size_t)s->states.n, 1);
    if (s->succ_stamp && s->action_stamp && s->state_seen) {
        memset(s->succ_stamp, 0xFF, sizeof(int64_t) * (size_t)s->states.n);
        memset(s->action_stamp, 0xFF, sizeof(int64_t) * (size_t)s->actions.n);
        got = scan_table(s, start);
    }
    Py_END_ALLOW_THREADS
done:;
    int ordered = s->ordered;
    Py_ssize_t end = s->end;
    free(s->succ_stamp);
    free(s->action_stamp);
    free(s->state_seen);
    names_free(&s->states);
    names_free(&s->actions);
    free(s);
    release_all(bufs, N_ARGS(bufs));
    PyBuffer_Release(&data);
    if (PyErr_Occurred()) return NULL;
    if (got < 0) Py_RETURN_NONE;
    return Py_BuildValue("(nnO)", got, end, ordered ? Py_True : Py_False);
}

/* ------------------------------------------------------------------ gather */

#define MAX_COLUMNS 64

typedef struct {
    const uint8_t *blob;
    Py_ssize_t blob_len;
    Buf begin, end;
    Py_ssize_t n;
} Vocab;

typedef struct {
    Py_ssize_t vocab;
    Buf codes; /* held: codes per row; else every row uses code `add` */
    int64_t mult, add;
} Column;

/* Column c's text of row i: 0 and its span, or -1 (an index out of range). */
static inline int text_of(const Vocab *v, const Column *c, Py_ssize_t i, Py_ssize_t *b,
                          Py_ssize_t *e) {
    int64_t code = c->add;
    if (c->codes.held) {
        int64_t x = at(&c->codes, i), y;
        if (__builtin_mul_overflow(x, c->mult, &y) || __builtin_add_overflow(y, c->add, &code))
            return -1;
    }
    const Vocab *w = &v[c->vocab];
    if (code < 0 || code >= w->n) return -1;
    int64_t lo = at(&w->begin, code), hi = at(&w->end, code);
    if (lo < 0 || hi < lo || hi > w->blob_len) return -1;
    *b = lo;
    *e = hi;
    return 0;
}

PyDoc_STRVAR(gather_doc,
"gather(vocabs, columns, start, stop) -> bytes\n\n"
"Rows start..stop-1, each the concatenation of its columns' texts.  vocabs: a tuple of\n"
"(blob: bytes, begin, end: int arrays), text k of a vocabulary being blob[begin[k]:end[k]];\n"
"columns: a tuple of (vocabulary index, codes: int array or None, mult, add): row i's text\n"
"is text codes[i] * mult + add of that vocabulary (text add when codes is None).\n"
"ValueError when an index is out of range (a code, a span, a row past a codes array).");

static void gather_release(Vocab *v, Py_ssize_t nv, Column *c, Py_ssize_t nc) {
    for (Py_ssize_t k = 0; k < nv; k++) {
        release(&v[k].begin);
        release(&v[k].end);
    }
    for (Py_ssize_t k = 0; k < nc; k++) release(&c[k].codes);
}

/* The vocabularies and columns of gather's arguments (with the GIL): 0, or -1 with an
 * exception set (what was taken is released by gather_release). */
static int gather_args(PyObject *vocabs, PyObject *columns, Vocab *v, Py_ssize_t *nv, Column *c,
                       Py_ssize_t *nc, Py_ssize_t stop) {
    if (!PyTuple_Check(vocabs) || !PyTuple_Check(columns) ||
        PyTuple_GET_SIZE(vocabs) > MAX_COLUMNS || PyTuple_GET_SIZE(columns) > MAX_COLUMNS) {
        PyErr_SetString(PyExc_TypeError, "gather: vocabs and columns: tuples of at most 64");
        return -1;
    }
    for (Py_ssize_t k = 0; k < PyTuple_GET_SIZE(vocabs); k++) {
        PyObject *blob, *begin, *end;
        if (!PyArg_ParseTuple(PyTuple_GET_ITEM(vocabs, k), "SOO", &blob, &begin, &end))
            return -1;
        *nv = k + 1;
        v[k].blob = (const uint8_t *)PyBytes_AS_STRING(blob);
        v[k].blob_len = PyBytes_GET_SIZE(blob);
        if (get(begin, &v[k].begin, 'i', 0, "begin") || get(end, &v[k].end, 'i', 0, "end"))
            return -1;
        v[k].n = len_of(&v[k].begin);
        if (len_of(&v[k].end) != v[k].n) {
            PyErr_SetString(PyExc_ValueError, "gather: begin and end differ in length");
            return -1;
        }
    }
    for (Py_ssize_t k = 0; k < PyTuple_GET_SIZE(columns); k++) {
        PyObject *codes;
        long long vocab, mult, add;
        if (!PyArg_ParseTuple(PyTuple_GET_ITEM(columns, k), "LOLL", &vocab, &codes, &mult,
                              &add))
            return -1;
        *nc = k + 1;
        c[k].mult = mult;
        c[k].add = add;
        if (vocab < 0 || vocab >= *nv) {
            PyErr_SetString(PyExc_ValueError, "gather: a column's vocabulary is out of range");
            return -1;
        }
        c[k].vocab = (Py_ssize_t)vocab;
        if (codes != Py_None) {
            if (get(codes, &c[k].codes, 'i', 0, "codes")) return -1;
            if (len_of(&c[k].codes) < stop) {
                PyErr_SetString(PyExc_ValueError, "gather: a codes array is shorter than stop");
                return -1;
            }
        }
    }
    return 0;
}

static PyObject *gather(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *vocabs, *columns;
    Py_ssize_t start, stop;
    if (!PyArg_ParseTuple(args, "OOnn", &vocabs, &columns, &start, &stop)) return NULL;
    Vocab v[MAX_COLUMNS];
    Column c[MAX_COLUMNS];
    memset(v, 0, sizeof(v));
    memset(c, 0, sizeof(c));
    Py_ssize_t nv = 0, nc = 0;
    PyObject *out = NULL;
    if (start < 0 || stop < start) {
        PyErr_SetString(PyExc_ValueError, "gather: expected 0 <= start <= stop");
        goto done;
    }
    if (gather_args(vocabs, columns, v, &nv, c, &nc, stop)) goto done;
    Py_ssize_t total = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = start; i < stop && !bad; i++)
        for (Py_ssize_t k = 0; k < nc; k++) {
            Py_ssize_t b, e;
            if (text_of(v, &c[k], i, &b, &e) || total > PY_SSIZE_T_MAX - (e - b)) {
                bad = 1;
                break;
            }
            total += e - b;
        }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "gather: a code or a text span is out of range");
        goto done;
    }
    out = PyBytes_FromStringAndSize(NULL, total);
    if (out == NULL) goto done;
    uint8_t *w = (uint8_t *)PyBytes_AS_STRING(out);
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = start; i < stop; i++)
        for (Py_ssize_t k = 0; k < nc; k++) {
            Py_ssize_t b = 0, e = 0;
            text_of(v, &c[k], i, &b, &e); /* (checked by the first pass) */
            const uint8_t *src = v[c[k].vocab].blob + b;
            Py_ssize_t len = e - b;
            if (len <= 16) { /* most texts: a name, a number, a separator */
                for (Py_ssize_t j = 0; j < len; j++) w[j] = src[j];
            } else {
                memcpy(w, src, (size_t)len);
            }
            w += len;
        }
    Py_END_ALLOW_THREADS
done:
    gather_release(v, nv, c, nc);
    return out;
}

/* ------------------------------------------------------------------ module */

static PyMethodDef methods[] = {
    {"table_end", table_end, METH_VARARGS, table_end_doc},
    {"scan_counts", scan_counts, METH_VARARGS, scan_counts_doc},
    {"gather", gather, METH_VARARGS, gather_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "ltlshield._jsonio",
    "Compiled JSON byte kernels of large counts.json / shield.json files (optional;"
    " ltlshield/jsonio.py).",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__jsonio(void) { return PyModule_Create(&module); }
