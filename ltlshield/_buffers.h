/* Buffer helpers shared by ltlshield's optional C extensions (_kernels.c, _online.c,
 * _growth.c): one-dimensional C-contiguous arrays through the Python buffer protocol (no
 * numpy C API), with their kinds checked before any kernel reads them.
 */
#ifndef LTLSHIELD_BUFFERS_H
#define LTLSHIELD_BUFFERS_H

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

/* A C-contiguous one-dimensional buffer of kind `kind`: 'i' (int32 or int64), 'd' (float64),
 * 'b' / '?' (bool, uint8 or int8) or '*' (any item type: copied by bytes); `writable` asks
 * for a writable one.  TypeError naming `name` otherwise. */
static int get(PyObject *obj, Buf *b, char kind, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) {
        PyErr_Format(PyExc_TypeError, "%s: expected a contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '<' || *f == '=' || *f == '@' || *f == '|') f++;
    int boolean = kind == 'b' || kind == '?', ok;
    if (kind == '*') {
        ok = 1;
    } else if (kind == 'd') {
        ok = (f[0] == 'd' && f[1] == 0 && b->view.itemsize == 8);
    } else if (boolean) {
        ok = (f[1] == 0 && (f[0] == '?' || f[0] == 'B' || f[0] == 'b') && b->view.itemsize == 1);
    } else {
        ok = (f[1] == 0 && (f[0] == 'i' || f[0] == 'l' || f[0] == 'q') &&
              (b->view.itemsize == 4 || b->view.itemsize == 8));
    }
    if (!ok || b->view.ndim > 1) {
        PyErr_Format(PyExc_TypeError, "%s: expected a one-dimensional %sarray", name,
                     kind == '*' ? "" : kind == 'd' ? "float64 " : boolean ? "bool "
                                                                        : "int32 or int64 ");
        release(b);
        return -1;
    }
    return 0;
}

/* The number of items. */
static inline Py_ssize_t len_of(const Buf *b) { return b->view.len / b->view.itemsize; }

/* Item i of an int32 or int64 buffer. */
static inline int64_t at(const Buf *b, Py_ssize_t i) {
    return b->view.itemsize == 4 ? (int64_t)((const int32_t *)b->view.buf)[i]
                                 : ((const int64_t *)b->view.buf)[i];
}

/* Writes v to item i of an int32 or int64 buffer. */
static inline void put(const Buf *b, Py_ssize_t i, int64_t v) {
    if (b->view.itemsize == 4)
        ((int32_t *)b->view.buf)[i] = (int32_t)v;
    else
        ((int64_t *)b->view.buf)[i] = v;
}

#endif
