/* One row's ranked allowed list as one integer (shield/table.ranked_keys), shared by
 * _kernels.ranked_keys and _growth.table_rows so both give the same keys.  For n_actions
 * a (1 to 8) actions the weights are (a + 1) ** rank; the key sums (b + 1) * weight[rank(b)]
 * over the allowed actions b, rank(b) = how many allowed actions come first (a higher value
 * first, ties in action order). */
#ifndef LTLSHIELD_RANKED_H
#define LTLSHIELD_RANKED_H

#include <Python.h>
#include <stdint.h>

/* weight[i] = (n_a + 1) ** i for i = 0..8. */
static inline void rank_weights(Py_ssize_t n_a, int64_t weight[9]) {
    weight[0] = 1;
    for (int i = 1; i <= 8; i++) weight[i] = weight[i - 1] * (n_a + 1);
}

static inline int64_t ranked_key(const double *row, const unsigned char *allowed, Py_ssize_t n_a,
                                 const int64_t weight[9]) {
    int64_t key = 0;
    for (Py_ssize_t a = 0; a < n_a; a++) {
        if (!allowed[a]) continue;
        int rank = 0;
        for (Py_ssize_t b = 0; b < a; b++) rank += allowed[b] && row[b] >= row[a];
        for (Py_ssize_t b = a + 1; b < n_a; b++) rank += allowed[b] && row[b] > row[a];
        key += (int64_t)(a + 1) * weight[rank];
    }
    return key;
}

#endif
