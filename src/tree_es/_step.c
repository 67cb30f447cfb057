/* One lockstep step of a batched tree in C: Algorithm 2 (activate) for every live row, the
 * node visits, the action map and the step's bookkeeping, in one call each (tree_es.compiled,
 * tree_es.runners.lockstep). Optional: without a compiler the package runs the same
 * arithmetic in numpy.
 *
 * Bit for bit equal to the numpy path: every dot product is numpy's `(w * x).sum(-1)` over a
 * contiguous last axis, i.e. the products rounded one by one, then np.add.reduce's order of
 * additions (0.0 plus numpy's pairwise sum, below), then `+ bias`;
 * no fused multiply-add (built with -ffp-contract=off). tests/test_step_kernel.py checks
 * equality with the numpy path on random and adversarial values.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* numpy's pairwise summation (numpy/_core/src/umath/loops_utils.h.src, PW_BLOCKSIZE 128) */
static double pairwise(const double *a, Py_ssize_t n)
{
    if (n < 8) {
        double res = 0.;
        for (Py_ssize_t i = 0; i < n; i++) {
            res += a[i];
        }
        return res;
    }
    if (n <= 128) {
        double r[8];
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) {
            r[j] = a[j];
        }
        for (i = 8; i < n - (n % 8); i += 8) {
            for (int j = 0; j < 8; j++) {
                r[j] += a[i + j];
            }
        }
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) {
            res += a[i];
        }
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise(a, n2) + pairwise(a + n2, n - n2);
}

/* np.add.reduce of n >= 1 contiguous doubles: its identity 0.0 plus the pairwise sum (so a sum
 * of negative zeros is +0.0, as in numpy) */
static double np_sum(const double *a, Py_ssize_t n) { return 0.0 + pairwise(a, n); }

/* numpy's (w * x).sum(-1): the products rounded one by one, then np_sum's additions. Up to 128
 * terms the products go straight into pairwise's accumulators (the same roundings, in the same
 * order, as summing an array of them); longer ones go through tmp. */
static double dot(const double *w, const double *x, Py_ssize_t d, double *tmp)
{
    if (d < 8) {
        double res = 0.;
        for (Py_ssize_t k = 0; k < d; k++) {
            double p = w[k] * x[k];
            res += p;
        }
        return 0.0 + res;
    }
    if (d <= 128) {
        double r[8];
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) {
            r[j] = w[j] * x[j];
        }
        for (i = 8; i < d - (d % 8); i += 8) {
            for (int j = 0; j < 8; j++) {
                double p = w[i + j] * x[i + j];
                r[j] += p;
            }
        }
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < d; i++) {
            double p = w[i] * x[i];
            res += p;
        }
        return 0.0 + res;
    }
    for (Py_ssize_t k = 0; k < d; k++) {
        tmp[k] = w[k] * x[k];
    }
    return np_sum(tmp, d);
}

/* A buffer's struct format without its byte-order prefix ('<', '=', '@': native here). */
static const char *format_of(const Py_buffer *view)
{
    const char *f = view->format ? view->format : "B";
    return (f[0] == '<' || f[0] == '=' || f[0] == '@') ? f + 1 : f;
}

/* A C-contiguous buffer of `obj` with struct format `fmt` and exactly `count` items. */
static int get(PyObject *obj, Py_buffer *view, int writable, const char *fmt, Py_ssize_t count, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous%s array", name, writable ? " writable" : "");
        return -1;
    }
    const char *f = view->format ? view->format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') {
        f++;
    }
    int same = strcmp(f, fmt) == 0 || (fmt[0] == 'q' && strcmp(f, "l") == 0 && sizeof(long) == 8);
    if (!same || view->len != count * view->itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of format '%s', got %zd bytes of '%s'", name, count,
                     fmt, view->len, f);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* A batched tree's arrays and an action map (see `act`), as raw pointers. */
typedef struct {
    Py_ssize_t d, a, S, L, nodes;
    const int64_t *left, *right, *pos;
    const double *sw, *sb, *lw, *lb;
    int linear, mode;
    int64_t *counts;
    double *out;
    const double *low, *high;
    void *acts;
} Act;

/* Algorithm 2 for rows 0..n-1 of X, with node visits and the action map; -1 (error set) on a
 * malformed structure or no memory. */
static int act_rows(const Act *A, Py_ssize_t n, const double *X)
{
    const Py_ssize_t d = A->d, a = A->a, S = A->S, L = A->L, nodes = A->nodes;
    double stack[256]; /* `dot`'s scratch for more than 128 inputs */
    double *tmp = d <= 256 ? stack : PyMem_Malloc(sizeof(double) * (size_t)d);
    if (tmp == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t r = 0; r < n; r++) {
        const double *x = X + r * d;
        int64_t node = 0;
        Py_ssize_t hops = 0;
        while (A->left[node] >= 0) {
            if (A->counts) {
                A->counts[r * nodes + node] += 1;
            }
            int64_t p = A->pos[node];
            double s = dot(A->sw + (r * S + p) * d, x, d, tmp) + A->sb[r * S + p];
            node = s > 0.0 ? A->left[node] : A->right[node]; /* NaN > 0 is false: right, as Tree.leaf_for */
            if (node < 0 || node >= nodes || ++hops > nodes) {
                PyErr_SetString(PyExc_ValueError, "act: malformed tree structure");
                if (tmp != stack) {
                    PyMem_Free(tmp);
                }
                return -1;
            }
        }
        if (A->counts) {
            A->counts[r * nodes + node] += 1;
        }
        int64_t q = A->pos[node];
        double *o = A->out + r * a;
        for (Py_ssize_t j = 0; j < a; j++) {
            if (A->linear) {
                Py_ssize_t at = (r * L + q) * a + j;
                o[j] = dot(A->lw + at * d, x, d, tmp) + A->lb[at];
            }
            else {
                o[j] = A->lw[(r * L + q) * a + j];
            }
        }
        if (A->mode == 1) { /* np.argmax: the first maximum, a NaN counts as the maximum */
            int32_t best = 0;
            double m = o[0];
            if (!isnan(m)) {
                for (Py_ssize_t j = 1; j < a; j++) {
                    if (!(o[j] <= m)) {
                        m = o[j];
                        best = (int32_t)j;
                        if (isnan(m)) {
                            break;
                        }
                    }
                }
            }
            ((int32_t *)A->acts)[r] = best;
        }
        else if (A->mode == 2) { /* np.minimum(np.maximum(o, low), high).astype(float32) */
            for (Py_ssize_t j = 0; j < a; j++) {
                double y = (o[j] >= A->low[j] || isnan(o[j])) ? o[j] : A->low[j];
                y = (y <= A->high[j] || isnan(y)) ? y : A->high[j];
                ((float *)A->acts)[r * a + j] = (float)y;
            }
        }
    }
    if (tmp != stack) {
        PyMem_Free(tmp);
    }
    return 0;
}

#define NVIEWS 40

/* Buffers taken for one call, released together. */
typedef struct {
    Py_buffer v[NVIEWS];
    int got;
} Views;

static void release(Views *V)
{
    for (int i = 0; i < V->got; i++) {
        PyBuffer_Release(&V->v[i]);
    }
    V->got = 0;
}

/* The buffer of obj (see `get`) in V; NULL (error set) if it is not what is expected. */
static void *take(Views *V, PyObject *obj, int writable, const char *fmt, Py_ssize_t count, const char *name)
{
    if (V->got >= NVIEWS) {
        PyErr_SetString(PyExc_RuntimeError, "too many buffers");
        return NULL;
    }
    if (get(obj, &V->v[V->got], writable, fmt, count, name) < 0) {
        return NULL;
    }
    return V->v[V->got++].buf;
}

/* The tree's arrays (n rows, X excluded) into A: (a, S, L, nodes, left, right, pos, split_w,
 * split_b, leaf_w, leaf_b, linear, counts, out, mode, low, high, acts) from `args` at `d`;
 * -1 (error set) if an array is not what is expected. `writable`: the weights too (compact). */
static int parse_tree(Views *V, PyObject *args, Py_ssize_t n, Py_ssize_t d, int writable, Act *A)
{
    PyObject *oleft, *oright, *opos, *osw, *osb, *olw, *olb, *ocounts, *oout, *olow, *ohigh, *oacts;
    if (!PyArg_ParseTuple(args, "nnnnOOOOOOOpOOiOOO", &A->a, &A->S, &A->L, &A->nodes, &oleft, &oright, &opos, &osw,
                          &osb, &olw, &olb, &A->linear, &ocounts, &oout, &A->mode, &olow, &ohigh, &oacts)) {
        return -1;
    }
    const Py_ssize_t a = A->a, S = A->S, L = A->L, nodes = A->nodes;
    A->d = d;
    if (d < 1 || a < 1 || n < 0 || nodes < 1 || A->mode < 0 || A->mode > 2) {
        PyErr_SetString(PyExc_ValueError, "act: bad sizes or mode");
        return -1;
    }
    if (!(A->left = take(V, oleft, 0, "q", nodes, "left")) || !(A->right = take(V, oright, 0, "q", nodes, "right")) ||
        !(A->pos = take(V, opos, 0, "q", nodes, "pos")) ||
        !(A->sw = take(V, osw, writable, "d", n * S * d, "split_w")) ||
        !(A->sb = take(V, osb, writable, "d", n * S, "split_b")) ||
        !(A->lw = take(V, olw, writable, "d", n * L * a * (A->linear ? d : 1), "leaf_w")) ||
        !(A->lb = take(V, olb, writable, "d", A->linear ? n * L * a : 0, "leaf_b")) ||
        !(A->out = take(V, oout, 1, "d", n * a, "out"))) {
        return -1;
    }
    A->counts = NULL;
    if (ocounts != Py_None && !(A->counts = take(V, ocounts, 1, "q", n * nodes, "counts"))) {
        return -1;
    }
    A->low = A->high = NULL;
    A->acts = NULL;
    if (A->mode == 1 && !(A->acts = take(V, oacts, 1, "i", n, "acts"))) {
        return -1;
    }
    if (A->mode == 2 && (!(A->low = take(V, olow, 0, "d", a, "low")) || !(A->high = take(V, ohigh, 0, "d", a, "high")) ||
                         !(A->acts = take(V, oacts, 1, "f", n * a, "acts")))) {
        return -1;
    }
    return 0;
}

/* act(n, d, X, tree) -> None, tree = (a, S, L, nodes, left, right, pos, split_w, split_b, leaf_w,
 * leaf_b, linear, counts, out, mode, low, high, acts)
 *
 * X (n, d) float64 inputs; left/right/pos (nodes,) int64: children (-1 at leaves) and each
 * node's index among the splits or among the leaves; split_w (n, S, d), split_b (n, S);
 * leaf_w (n, L, a, d) linear or (n, L, a) constant, leaf_b (n, L, a) (linear only);
 * counts (n, nodes) int64 or None; out (n, a) float64: the reached leaves' outputs.
 * mode 0: no action; 1: argmax into acts (n,) int32; 2: clip into [low, high] into acts
 * (n, a) float32 (np.maximum then np.minimum, NaN kept, then the float32 cast).
 */
static PyObject *act(PyObject *self, PyObject *args)
{
    Py_ssize_t n, d;
    PyObject *oX, *tree;
    if (!PyArg_ParseTuple(args, "nnOO!", &n, &d, &oX, &PyTuple_Type, &tree)) {
        return NULL;
    }
    Views V = {.got = 0};
    Act A;
    PyObject *result = NULL;
    const double *X;
    if (parse_tree(&V, tree, n, d, 0, &A) == 0 && (X = take(&V, oX, 0, "d", n * d, "X")) && act_rows(&A, n, X) == 0) {
        result = Py_None;
        Py_INCREF(result);
    }
    release(&V);
    return result;
}

/* The float32 or float64 buffer of obj with `count` items in V (*single: float32); NULL (no
 * error set) if it is another format or size, NULL with an error set if it has no buffer. */
static const void *floats(Views *V, PyObject *obj, Py_ssize_t count, int *single)
{
    Py_buffer *view = &V->v[V->got];
    if (V->got >= NVIEWS || PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        return NULL;
    }
    V->got++;
    *single = strcmp(format_of(view), "f") == 0;
    if ((!*single && strcmp(format_of(view), "d") != 0) || view->len != count * view->itemsize) {
        return NULL;
    }
    return view->buf;
}

/* value k of a float32 (single) or float64 buffer, as float64 (exact) */
static inline double at(const void *buf, int single, Py_ssize_t k)
{
    return single ? (double)((const float *)buf)[k] : ((const double *)buf)[k];
}

/* book(n, m, ret, rewards, obs) -> bool: ret += rewards (n float64 returns, float64 or float32
 * rewards, added as float64: exact), and whether every return and each of the m observation
 * values is finite afterwards. */
static PyObject *book(PyObject *self, PyObject *args)
{
    PyObject *oret, *orew, *oobs, *result = NULL;
    Py_ssize_t n, m;
    if (!PyArg_ParseTuple(args, "nnOOO", &n, &m, &oret, &orew, &oobs)) {
        return NULL;
    }
    Views V = {.got = 0};
    double *ret;
    const double *obs;
    const void *rew;
    int single;
    if (!(ret = take(&V, oret, 1, "d", n, "ret")) || !(obs = take(&V, oobs, 0, "d", m, "obs"))) {
        goto done;
    }
    if (!(rew = floats(&V, orew, n, &single))) {
        if (!PyErr_Occurred()) {
            PyErr_Format(PyExc_ValueError, "rewards: expected %zd float32 or float64 items", n);
        }
        goto done;
    }
    int finite = 1;
    for (Py_ssize_t i = 0; i < n; i++) {
        ret[i] += at(rew, single, i);
        finite &= isfinite(ret[i]) != 0;
    }
    for (Py_ssize_t i = 0; i < m; i++) {
        finite &= isfinite(obs[i]) != 0;
    }
    result = PyBool_FromLong(finite);
done:
    release(&V);
    return result;
}

/* add_moments(count, sum, sq, obs): sum += obs, sq += obs * obs (the product rounded, then added) */
static PyObject *add_moments(PyObject *self, PyObject *args)
{
    PyObject *osum, *osq, *oobs, *result = NULL;
    Py_ssize_t count;
    if (!PyArg_ParseTuple(args, "nOOO", &count, &osum, &osq, &oobs)) {
        return NULL;
    }
    Views V = {.got = 0};
    double *s, *q;
    const double *o;
    if ((s = take(&V, osum, 1, "d", count, "sum")) && (q = take(&V, osq, 1, "d", count, "sq")) &&
        (o = take(&V, oobs, 0, "d", count, "obs"))) {
        for (Py_ssize_t i = 0; i < count; i++) {
            double o2 = o[i] * o[i];
            s[i] += o[i];
            q[i] += o2;
        }
        result = Py_None;
        Py_INCREF(result);
    }
    release(&V);
    return result;
}

/* ended(n, got, ids, done, trunc) -> list | None: the positions k where done[k] or trunc[k], if
 * the pool answered for the envs `ids` in their order (got == ids), else None (to reorder). */
static PyObject *ended(PyObject *self, PyObject *args)
{
    PyObject *ogot, *oids, *odone, *otrunc, *result = NULL;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "nOOOO", &n, &ogot, &oids, &odone, &otrunc)) {
        return NULL;
    }
    Views V = {.got = 0};
    const int32_t *g, *ids;
    const char *dn, *tr;
    if (!(g = take(&V, ogot, 0, "i", n, "got")) || !(ids = take(&V, oids, 0, "i", n, "ids")) ||
        !(dn = take(&V, odone, 0, "?", n, "done")) || !(tr = take(&V, otrunc, 0, "?", n, "trunc"))) {
        goto done;
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        if (g[k] != ids[k]) {
            result = Py_None;
            Py_INCREF(result);
            goto done;
        }
    }
    result = PyList_New(0);
    for (Py_ssize_t k = 0; result != NULL && k < n; k++) {
        if (dn[k] || tr[k]) {
            PyObject *i = PyLong_FromSsize_t(k);
            if (i == NULL || PyList_Append(result, i) < 0) {
                Py_XDECREF(i);
                Py_CLEAR(result);
                break;
            }
            Py_DECREF(i);
        }
    }
done:
    release(&V);
    return result;
}

/* Move the rows where keep is true of an array of n rows (`bytes` in all) to its front. */
static void compact_rows(char *buf, Py_ssize_t bytes, Py_ssize_t n, const char *keep)
{
    if (n == 0 || bytes == 0) {
        return;
    }
    Py_ssize_t row = bytes / n, j = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (keep[i]) {
            if (i != j) {
                memmove(buf + j * row, buf + i * row, (size_t)row);
            }
            j++;
        }
    }
}

/* A lockstep's state for `step_rows`: its live arrays (n rows at parse time, kept in front as
 * rows end), its results by row, its moments, its tree and the control's shared values. */
typedef struct {
    Py_ssize_t d, K;
    int32_t *ids;
    double *obs64, *ret, *sum, *sq, *returns, *res_sum, *res_sq;
    int64_t *live, *start, *lengths, *res_counts;
    signed char *stop;
    int64_t *steps, *limit;
    Act A;
} Rows;

/* Rows from (ids, obs64, ret, live, start, results, moments, tree, ctl) of n live rows with d
 * inputs (see `step`); -1 (error set) if an array is not what is expected. */
static int parse_rows(Views *V, Py_ssize_t n, Py_ssize_t d, PyObject *oids, PyObject *oobs64, PyObject *oret,
                      PyObject *olive, PyObject *ostart, PyObject *results, PyObject *moments, PyObject *tree,
                      PyObject *ctl, Rows *R)
{
    const Py_ssize_t m = n * d;
    memset(R, 0, sizeof(*R));
    R->d = d;
    if (!PyTuple_Check(results) || !PyTuple_Check(tree)) {
        PyErr_SetString(PyExc_TypeError, "step: results and tree must be tuples");
        return -1;
    }
    if (!(R->ids = take(V, oids, 1, "i", n, "ids")) || !(R->obs64 = take(V, oobs64, 1, "d", m, "obs64")) ||
        !(R->ret = take(V, oret, 1, "d", n, "ret")) || !(R->live = take(V, olive, 1, "q", n, "live")) ||
        !(R->start = take(V, ostart, 1, "q", n, "start")) || parse_tree(V, tree, n, d, 1, &R->A) < 0) {
        return -1;
    }
    PyObject *oreturns, *olengths, *orc, *ors, *orq;
    if (!PyArg_ParseTuple(results, "OOOOO", &oreturns, &olengths, &orc, &ors, &orq)) {
        return -1;
    }
    const Py_ssize_t K = R->K = PyObject_Length(oreturns);
    if (K < 0 || !(R->returns = take(V, oreturns, 1, "d", K, "returns")) ||
        !(R->lengths = take(V, olengths, 1, "q", K, "lengths")) ||
        (orc != Py_None && !(R->res_counts = take(V, orc, 1, "q", K * R->A.nodes, "result counts"))) ||
        (ors != Py_None && !(R->res_sum = take(V, ors, 1, "d", K * d, "obs_sum"))) ||
        (orq != Py_None && !(R->res_sq = take(V, orq, 1, "d", K * d, "obs_sq")))) {
        return -1;
    }
    if ((orc != Py_None) != (R->A.counts != NULL) || (ors != Py_None) != (moments != Py_None)) {
        PyErr_SetString(PyExc_ValueError, "step: counts and moments must be kept both live and in the results");
        return -1;
    }
    if (moments != Py_None) {
        PyObject *osum, *osq;
        if (!PyTuple_Check(moments) || !PyArg_ParseTuple(moments, "OO", &osum, &osq) ||
            !(R->sum = take(V, osum, 1, "d", m, "sum")) || !(R->sq = take(V, osq, 1, "d", m, "sq"))) {
            return -1;
        }
    }
    if (ctl != Py_None) {
        PyObject *ostop, *osteps, *olimit;
        if (!PyTuple_Check(ctl) || !PyArg_ParseTuple(ctl, "OOO", &ostop, &osteps, &olimit) ||
            !(R->stop = take(V, ostop, 1, "b", 1, "stop")) || !(R->steps = take(V, osteps, 1, "q", 1, "steps")) ||
            !(R->limit = take(V, olimit, 0, "q", 1, "limit"))) {
            return -1;
        }
    }
    return 0;
}

/* One step of the n live rows of R at lockstep step t (see `step`): the pool's answer (g, dn,
 * tr: n each; obs: n * d values and rew: n, float32 where single_*). Returns the rows kept, -1
 * (the long way: nothing written; also when the first row reaches the `limit` steps of
 * episodes, if limit > 0), -2 (stopped), -3 (past the step budget), or -4 (error set). */
static Py_ssize_t step_rows(Rows *R, Py_ssize_t n, Py_ssize_t t, Py_ssize_t limit, const int32_t *g, const char *dn,
                            const char *tr, const void *obs, int single_obs, const void *rew, int single_rew)
{
    const Py_ssize_t d = R->d, m = n * d, K = R->K;
    Act *A = &R->A;
    double *ret = R->ret, *obs64 = R->obs64, *sum = R->sum, *sq = R->sq;
    int64_t *live = R->live, *start = R->start;
    if (limit > 0 && n > 0 && t - start[0] >= limit) { /* rows join at the end: start[0] is the least */
        return -1;
    }
    for (Py_ssize_t k = 0; k < n; k++) { /* everything checked before anything is written */
        if (g[k] != R->ids[k] || !isfinite(ret[k] + at(rew, single_rew, k))) {
            return -1;
        }
    }
    for (Py_ssize_t i = 0; i < m; i++) {
        if (!isfinite(at(obs, single_obs, i))) {
            return -1;
        }
    }
    if (R->stop) { /* Control.tick */
        if (*R->stop) {
            return -2;
        }
        *R->steps += n;
        if (*R->limit && *R->steps > *R->limit) {
            return -3;
        }
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        ret[k] += at(rew, single_rew, k);
    }
    for (Py_ssize_t i = 0; i < m; i++) {
        obs64[i] = at(obs, single_obs, i);
    }
    Py_ssize_t kept = 0;
    char keep_stack[1024];
    char *keep = n <= 1024 ? keep_stack : PyMem_Malloc((size_t)n);
    if (keep == NULL) {
        PyErr_NoMemory();
        return -4;
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        keep[k] = !(dn[k] || tr[k]);
        kept += keep[k];
        if (!keep[k]) {
            int64_t row = live[k];
            if (row < 0 || row >= K) {
                PyErr_SetString(PyExc_ValueError, "step: a live row outside the results");
                if (keep != keep_stack) {
                    PyMem_Free(keep);
                }
                return -4;
            }
            R->returns[row] = ret[k];
            R->lengths[row] = t - start[k];
            if (R->res_counts) {
                memcpy(R->res_counts + row * A->nodes, A->counts + k * A->nodes, sizeof(int64_t) * (size_t)A->nodes);
            }
            if (R->res_sum) {
                memcpy(R->res_sum + row * d, sum + k * d, sizeof(double) * (size_t)d);
                memcpy(R->res_sq + row * d, sq + k * d, sizeof(double) * (size_t)d);
            }
        }
    }
    if (kept < n) {
        const Py_ssize_t wl = n * A->L * A->a * (A->linear ? d : 1);
        compact_rows((char *)live, n * 8, n, keep);
        compact_rows((char *)ret, n * 8, n, keep);
        compact_rows((char *)start, n * 8, n, keep);
        compact_rows((char *)R->ids, n * 4, n, keep);
        compact_rows((char *)obs64, m * 8, n, keep);
        compact_rows((char *)A->sw, n * A->S * d * 8, n, keep);
        compact_rows((char *)A->sb, n * A->S * 8, n, keep);
        compact_rows((char *)A->lw, wl * 8, n, keep);
        compact_rows((char *)A->lb, (A->linear ? n * A->L * A->a : 0) * 8, n, keep);
        if (A->counts) {
            compact_rows((char *)A->counts, n * A->nodes * 8, n, keep);
        }
        if (sum) {
            compact_rows((char *)sum, m * 8, n, keep);
            compact_rows((char *)sq, m * 8, n, keep);
        }
    }
    if (keep != keep_stack) {
        PyMem_Free(keep);
    }
    if (sum) {
        for (Py_ssize_t i = 0; i < kept * d; i++) {
            double o = obs64[i], o2 = o * o;
            sum[i] += o;
            sq[i] += o2;
        }
    }
    if (act_rows(A, kept, obs64) < 0) {
        return -4;
    }
    return kept;
}

/* The pool's answer to a step of n rows with d inputs: (env ids, obs, rewards, done, trunc)
 * into V; 0, 1 (not float32 or float64 values: the long way), or -1 (error set). */
static int parse_answer(Views *V, Py_ssize_t n, Py_ssize_t d, PyObject *ogot, PyObject *oobs, PyObject *orew,
                        PyObject *odone, PyObject *otrunc, const int32_t **g, const char **dn, const char **tr,
                        const void **obs, int *single_obs, const void **rew, int *single_rew)
{
    if (!(*g = take(V, ogot, 0, "i", n, "got")) || !(*dn = take(V, odone, 0, "?", n, "done")) ||
        !(*tr = take(V, otrunc, 0, "?", n, "trunc"))) {
        return -1;
    }
    *obs = floats(V, oobs, n * d, single_obs);
    *rew = *obs ? floats(V, orew, n, single_rew) : NULL;
    if (!*rew) {
        return PyErr_Occurred() ? -1 : 1;
    }
    return 0;
}

/* step(n, d, got, ids, done, trunc, obs, rewards, obs64, ret, live, start, t, limit, results,
 *      moments, tree, ctl) -> int
 *
 * One lockstep step t of n live rows in one call (`Lockstep.fast_step`), if the pool answered
 * for `ids` in order (got == ids), every observation (n * d, float32 or float64) and every
 * return + reward is finite, and no row reaches the `limit` steps of an episode (limit > 0);
 * else -1 and nothing is written (the caller books the step the long way). Then, in order:
 * the control's tick (ctl = (stop, steps, limit) shared values, or None): -2 if stopped, -3 if
 * the steps pass the step budget (the count is kept, nothing else written); ret += rewards;
 * obs64 = obs as float64; the rows that are done or truncated get their results (results =
 * (returns, lengths, counts, obs_sum, obs_sq) by row `live[k]`: the return, t - start[k], the
 * node visits and observation sums; Nones where not kept); every live array
 * (live, ret, start, ids, obs64, the tree's weights and counts, moments = (sum, sq) or None)
 * keeps its other rows, moved to the front; the kept rows add obs64 to their moments; and the
 * tree (act's tuple) acts on them. Returns the number of rows kept, m (the arrays' first m rows
 * hold them; the actions are acts[:m]).
 */
static PyObject *step(PyObject *self, PyObject *args)
{
    Py_ssize_t n, d, t, limit;
    PyObject *ogot, *oids, *odone, *otrunc, *oobs, *orew, *oobs64, *oret, *olive, *ostart, *results, *moments, *tree,
        *ctl;
    if (!PyArg_ParseTuple(args, "nnOOOOOOOOOOnnO!OO!O", &n, &d, &ogot, &oids, &odone, &otrunc, &oobs, &orew,
                          &oobs64, &oret, &olive, &ostart, &t, &limit, &PyTuple_Type, &results, &moments,
                          &PyTuple_Type, &tree, &ctl)) {
        return NULL;
    }
    Views V = {.got = 0};
    Rows R;
    PyObject *result = NULL;
    const int32_t *g;
    const char *dn, *tr;
    const void *obs, *rew;
    int single_obs, single_rew;
    Py_ssize_t code = -1;
    if (parse_rows(&V, n, d, oids, oobs64, oret, olive, ostart, results, moments, tree, ctl, &R) < 0) {
        goto done;
    }
    int answer = parse_answer(&V, n, d, ogot, oobs, orew, odone, otrunc, &g, &dn, &tr, &obs, &single_obs, &rew,
                              &single_rew);
    if (answer < 0) {
        goto done;
    }
    if (answer == 0 && (code = step_rows(&R, n, t, limit, g, dn, tr, obs, single_obs, rew, single_rew)) == -4) {
        goto done;
    }
    result = PyLong_FromSsize_t(code);
done:
    release(&V);
    return result;
}

/* One group of rows in `run`: its pool's calls, its lockstep state and where it stands. */
typedef struct {
    PyObject *recv, *send, *ids, *acts, *message; /* message: [ids[:n], ids[:n], acts[:n]] */
    Py_ssize_t keys[5], n, sent_n, t, limit;
    int pending;
    Views V;
    Rows R;
} Lane;

/* The message `send` takes for the lane's n live rows (rebuilt when n changes). */
static int lane_message(Lane *L)
{
    if (L->message != NULL && L->sent_n == L->n) {
        return 0;
    }
    Py_CLEAR(L->message);
    PyObject *ids = PySequence_GetSlice(L->ids, 0, L->n), *acts = ids ? PySequence_GetSlice(L->acts, 0, L->n) : NULL;
    if (acts != NULL) {
        L->message = PyList_New(3);
    }
    if (L->message == NULL) {
        Py_XDECREF(ids);
        Py_XDECREF(acts);
        return -1;
    }
    Py_INCREF(ids);
    PyList_SET_ITEM(L->message, 0, ids);
    PyList_SET_ITEM(L->message, 1, ids);
    PyList_SET_ITEM(L->message, 2, acts);
    L->sent_n = L->n;
    return 0;
}

/* run(lanes, ctl) -> (code, lane, answer, states)
 *
 * The envpool lanes' lockstep loop (`runners.envpool`, `_Lane.spec`) in one call: lanes is a
 * list of (recv, send, keys, n, d, t, limit, ids, obs64, acts, ret, live, start, results,
 * moments, tree), each with a step in flight for its n live rows (ids, obs64, acts: buffers
 * of at least n rows, acts the tree's action buffer; ret, live, start, moments and the tree's
 * arrays: exactly n rows). In turn, each lane with a step in flight receives it (recv() -> a
 * sequence whose items at keys are the pool's (env ids, obs, rewards, done, trunc)), books it
 * as `step` does (obs64 and acts: their first rows), and sends the next actions
 * (send([ids[:m], ids[:m], acts[:m]])); until no lane has rows left (code 0), or a step goes
 * the long way (-1: the step limit, a non-finite value, another order or format; `lane` is
 * its index and `answer` its 5 arrays, received, not booked), or the control stops (-2) or the
 * step budget is passed (-3, as for -2 the step is not booked). `states` holds each lane's
 * (rows live, lockstep step count, step in flight).
 */
static PyObject *run(PyObject *self, PyObject *args)
{
    PyObject *olanes, *ctl, *result = NULL, *answer = NULL;
    if (!PyArg_ParseTuple(args, "O!O", &PyList_Type, &olanes, &ctl)) {
        return NULL;
    }
    const Py_ssize_t nl = PyList_GET_SIZE(olanes);
    Lane *lanes = PyMem_Calloc((size_t)(nl > 0 ? nl : 1), sizeof(Lane));
    if (lanes == NULL) {
        return PyErr_NoMemory();
    }
    Py_ssize_t code = 0, at = -1, parsed = 0;
    for (; parsed < nl; parsed++) {
        Lane *L = &lanes[parsed];
        PyObject *spec = PyList_GET_ITEM(olanes, parsed), *obs64, *ret, *live, *start, *results, *moments, *tree;
        Py_ssize_t d;
        if (!PyTuple_Check(spec) ||
            !PyArg_ParseTuple(spec, "OO(nnnnn)nnnnOOOOOOOOO", &L->recv, &L->send, &L->keys[0], &L->keys[1],
                              &L->keys[2], &L->keys[3], &L->keys[4], &L->n, &d, &L->t, &L->limit, &L->ids, &obs64,
                              &L->acts, &ret, &live, &start, &results, &moments, &tree)) {
            if (!PyErr_Occurred()) {
                PyErr_SetString(PyExc_TypeError, "run: a lane is a tuple");
            }
            goto fail;
        }
        L->pending = 1;
        L->sent_n = -1;
        if (L->n < 1 || PyObject_Length(L->ids) < L->n || PyObject_Length(obs64) < L->n ||
            PyObject_Length(L->acts) < L->n) {
            if (!PyErr_Occurred()) {
                PyErr_SetString(PyExc_ValueError, "run: ids, obs64 and acts need a row per live row");
            }
            goto fail;
        }
        /* the first n rows of ids and obs64; their buffers stay held by L->V */
        PyObject *ids_n = PySequence_GetSlice(L->ids, 0, L->n), *obs_n = PySequence_GetSlice(obs64, 0, L->n);
        int bad = ids_n == NULL || obs_n == NULL ||
                  parse_rows(&L->V, L->n, d, ids_n, obs_n, ret, live, start, results, moments, tree, ctl, &L->R) < 0;
        Py_XDECREF(ids_n);
        Py_XDECREF(obs_n);
        if (bad) {
            parsed++;
            goto fail;
        }
        /* acts: where the tree writes its actions (checked, so that what is sent is what it wrote) */
        Py_buffer check;
        if (L->R.A.mode == 0 || PyObject_GetBuffer(L->acts, &check, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
            if (!PyErr_Occurred()) {
                PyErr_SetString(PyExc_ValueError, "run: the tree must map its outputs to actions");
            }
            parsed++;
            goto fail;
        }
        int same = check.buf == L->R.A.acts && format_of(&check)[0] == (L->R.A.mode == 1 ? 'i' : 'f');
        PyBuffer_Release(&check);
        if (!same) {
            PyErr_SetString(PyExc_ValueError, "run: acts must be the tree's action buffer");
            parsed++;
            goto fail;
        }
    }
    for (int busy = 1; busy;) {
        busy = 0;
        for (Py_ssize_t i = 0; i < nl; i++) {
            Lane *L = &lanes[i];
            if (!L->pending) {
                continue;
            }
            busy = 1;
            PyObject *got = PyObject_CallNoArgs(L->recv);
            L->pending = 0;
            if (got == NULL) {
                goto fail;
            }
            PyObject *items[5] = {NULL, NULL, NULL, NULL, NULL};
            int ok = 1;
            for (int j = 0; j < 5 && ok; j++) {
                ok = (items[j] = PySequence_GetItem(got, L->keys[j])) != NULL;
            }
            Py_DECREF(got);
            Views W = {.got = 0};
            const int32_t *g = NULL;
            const char *dn = NULL, *tr = NULL;
            const void *obs = NULL, *rew = NULL;
            int single_obs = 0, single_rew = 0;
            Py_ssize_t kept = -4;
            int parsed_answer = ok ? parse_answer(&W, L->n, L->R.d, items[0], items[1], items[2], items[3], items[4],
                                                  &g, &dn, &tr, &obs, &single_obs, &rew, &single_rew)
                                   : -1;
            if (parsed_answer == 1) {
                kept = -1;
            }
            else if (parsed_answer == 0) {
                kept = step_rows(&L->R, L->n, L->t + 1, L->limit, g, dn, tr, obs, single_obs, rew, single_rew);
            }
            release(&W);
            if (kept == -1) {
                answer = PyTuple_New(5);
                for (int j = 0; j < 5; j++) {
                    if (answer != NULL) {
                        PyTuple_SET_ITEM(answer, j, items[j]);
                    }
                    else {
                        Py_XDECREF(items[j]);
                    }
                }
                if (answer == NULL) {
                    goto fail;
                }
                code = -1;
                at = i;
                goto out;
            }
            for (int j = 0; j < 5; j++) {
                Py_XDECREF(items[j]);
            }
            if (kept == -4) {
                goto fail;
            }
            if (kept < 0) { /* -2, -3: the step is not booked */
                code = kept;
                at = i;
                goto out;
            }
            L->t += 1;
            L->n = kept;
            if (kept == 0) {
                continue;
            }
            if (lane_message(L) < 0) {
                goto fail;
            }
            PyObject *sent = PyObject_CallOneArg(L->send, L->message);
            if (sent == NULL) {
                goto fail;
            }
            Py_DECREF(sent);
            L->pending = 1;
        }
    }
out:;
    PyObject *states = PyList_New(nl);
    for (Py_ssize_t i = 0; states != NULL && i < nl; i++) {
        PyObject *st = Py_BuildValue("(nnO)", lanes[i].n, lanes[i].t, lanes[i].pending ? Py_True : Py_False);
        if (st == NULL) {
            Py_CLEAR(states);
            break;
        }
        PyList_SET_ITEM(states, i, st);
    }
    if (states != NULL) {
        result = Py_BuildValue("(nnON)", code, at, answer ? answer : Py_None, states);
    }
fail:
    for (Py_ssize_t i = 0; i < parsed && i < nl; i++) {
        release(&lanes[i].V);
        Py_CLEAR(lanes[i].message);
    }
    Py_XDECREF(answer);
    PyMem_Free(lanes);
    return result;
}

/* compact(n, keep, arrays) -> m: in each C-contiguous writable array of `arrays` (a tuple),
 * whose first axis has n rows, move the rows where keep (n bools) is true to the front, in
 * order; m rows are kept. The caller then uses array[:m] (still C-contiguous): the rows that
 * go on without a new array per step. */
static PyObject *compact(PyObject *self, PyObject *args)
{
    PyObject *okeep, *arrays;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "nOO!", &n, &okeep, &PyTuple_Type, &arrays)) {
        return NULL;
    }
    Py_buffer vk;
    if (get(okeep, &vk, 0, "?", n, "keep") < 0) {
        return NULL;
    }
    const char *keep = vk.buf;
    Py_ssize_t m = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        m += keep[i] != 0;
    }
    Py_ssize_t count = PyTuple_GET_SIZE(arrays);
    for (Py_ssize_t a = 0; a < count; a++) { /* check every array before moving any row */
        Py_buffer v;
        if (PyObject_GetBuffer(PyTuple_GET_ITEM(arrays, a), &v, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0) {
            PyErr_Format(PyExc_ValueError, "compact: array %zd is not C-contiguous and writable", a);
            PyBuffer_Release(&vk);
            return NULL;
        }
        int bad = n > 0 && v.len % n != 0;
        PyBuffer_Release(&v);
        if (bad) {
            PyErr_Format(PyExc_ValueError, "compact: array %zd does not have %zd rows", a, n);
            PyBuffer_Release(&vk);
            return NULL;
        }
    }
    for (Py_ssize_t a = 0; n > 0 && m < n && a < count; a++) {
        Py_buffer v;
        if (PyObject_GetBuffer(PyTuple_GET_ITEM(arrays, a), &v, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0) {
            PyBuffer_Release(&vk);
            return NULL;
        }
        compact_rows(v.buf, v.len, n, keep);
        PyBuffer_Release(&v);
    }
    PyBuffer_Release(&vk);
    return PyLong_FromSsize_t(m);
}

/* np_sum(values) -> float: np.add.reduce of a contiguous float64 vector, as the kernel sums
 * (for the tests that pin the order of additions) */
static PyObject *sum(PyObject *self, PyObject *args)
{
    PyObject *obj;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "nO", &n, &obj)) {
        return NULL;
    }
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "np_sum: needs at least one value");
        return NULL;
    }
    Py_buffer v;
    if (get(obj, &v, 0, "d", n, "values") < 0) {
        return NULL;
    }
    double s = np_sum(v.buf, n);
    PyBuffer_Release(&v);
    return PyFloat_FromDouble(s);
}

static PyMethodDef methods[] = {
    {"act", act, METH_VARARGS, "Algorithm 2 for every row, node visits and the action map, in one call."},
    {"book", book, METH_VARARGS, "Add a step's rewards to the returns; whether returns and observations are finite."},
    {"add_moments", add_moments, METH_VARARGS, "Add observations and their squares to running sums."},
    {"ended", ended, METH_VARARGS, "The positions of the rows that ended, if a pool answered in order."},
    {"step", step, METH_VARARGS, "Book a lockstep step and give the next actions, when no row ends."},
    {"run", run, METH_VARARGS, "Step envpool lanes in lockstep until they end or a step goes the long way."},
    {"compact", compact, METH_VARARGS, "Move the kept rows of several arrays to their fronts, in place."},
    {"np_sum", sum, METH_VARARGS, "np.add.reduce of a float64 vector, in the kernel's order of additions."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_step", "tree-es's lockstep step kernel.", -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__step(void) { return PyModule_Create(&module); }
