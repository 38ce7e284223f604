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

/* One array argument of a kernel: the object, the Buf it fills, and get()'s kind, writable
 * flag and name.  A kernel lists its arrays in a table, takes them with get_all() and gives
 * them back with release_all() (the place of the get / release chains each kernel wrote out). */
typedef struct {
    PyObject *obj;
    Buf *buf;
    char kind;
    int writable;
    const char *name;
} Arg;

#define N_ARGS(table) (sizeof(table) / sizeof((table)[0]))

/* get() every argument of the table in order: 0, or -1 with the first refusal's TypeError
 * set (the arguments taken before stay held: release_all gives every one back). */
static inline int get_all(const Arg *args, size_t n) {
    for (size_t i = 0; i < n; i++)
        if (get(args[i].obj, args[i].buf, args[i].kind, args[i].writable, args[i].name))
            return -1;
    return 0;
}

/* release() the Buf of every argument of the table (held or not). */
static inline void release_all(const Arg *args, size_t n) {
    for (size_t i = 0; i < n; i++) release(args[i].buf);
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
