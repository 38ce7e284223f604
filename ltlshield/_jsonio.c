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
 * - `gather`, `support_json`: shield.json's records (shield/document.py): the table's rows
 *   as the concatenation of texts picked by codes from vocabularies, the support straight
 *   from the MDP's CSR arrays; byte for byte what the numpy writer makes.
 * - `scan_shield_table`, `names_value_end`: Shield.load's accept-only read of shield.json's
 *   table into the runtime's arrays and check of the support's well-formedness
 *   (shield/table_scan.py); `name_indices`: a few names' indices without a dict of all.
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

/* The index in `t` of each item of the sequence `seq` (PySequence_Fast), -1 for a key that
 * is none of the names or not a str: a new list, or NULL (an exception set). */
static PyObject *indices_of(const Names *t, PyObject *seq) {
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    PyObject *out = PyList_New(n);
    for (Py_ssize_t i = 0; out != NULL && i < n; i++) {
        PyObject *k = PySequence_Fast_GET_ITEM(seq, i);
        int64_t found = -1;
        if (PyUnicode_Check(k)) {
            Py_ssize_t len;
            const char *u = PyUnicode_AsUTF8AndSize(k, &len);
            if (u == NULL)
                PyErr_Clear();
            else if (len > 0)
                found = names_find(t, (const uint8_t *)u, len, NULL);
        }
        PyObject *v = PyLong_FromLongLong(found);
        if (v == NULL) {
            Py_CLEAR(out);
            break;
        }
        PyList_SET_ITEM(out, i, v);
    }
    return out;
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
"scan_counts(data, start, states, actions, max_count, row, succ, count, keys=None)\n"
"    -> tuple | None\n\n"
"Reads counts.json's table {state: {action: {successor: n}}} whose '{' is at data[start]\n"
"into row (int64: state * len(actions) + action), succ (int32) and count (int64), in file\n"
"order.  Returns (entries, end, ordered): end just past the table's '}', ordered True when\n"
"the (row, succ) pairs strictly increase and no count is 0 (what canonical_coo would leave\n"
"as it is).  None when the table is not exactly such an object with JSON whitespace between\n"
"tokens, keys that are names of their level (the tuples of str states and actions, compared\n"
"as UTF-8 bytes; no backslash, no control character), no key twice in an object, no empty\n"
"object, and counts of plain digits (no leading zero, at most 15, at most max_count); or\n"
"when the outputs have too few items.  keys (a sequence, optional): the tuple gets a fourth\n"
"item, name_indices(states, keys) from the states' hash table the scan built (not again).");

static PyObject *scan_counts(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer data;
    Py_ssize_t start;
    long long max_count;
    PyObject *states, *actions, *o_row, *o_succ, *o_count, *keys = Py_None, *seq = NULL;
    PyObject *found = NULL;
    if (!PyArg_ParseTuple(args, "y*nOOLOOO|O", &data, &start, &states, &actions, &max_count,
                          &o_row, &o_succ, &o_count, &keys))
        return NULL;
    if (keys != Py_None) {
        seq = PySequence_Fast(keys, "scan_counts: keys must be a sequence");
        if (seq == NULL) {
            PyBuffer_Release(&data);
            return NULL;
        }
    }
    Buf row = {0}, succ = {0}, count = {0};
    const Arg bufs[] = {{o_row, &row, 'i', 1, "row"}, {o_succ, &succ, 'i', 1, "succ"},
                        {o_count, &count, 'i', 1, "count"}};
    Scan *s = calloc(1, sizeof(Scan));
    Py_ssize_t got = -1;
    if (s == NULL) {
        Py_XDECREF(seq);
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
    if (got >= 0 && seq != NULL) found = indices_of(&s->states, seq); /* NULL: error set */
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
    Py_XDECREF(seq);
    if (PyErr_Occurred()) {
        Py_XDECREF(found);
        return NULL;
    }
    if (got < 0) Py_RETURN_NONE;
    if (found == NULL) return Py_BuildValue("(nnO)", got, end, ordered ? Py_True : Py_False);
    return Py_BuildValue("(nnON)", got, end, ordered ? Py_True : Py_False, found);
}

PyDoc_STRVAR(name_indices_doc,
"name_indices(names, keys) -> list | None\n\n"
"The index of each key (a str) in the tuple of str names, -1 when it is none of them (or\n"
"not a str); None when the names are not distinct non-empty strings with a UTF-8 form.\n"
"(A few lookups without building a dict of all the names.)");

static PyObject *name_indices(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *names, *keys;
    if (!PyArg_ParseTuple(args, "OO", &names, &keys)) return NULL;
    PyObject *seq = PySequence_Fast(keys, "name_indices: keys must be a sequence");
    if (seq == NULL) return NULL;
    Names t;
    if (names_build(&t, names)) {
        Py_DECREF(seq);
        Py_RETURN_NONE;
    }
    PyObject *out = indices_of(&t, seq);
    names_free(&t);
    Py_DECREF(seq);
    return out;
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
        PyObject *item = PyTuple_GET_ITEM(vocabs, k);
        if (!PyTuple_Check(item)) {
            PyErr_SetString(PyExc_TypeError, "gather: a vocabulary is (blob, begin, end)");
            return -1;
        }
        if (!PyArg_ParseTuple(item, "SOO", &blob, &begin, &end)) return -1;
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
        PyObject *item = PyTuple_GET_ITEM(columns, k);
        if (!PyTuple_Check(item)) {
            PyErr_SetString(PyExc_TypeError, "gather: a column is (vocab, codes, mult, add)");
            return -1;
        }
        if (!PyArg_ParseTuple(item, "LOLL", &vocab, &codes, &mult, &add)) return -1;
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

PyDoc_STRVAR(support_json_doc,
"support_json(row_ptr, succ, states, n_actions, names, actions, start, stop) -> bytes\n\n"
"shield.json's support records of states[start:stop] (MDP state indices): per state\n"
"`NAME:{ACTION:[SUCC,...],...}` over its rows with successors (row s * n_actions + a of\n"
"the CSR arrays row_ptr, succ), states separated by ',' (a ',' before each but states[0]).\n"
"names and actions: vocabularies\n"
"(blob, begin, end) of the states' and actions' JSON texts.  ValueError on any index out\n"
"of range (a state, a row, a row pointer, a successor, a text span).");

/* The text span of vocabulary entry k: 0, or -1 (out of range). */
static inline int span_of(const Vocab *v, int64_t k, Py_ssize_t *b, Py_ssize_t *e) {
    if (k < 0 || k >= v->n) return -1;
    int64_t lo = at(&v->begin, k), hi = at(&v->end, k);
    if (lo < 0 || hi < lo || hi > v->blob_len) return -1;
    *b = lo;
    *e = hi;
    return 0;
}

/* Writes (w != NULL) or measures the support records of states [start, stop): the bytes, or
 * -1 when an index is out of range. */
static Py_ssize_t support_pass(const Buf *row_ptr, const Buf *succ, const Buf *states,
                               int64_t n_a, const Vocab *names, const Vocab *acts,
                               Py_ssize_t start, Py_ssize_t stop, uint8_t *w) {
    Py_ssize_t total = 0, n_rows = len_of(row_ptr) - 1, n_succ = len_of(succ);
#define PUT(src, len)                                           \
    do {                                                        \
        if (w) {                                                \
            memcpy(w + total, (src), (size_t)(len));            \
        } else if (total > PY_SSIZE_T_MAX / 2 - (len)) {        \
            return -1;                                          \
        }                                                       \
        total += (len);                                         \
    } while (0)
    for (Py_ssize_t i = start; i < stop; i++) {
        int64_t s = at(states, i);
        Py_ssize_t b, e;
        if (s < 0 || s >= names->n || s > (INT64_MAX - n_a) / (n_a ? n_a : 1)) return -1;
        if (span_of(names, s, &b, &e)) return -1;
        if (i > 0) PUT(",", 1); /* (a chunk after the first starts with its ',') */
        PUT(names->blob + b, e - b);
        PUT(":{", 2);
        int first = 1;
        for (int64_t a = 0; a < n_a; a++) {
            int64_t r = s * n_a + a;
            if (r >= n_rows) return -1;
            int64_t lo = at(row_ptr, r), hi = at(row_ptr, r + 1);
            if (lo < 0 || hi < lo || hi > n_succ) return -1;
            if (hi == lo) continue;
            if (span_of(acts, a, &b, &e)) return -1;
            if (!first) PUT(",", 1);
            first = 0;
            PUT(acts->blob + b, e - b);
            PUT(":[", 2);
            for (int64_t j = lo; j < hi; j++) {
                if (span_of(names, at(succ, j), &b, &e)) return -1;
                if (j > lo) PUT(",", 1);
                PUT(names->blob + b, e - b);
            }
            PUT("]", 1);
        }
        PUT("}", 1);
    }
#undef PUT
    return total;
}

static PyObject *support_json(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o_ptr, *o_succ, *o_states, *o_names, *o_acts;
    long long n_a;
    Py_ssize_t start, stop;
    if (!PyArg_ParseTuple(args, "OOOLOOnn", &o_ptr, &o_succ, &o_states, &n_a, &o_names, &o_acts,
                          &start, &stop))
        return NULL;
    Buf row_ptr = {0}, succ = {0}, states = {0};
    const Arg bufs[] = {{o_ptr, &row_ptr, 'i', 0, "row_ptr"}, {o_succ, &succ, 'i', 0, "succ"},
                        {o_states, &states, 'i', 0, "states"}};
    Vocab v[2];
    memset(v, 0, sizeof(v));
    PyObject *out = NULL, *pair = NULL, *empty = NULL;
    Py_ssize_t nv = 0, nc = 0;
    Column none[1];
    memset(none, 0, sizeof(none));
    if (get_all(bufs, N_ARGS(bufs))) goto done;
    pair = PyTuple_Pack(2, o_names, o_acts);
    empty = PyTuple_New(0);
    if (pair == NULL || empty == NULL || gather_args(pair, empty, v, &nv, none, &nc, 0))
        goto done;
    if (n_a < 1 || start < 0 || stop < start || stop > len_of(&states) || len_of(&row_ptr) < 1) {
        PyErr_SetString(PyExc_ValueError, "support_json: bad n_actions, start or stop");
        goto done;
    }
    Py_ssize_t total;
    Py_BEGIN_ALLOW_THREADS
    total = support_pass(&row_ptr, &succ, &states, n_a, &v[0], &v[1], start, stop, NULL);
    Py_END_ALLOW_THREADS
    if (total < 0) {
        PyErr_SetString(PyExc_ValueError, "support_json: an index is out of range");
        goto done;
    }
    out = PyBytes_FromStringAndSize(NULL, total);
    if (out == NULL) goto done;
    uint8_t *w = (uint8_t *)PyBytes_AS_STRING(out);
    Py_BEGIN_ALLOW_THREADS
    support_pass(&row_ptr, &succ, &states, n_a, &v[0], &v[1], start, stop, w);
    Py_END_ALLOW_THREADS
done:
    Py_XDECREF(pair);
    Py_XDECREF(empty);
    gather_release(v, nv, none, nc);
    release_all(bufs, N_ARGS(bufs));
    return out;
}

/* ------------------------------------------------------------------ shield.json */

/* A generic cursor over data[0:n] (the shield readers). */
typedef struct {
    const uint8_t *d;
    Py_ssize_t n;
} Text;

static inline Py_ssize_t ws(const Text *t, Py_ssize_t i) {
    while (i < t->n && IS_WS(t->d[i])) i++;
    return i;
}

/* A string at i without backslash or control character, its bytes valid UTF-8 (RFC 3629:
 * no overlong form, no surrogate, at most U+10FFFF): the offset after its closing quote
 * (its bytes [i + 1, end - 1)), or -1. */
static Py_ssize_t string_at(const Text *t, Py_ssize_t i) {
    if (i >= t->n || t->d[i] != '"') return -1;
    Py_ssize_t j = i + 1;
    while (j < t->n) {
        uint8_t c = t->d[j];
        if (c == '"') return j + 1;
        if (c == '\\' || c < 0x20) return -1;
        if (c < 0x80) {
            j++;
            continue;
        }
        int more;
        uint32_t cp;
        if (c >= 0xC2 && c <= 0xDF) {
            more = 1;
            cp = c & 0x1F;
        } else if (c >= 0xE0 && c <= 0xEF) {
            more = 2;
            cp = c & 0x0F;
        } else if (c >= 0xF0 && c <= 0xF4) {
            more = 3;
            cp = c & 0x07;
        } else {
            return -1;
        }
        if (j + more >= t->n) return -1;
        for (int k = 1; k <= more; k++) {
            uint8_t x = t->d[j + k];
            if ((x & 0xC0) != 0x80) return -1;
            cp = (cp << 6) | (x & 0x3F);
        }
        if ((more == 2 && (cp < 0x800 || (cp >= 0xD800 && cp <= 0xDFFF))) ||
            (more == 3 && (cp < 0x10000 || cp > 0x10FFFF)))
            return -1;
        j += more + 1;
    }
    return -1;
}

#define MAX_DEPTH 64

PyDoc_STRVAR(names_value_end_doc,
"names_value_end(data, start) -> int\n\n"
"The offset just past the JSON value at data[start] when it is made of objects, arrays and\n"
"strings only (strings without backslash or control character, valid UTF-8; at most 64\n"
"levels deep; JSON whitespace between tokens), as shield.json's support is; else -1.");

static PyObject *names_value_end(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer data;
    Py_ssize_t start, end = -1;
    if (!PyArg_ParseTuple(args, "y*n", &data, &start)) return NULL;
    Text t = {data.buf, data.len};
    if (start >= 0 && start < data.len) {
        Py_BEGIN_ALLOW_THREADS
        char stack[MAX_DEPTH];
        int depth = 0;
        Py_ssize_t i = start;
        for (;;) { /* at a value */
            i = ws(&t, i);
            if (i >= t.n) break;
            uint8_t c = t.d[i];
            if (c == '{' || c == '[') {
                if (depth == MAX_DEPTH) break;
                stack[depth++] = (char)c;
                i = ws(&t, i + 1);
                if (i < t.n && t.d[i] == (c == '{' ? '}' : ']')) {
                    depth--;
                    i++;
                    goto after;
                }
                if (c == '{') {
                    i = string_at(&t, i);
                    if (i < 0) break;
                    i = ws(&t, i);
                    if (i >= t.n || t.d[i] != ':') break;
                    i++;
                }
                continue;
            }
            if (c != '"') break;
            i = string_at(&t, i);
            if (i < 0) break;
        after: /* after a value: ',' and the next member, or the container's end */
            for (;;) {
                if (depth == 0) {
                    end = i;
                    goto out;
                }
                i = ws(&t, i);
                if (i >= t.n) goto out;
                char open = stack[depth - 1];
                if (t.d[i] == (open == '{' ? '}' : ']')) {
                    depth--;
                    i++;
                    continue;
                }
                if (t.d[i] != ',') goto out;
                i = ws(&t, i + 1);
                if (open == '{') {
                    i = string_at(&t, i);
                    if (i < 0) goto out;
                    i = ws(&t, i);
                    if (i >= t.n || t.d[i] != ':') goto out;
                    i++;
                }
                break;
            }
        }
    out:;
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&data);
    return PyLong_FromSsize_t(end);
}

/* A JSON number at i, as a double exactly as a correctly rounded parser reads it, when the
 * fast path can prove it (at most 19 significant digits forming an integer below 2^53, and
 * a power of ten of at most 22: one exact operation); the offset after it, or -1. */
static Py_ssize_t number_at(const Text *t, Py_ssize_t i, double *out) {
    static const double pow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                   1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                   1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    Py_ssize_t j = i;
    int negative = 0;
    if (j < t->n && t->d[j] == '-') {
        negative = 1;
        j++;
    }
    if (j >= t->n || t->d[j] < '0' || t->d[j] > '9') return -1;
    uint64_t m = 0;
    int digits = 0; /* significant digits kept in m */
    int64_t exp10 = 0;
    if (t->d[j] == '0') {
        j++;
    } else {
        while (j < t->n && t->d[j] >= '0' && t->d[j] <= '9') {
            if (digits >= 19) return -1;
            m = m * 10 + (t->d[j] - '0');
            if (m) digits++;
            j++;
        }
    }
    if (j < t->n && t->d[j] == '.') {
        j++;
        if (j >= t->n || t->d[j] < '0' || t->d[j] > '9') return -1;
        while (j < t->n && t->d[j] >= '0' && t->d[j] <= '9') {
            if (digits >= 19) return -1;
            m = m * 10 + (t->d[j] - '0');
            if (m) digits++;
            exp10--;
            j++;
        }
    }
    if (j < t->n && (t->d[j] == 'e' || t->d[j] == 'E')) {
        j++;
        int eneg = 0;
        if (j < t->n && (t->d[j] == '+' || t->d[j] == '-')) eneg = t->d[j++] == '-';
        if (j >= t->n || t->d[j] < '0' || t->d[j] > '9') return -1;
        int64_t e = 0;
        while (j < t->n && t->d[j] >= '0' && t->d[j] <= '9') {
            if (e > 100000) return -1;
            e = e * 10 + (t->d[j] - '0');
            j++;
        }
        exp10 += eneg ? -e : e;
    }
    if (m >= ((uint64_t)1 << 53)) return -1;
    if (m == 0 && exp10 == 0 && j - i == 1 + negative) negative = 0; /* "-0": the int 0 */
    double v = (double)m;
    if (m != 0) {
        if (exp10 < -22 || exp10 > 22) return -1;
        v = exp10 < 0 ? v / pow10[-exp10] : v * pow10[exp10];
    }
    *out = negative ? -v : v;
    return j;
}

typedef struct {
    Text t;
    Names states, actions;
    Py_ssize_t n_a;
    /* outputs (capacity cap entries) */
    int32_t *q_of, *s_of;
    int64_t *pattern_of;
    double *values; /* [cap, n_a] */
    uint8_t *fallback;
    Py_ssize_t cap, k;
    /* patterns: the distinct allowed lists (action indices), first seen first */
    int32_t *pat_items;
    Py_ssize_t pat_len, pat_cap;
    int64_t *pat_start; /* pattern p: pat_items[pat_start[p] : pat_start[p + 1]] */
    Py_ssize_t n_pat, pat_max;
    int64_t *pat_slot; /* hash table of patterns: index or -1 */
    uint64_t pat_mask;
    int64_t *state_stamp; /* per state: the q object it last keyed */
    uint8_t *q_seen;
    int32_t *allowed; /* scratch: one entry's allowed list */
    int64_t *action_stamp; /* per action: the entry (and list) that last named it */
    int64_t stamp;
} ShieldScan;

#define MAX_Q (1 << 21)

static uint64_t hash_ints(const int32_t *x, Py_ssize_t n) {
    uint64_t h = 0x9E3779B97F4A7C15ull ^ (uint64_t)n;
    for (Py_ssize_t i = 0; i < n; i++) h = (h ^ (uint32_t)x[i]) * 0xFF51AFD7ED558CCDull;
    return h ^ (h >> 29);
}

/* The pattern index of allowed[0:n] (added when new), or -1 when out of memory/room. */
static int64_t pattern_of(ShieldScan *s, const int32_t *allowed, Py_ssize_t n) {
    uint64_t k = hash_ints(allowed, n) & s->pat_mask;
    for (;;) {
        int64_t p = s->pat_slot[k];
        if (p < 0) break;
        Py_ssize_t len = s->pat_start[p + 1] - s->pat_start[p];
        if (len == n && memcmp(s->pat_items + s->pat_start[p], allowed, sizeof(int32_t) * n) == 0)
            return p;
        k = (k + 1) & s->pat_mask;
    }
    if (s->n_pat >= s->pat_max || s->pat_len + n > s->pat_cap) return -1;
    memcpy(s->pat_items + s->pat_len, allowed, sizeof(int32_t) * n);
    s->pat_len += n;
    s->pat_slot[k] = s->n_pat;
    s->pat_start[++s->n_pat] = s->pat_len;
    return s->n_pat - 1;
}

/* One entry {"allowed": [...], "values": {...}, "fallback": bool} at i (any key order,
 * "fallback" optional, no other key, none twice): written as entry s->k; the offset after
 * its '}', or -1. */
static Py_ssize_t shield_entry(ShieldScan *s, Py_ssize_t i) {
    const Text *t = &s->t;
    Py_ssize_t k = s->k, n_allowed = -1, n_values = -1;
    int fallback = -1;
    if (i >= t->n || t->d[i] != '{') return -1;
    i = ws(t, i + 1);
    for (;;) {
        Py_ssize_t ke = string_at(t, i);
        if (ke < 0) return -1;
        const uint8_t *key = t->d + i + 1;
        Py_ssize_t klen = ke - i - 2;
        i = ws(t, ke);
        if (i >= t->n || t->d[i] != ':') return -1;
        i = ws(t, i + 1);
        if (i >= t->n) return -1;
        if (klen == 7 && memcmp(key, "allowed", 7) == 0) {
            if (n_allowed >= 0 || t->d[i] != '[') return -1;
            int64_t stamp = ++s->stamp;
            n_allowed = 0;
            i = ws(t, i + 1);
            for (;;) {
                Py_ssize_t e = string_at(t, i);
                if (e < 0) return -1;
                int64_t a = names_find(&s->actions, t->d + i + 1, e - i - 2, NULL);
                if (a < 0 || s->action_stamp[a] == stamp || n_allowed >= s->n_a) return -1;
                s->action_stamp[a] = stamp;
                s->allowed[n_allowed++] = (int32_t)a;
                i = ws(t, e);
                if (i >= t->n) return -1;
                if (t->d[i] == ']') break;
                if (t->d[i] != ',') return -1;
                i = ws(t, i + 1);
            }
            i++;
        } else if (klen == 6 && memcmp(key, "values", 6) == 0) {
            if (n_values >= 0 || t->d[i] != '{') return -1;
            int64_t stamp = ++s->stamp;
            n_values = 0;
            i = ws(t, i + 1);
            for (;;) {
                Py_ssize_t e = string_at(t, i);
                if (e < 0) return -1;
                int64_t a = names_find(&s->actions, t->d + i + 1, e - i - 2, NULL);
                if (a < 0 || s->action_stamp[a] == stamp) return -1;
                s->action_stamp[a] = stamp;
                n_values++;
                i = ws(t, e);
                if (i >= t->n || t->d[i] != ':') return -1;
                i = ws(t, i + 1);
                double v;
                i = number_at(t, i, &v);
                if (i < 0) return -1;
                s->values[k * s->n_a + a] = v;
                i = ws(t, i);
                if (i >= t->n) return -1;
                if (t->d[i] == '}') break;
                if (t->d[i] != ',') return -1;
                i = ws(t, i + 1);
            }
            if (n_values != s->n_a) return -1;
            i++;
        } else if (klen == 8 && memcmp(key, "fallback", 8) == 0) {
            if (fallback >= 0) return -1;
            if (i + 4 <= t->n && memcmp(t->d + i, "true", 4) == 0) {
                fallback = 1;
                i += 4;
            } else if (i + 5 <= t->n && memcmp(t->d + i, "false", 5) == 0) {
                fallback = 0;
                i += 5;
            } else {
                return -1;
            }
        } else {
            return -1;
        }
        i = ws(t, i);
        if (i >= t->n) return -1;
        if (t->d[i] == '}') break;
        if (t->d[i] != ',') return -1;
        i = ws(t, i + 1);
    }
    /* the allowed list was read into s->allowed before "values" may have reused stamps:
     * only its contents matter here */
    if (n_allowed <= 0 || n_values < 0) return -1;
    int64_t p = pattern_of(s, s->allowed, n_allowed);
    if (p < 0) return -1;
    s->pattern_of[k] = p;
    s->fallback[k] = fallback == 1;
    return i + 1;
}

/* The table {"q": {"state": entry, ...}, ...} at i: the offset after it, or -1. */
static Py_ssize_t shield_table(ShieldScan *s, Py_ssize_t i) {
    const Text *t = &s->t;
    int64_t serial = 0;
    if (i >= t->n || t->d[i] != '{') return -1;
    i = ws(t, i + 1);
    if (i < t->n && t->d[i] == '}') return i + 1;
    for (;;) {
        Py_ssize_t ke = string_at(t, i);
        if (ke < 0) return -1;
        Py_ssize_t len = ke - i - 2;
        const uint8_t *key = t->d + i + 1;
        if (len < 1 || len > 7 || (key[0] == '0' && len > 1)) return -1;
        int64_t q = 0;
        for (Py_ssize_t j = 0; j < len; j++) {
            if (key[j] < '0' || key[j] > '9') return -1;
            q = q * 10 + (key[j] - '0');
        }
        if (q >= MAX_Q || s->q_seen[q]) return -1;
        s->q_seen[q] = 1;
        serial++;
        i = ws(t, ke);
        if (i >= t->n || t->d[i] != ':') return -1;
        i = ws(t, i + 1);
        if (i >= t->n || t->d[i] != '{') return -1;
        i = ws(t, i + 1);
        if (i >= t->n || t->d[i] == '}') return -1; /* an empty q object: the general reader */
        {
            for (;;) {
                Py_ssize_t se = string_at(t, i);
                if (se < 0) return -1;
                int64_t st = names_find(&s->states, t->d + i + 1, se - i - 2, NULL);
                if (st < 0 || s->state_stamp[st] == serial || s->k >= s->cap) return -1;
                s->state_stamp[st] = serial;
                i = ws(t, se);
                if (i >= t->n || t->d[i] != ':') return -1;
                i = ws(t, i + 1);
                i = shield_entry(s, i);
                if (i < 0) return -1;
                s->q_of[s->k] = (int32_t)q;
                s->s_of[s->k] = (int32_t)st;
                s->k++;
                i = ws(t, i);
                if (i >= t->n) return -1;
                if (t->d[i] == '}') break;
                if (t->d[i] != ',') return -1;
                i = ws(t, i + 1);
            }
            i++;
        }
        i = ws(t, i);
        if (i >= t->n) return -1;
        if (t->d[i] == '}') return i + 1;
        if (t->d[i] != ',') return -1;
        i = ws(t, i + 1);
    }
}

PyDoc_STRVAR(scan_shield_table_doc,
"scan_shield_table(data, start, states, actions, q_of, s_of, pattern_of, values, fallback,\n"
"                  pattern_items, pattern_start) -> tuple | None\n\n"
"Reads shield.json's table {\"q\": {state: {\"allowed\": [...], \"values\": {...},\n"
"\"fallback\": bool}}} whose '{' is at data[start], in file order, into q_of, s_of (int32),\n"
"pattern_of (int64), values (float64, len(actions) per entry, in action order) and\n"
"fallback (bool); the distinct allowed lists, first seen first, as action indices into\n"
"pattern_items (int32) with pattern_start (int64, one more than the patterns).  Returns\n"
"(entries, patterns, end) with end just past the table's '}', or None when anything is not\n"
"exactly that: a q key not a plain decimal below 2^21 or twice, an empty q object, a state\n"
"or action not a\n"
"name, a key twice, an entry key other than allowed/values/fallback, an empty or repeating\n"
"allowed list, values not naming every action once, a number the fast path cannot read\n"
"exactly (see number_at), a string with a backslash, a control character or invalid UTF-8,\n"
"or outputs too small.  (Ranges and the ranking are the caller's checks.)");

static PyObject *scan_shield_table(PyObject *self, PyObject *args) {
    (void)self;
    Py_buffer data;
    Py_ssize_t start;
    PyObject *states, *actions, *o[7];
    if (!PyArg_ParseTuple(args, "y*nOOOOOOOOO", &data, &start, &states, &actions, &o[0], &o[1],
                          &o[2], &o[3], &o[4], &o[5], &o[6]))
        return NULL;
    Buf q_of = {0}, s_of = {0}, pat = {0}, values = {0}, fallback = {0}, items = {0},
        starts = {0};
    const Arg bufs[] = {
        {o[0], &q_of, 'i', 1, "q_of"},        {o[1], &s_of, 'i', 1, "s_of"},
        {o[2], &pat, 'i', 1, "pattern_of"},   {o[3], &values, 'd', 1, "values"},
        {o[4], &fallback, 'b', 1, "fallback"}, {o[5], &items, 'i', 1, "pattern_items"},
        {o[6], &starts, 'i', 1, "pattern_start"},
    };
    ShieldScan *s = calloc(1, sizeof(ShieldScan));
    Py_ssize_t end = -1;
    if (s == NULL) {
        PyBuffer_Release(&data);
        return PyErr_NoMemory();
    }
    if (get_all(bufs, N_ARGS(bufs))) goto done;
    if (q_of.view.itemsize != 4 || s_of.view.itemsize != 4 || pat.view.itemsize != 8 ||
        items.view.itemsize != 4 || starts.view.itemsize != 8) {
        PyErr_SetString(PyExc_TypeError,
                        "q_of, s_of, pattern_items: int32; pattern_of, pattern_start: int64");
        goto done;
    }
    if (start < 0 || start >= data.len) goto done;
    if (names_build(&s->states, states) || names_build(&s->actions, actions)) goto done;
    s->t.d = data.buf;
    s->t.n = data.len;
    s->n_a = s->actions.n;
    s->cap = len_of(&q_of);
    if (len_of(&s_of) < s->cap) s->cap = len_of(&s_of);
    if (len_of(&pat) < s->cap) s->cap = len_of(&pat);
    if (len_of(&fallback) < s->cap) s->cap = len_of(&fallback);
    if (len_of(&values) / s->n_a < s->cap) s->cap = len_of(&values) / s->n_a;
    s->q_of = q_of.view.buf;
    s->s_of = s_of.view.buf;
    s->pattern_of = pat.view.buf;
    s->values = values.view.buf;
    s->fallback = fallback.view.buf;
    s->pat_items = items.view.buf;
    s->pat_cap = len_of(&items);
    s->pat_start = starts.view.buf;
    s->pat_max = len_of(&starts) - 1;
    if (s->pat_max < 1) goto done;
    uint64_t size = 16;
    while (size < 2 * (uint64_t)s->pat_max && size < ((uint64_t)1 << 40)) size <<= 1;
    Py_ssize_t got = -1;
    Py_BEGIN_ALLOW_THREADS
    s->pat_mask = size - 1;
    s->pat_slot = malloc(sizeof(int64_t) * (size_t)size);
    s->state_stamp = malloc(sizeof(int64_t) * (size_t)s->states.n);
    s->action_stamp = calloc((size_t)s->n_a, sizeof(int64_t));
    s->allowed = malloc(sizeof(int32_t) * (size_t)s->n_a);
    s->q_seen = calloc(MAX_Q, 1);
    if (s->pat_slot && s->state_stamp && s->action_stamp && s->allowed && s->q_seen) {
        memset(s->pat_slot, 0xFF, sizeof(int64_t) * (size_t)size);
        memset(s->state_stamp, 0, sizeof(int64_t) * (size_t)s->states.n);
        s->pat_start[0] = 0;
        got = shield_table(s, start);
    }
    Py_END_ALLOW_THREADS
    end = got;
done:;
    Py_ssize_t k = s->k, n_pat = s->n_pat;
    free(s->pat_slot);
    free(s->state_stamp);
    free(s->action_stamp);
    free(s->allowed);
    free(s->q_seen);
    names_free(&s->states);
    names_free(&s->actions);
    free(s);
    release_all(bufs, N_ARGS(bufs));
    PyBuffer_Release(&data);
    if (PyErr_Occurred()) return NULL;
    if (end < 0) Py_RETURN_NONE;
    return Py_BuildValue("(nnn)", k, n_pat, end);
}

/* ------------------------------------------------------------------ module */

static PyMethodDef methods[] = {
    {"table_end", table_end, METH_VARARGS, table_end_doc},
    {"scan_counts", scan_counts, METH_VARARGS, scan_counts_doc},
    {"gather", gather, METH_VARARGS, gather_doc},
    {"name_indices", name_indices, METH_VARARGS, name_indices_doc},
    {"names_value_end", names_value_end, METH_VARARGS, names_value_end_doc},
    {"support_json", support_json, METH_VARARGS, support_json_doc},
    {"scan_shield_table", scan_shield_table, METH_VARARGS, scan_shield_table_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "ltlshield._jsonio",
    "Compiled JSON byte kernels of large counts.json / shield.json files (optional;"
    " ltlshield/jsonio.py).",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__jsonio(void) { return PyModule_Create(&module); }
