/* Compiled solver kernels of ltlshield (optional: built by `pip install` when a C compiler is
 * present; every caller keeps a numpy path, see ltlshield/solve/native.py).
 *
 * The one thing numpy and scipy cannot fuse is the max over actions inside a sweep: a
 * Gauss-Seidel backup of state p needs max_a sum_j P(p, a, j) x_j with the x_j already
 * updated in this sweep.  `max_backup` does exactly that over the product's own CSR arrays
 * (rows p * n_actions + a, no copy, no column remap), in the order the caller gives.
 *
 * Only the Python buffer protocol is used (no numpy C API, so no build-time numpy).  Every
 * index is checked before it is used; the loops run without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>

typedef struct {
    Py_buffer view;
    int held;
} Buf;

static void release(Buf *b) {
    if (b->held) {
        PyBuffer_Release(&b->view);
        b->held = 0;
    }
}

/* A C-contiguous one-dimensional buffer of `itemsize`-byte items of format kind `kind`
 * ('i' signed integer, 'd' float64); `writable` asks for a writable one. */
static int get(PyObject *obj, Buf *b, char kind, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) {
        PyErr_Format(PyExc_TypeError, "%s: expected a contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    int ok;
    if (kind == 'd') {
        ok = (f[0] == 'd' && f[1] == 0 && b->view.itemsize == 8);
    } else {
        ok = (f[1] == 0 && (f[0] == 'i' || f[0] == 'l' || f[0] == 'q') &&
              (b->view.itemsize == 4 || b->view.itemsize == 8));
    }
    if (!ok || b->view.ndim > 1) {
        PyErr_Format(PyExc_TypeError, "%s: expected a one-dimensional %s array", name,
                     kind == 'd' ? "float64" : "int32 or int64");
        release(b);
        return -1;
    }
    return 0;
}

static inline int64_t at(const Buf *b, Py_ssize_t i) {
    return b->view.itemsize == 4 ? (int64_t)((const int32_t *)b->view.buf)[i]
                                 : ((const int64_t *)b->view.buf)[i];
}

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

static PyMethodDef methods[] = {
    {"max_backup", (PyCFunction)(void (*)(void))max_backup, METH_VARARGS | METH_KEYWORDS,
     max_backup_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "ltlshield._kernels",
    "Compiled solver kernels (optional; ltlshield/solve/native.py has the numpy fallback).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
