/* The compiled lockstep step of a population of trees (tree_es.runners.lockstep says when it
 * runs): Algorithm 2 for every live row with its node visits, observation sums and action
 * (`act`), and the step's booking (`book`: rewards, the rows that end and their results, the
 * others moved to the front of every live array), over the arrays one `Population` object
 * holds; and the envpool runner's loop over its groups of rows stepping them with the same two
 * (`Population.run`). Optional: without a compiler `Lockstep`'s numpy path and the Python
 * loop (`runners.envpool._Lane.step`), the references this is tested against, do the same.
 *
 * Bit for bit equal to it: every dot product is numpy's `(w * x).sum(-1)` over a contiguous
 * last axis (the products rounded one by one, then np.add.reduce's order of additions: 0.0
 * plus numpy's pairwise sum), then `+ bias`; no fused multiply-add (-ffp-contract=off).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* numpy's pairwise summation (numpy/_core/src/umath/loops_utils.h.src, PW_BLOCKSIZE 128) of the
 * products w[i] * x[i], each product rounded before it is added (as numpy sums `w * x`) */
static double pairwise(const double *w, const double *x, Py_ssize_t n)
{
    if (n < 8) {
        double res = 0.;
        for (Py_ssize_t i = 0; i < n; i++) {
            double p = w[i] * x[i];
            res += p;
        }
        return res;
    }
    if (n <= 128) {
        double r[8];
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) {
            r[j] = w[j] * x[j];
        }
        for (i = 8; i < n - (n % 8); i += 8) {
            for (int j = 0; j < 8; j++) {
                double p = w[i + j] * x[i + j];
                r[j] += p;
            }
        }
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) {
            double p = w[i] * x[i];
            res += p;
        }
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise(w, x, n2) + pairwise(w + n2, x + n2, n - n2);
}

/* np.add.reduce(w * x) of n >= 1 terms: its identity 0.0 plus the pairwise sum (so a sum of
 * negative zeros is +0.0, as in numpy) */
static double dot(const double *w, const double *x, Py_ssize_t n) { return 0.0 + pairwise(w, x, n); }

/* A C-contiguous buffer of `obj` (`writable`, or read-only) with struct format `fmt` ('q' also
 * takes an 8-byte 'l') and exactly `count` items; -1 (ValueError naming `name`) otherwise. */
static int get(PyObject *obj, Py_buffer *view, int writable, const char *fmt, Py_ssize_t count, const char *name)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous%s array", name, writable ? " writable" : "");
        return -1;
    }
    const char *f = view->format ? view->format : "B";
    f += f[0] == '<' || f[0] == '=' || f[0] == '@'; /* native byte order here */
    int same = strcmp(f, fmt) == 0 || (fmt[0] == 'q' && strcmp(f, "l") == 0 && sizeof(long) == 8);
    if (!same || view->len != count * view->itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of format '%s', got %zd bytes of '%s'", name, count,
                     fmt, view->len, f);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

#define HELD 24

/* One lockstep population: its tree, its n live rows' arrays (their first n rows) and its results. */
typedef struct {
    PyObject_HEAD
    Py_buffer held[HELD]; /* every array's buffer, held while the object lives */
    int nheld;
    Py_ssize_t n, d, a, S, L, nodes, K, limit;
    int linear;
    const int64_t *left, *right, *pos; /* children (-1 at leaves), index among splits or leaves */
    double *sw, *sb, *lw, *lb;         /* the rows' split and leaf weights */
    int64_t *rows, *start, *counts;    /* live: result row, step joined, node visits (or NULL) */
    double *ret, *sum, *sq;            /* live: return so far, observation sums (or NULL) */
    double *returns, *res_sum, *res_sq;
    int64_t *lengths, *res_counts;
    char *bad;
    const double *low, *high; /* the clip's bounds (or NULL) */
} Population;

/* obj.name's buffer (see `get`), held by P; NULL with no error if the attribute is None and
 * `optional`, NULL with an error set otherwise. Does nothing once an error is set, so that a
 * caller checks once after a series of calls. */
static void *hold(Population *P, PyObject *obj, const char *name, int writable, const char *fmt, Py_ssize_t count,
                  int optional)
{
    PyObject *value = PyErr_Occurred() ? NULL : PyObject_GetAttrString(obj, name);
    if (value == NULL) {
        return NULL;
    }
    void *buf = NULL;
    if (value == Py_None && !optional) {
        PyErr_Format(PyExc_ValueError, "%s: an array is needed", name);
    }
    else if (value != Py_None && P->nheld >= HELD) {
        PyErr_SetString(PyExc_RuntimeError, "Population: too many arrays");
    }
    else if (value != Py_None && get(value, &P->held[P->nheld], writable, fmt, count, name) == 0) {
        buf = P->held[P->nheld++].buf;
    }
    Py_DECREF(value);
    return buf;
}

/* obj.name as a Py_ssize_t; -1 with an error set if it is not an integer (or an error was set). */
static Py_ssize_t size_of(PyObject *obj, const char *name)
{
    PyObject *value = PyErr_Occurred() ? NULL : PyObject_GetAttrString(obj, name);
    Py_ssize_t v = value == NULL ? -1 : PyNumber_AsSsize_t(value, PyExc_OverflowError);
    Py_XDECREF(value);
    return v;
}

/* The tree's structure and the n rows' weights from `tree` (a compiled.BatchedTree); -1 (error
 * set) if they are not what is expected. */
static int hold_tree(Population *P, PyObject *tree)
{
    const Py_ssize_t n = P->n, d = P->d;
    P->a = size_of(tree, "n_outputs");
    P->S = size_of(tree, "n_splits");
    P->L = size_of(tree, "n_leaves");
    P->linear = (int)size_of(tree, "linear");
    if (PyErr_Occurred() || P->a < 1 || P->S < 0 || P->L < 1 || P->linear < 0) {
        return PyErr_Occurred() ? -1 : (PyErr_SetString(PyExc_ValueError, "Population: bad tree sizes"), -1);
    }
    const Py_ssize_t a = P->a, S = P->S, L = P->L, nodes = P->nodes = S + L;
    P->left = hold(P, tree, "left", 0, "q", nodes, 0);
    P->right = hold(P, tree, "right", 0, "q", nodes, 0);
    P->pos = hold(P, tree, "pos", 0, "q", nodes, 0);
    P->sw = hold(P, tree, "split_w", 1, "d", n * S * d, 0);
    P->sb = hold(P, tree, "split_b", 1, "d", n * S, 0);
    P->lw = hold(P, tree, "leaf_w", 1, "d", n * L * a * (P->linear ? d : 1), 0);
    P->lb = hold(P, tree, "leaf_b", 1, "d", P->linear ? n * L * a : 0, 0);
    if (PyErr_Occurred()) {
        return -1;
    }
    for (Py_ssize_t i = 0; i < nodes; i++) { /* pre-order: a walk from the root only goes down, so it ends */
        int64_t l = P->left[i], r = P->right[i], p = P->pos[i];
        if ((l >= 0) != (r >= 0) || (l >= 0 && (l <= i || r <= i || l >= nodes || r >= nodes)) || p < 0 ||
            p >= (l >= 0 ? S : L)) {
            PyErr_SetString(PyExc_ValueError, "Population: malformed tree structure");
            return -1;
        }
    }
    return 0;
}

/* Population(loop): the arrays of `loop` (a runners.lockstep.Lockstep with its `policy` built
 * and at least one live row) by their names. */
static int population_init(Population *P, PyObject *args, PyObject *kw)
{
    PyObject *loop, *tree = NULL, *results = NULL, *returns = NULL;
    if (P->nheld || !PyArg_ParseTuple(args, "O", &loop)) {
        return P->nheld ? (PyErr_SetString(PyExc_TypeError, "Population: made once"), -1) : -1;
    }
    const Py_ssize_t n = P->n = size_of(loop, "n_live"), d = P->d = size_of(loop, "n_inputs");
    P->limit = size_of(loop, "limit");
    if (!PyErr_Occurred() && (n < 1 || d < 1 || P->limit < 0)) {
        PyErr_SetString(PyExc_ValueError, "Population: needs live rows, inputs and a limit >= 0");
    }
    if (!PyErr_Occurred() && (tree = PyObject_GetAttrString(loop, "policy")) != NULL &&
        (results = PyObject_GetAttrString(loop, "results")) != NULL &&
        (returns = PyObject_GetAttrString(results, "returns")) != NULL) {
        hold_tree(P, tree);
    }
    const Py_ssize_t K = P->K = PyErr_Occurred() ? 0 : PyObject_Length(returns), nodes = P->nodes;
    P->rows = hold(P, loop, "live", 1, "q", n, 0);
    P->ret = hold(P, loop, "ret", 1, "d", n, 0);
    P->start = hold(P, loop, "start", 1, "q", n, 0);
    P->counts = hold(P, loop, "live_counts", 1, "q", n * nodes, 1);
    P->sum = hold(P, loop, "live_sum", 1, "d", n * d, 1);
    P->sq = hold(P, loop, "live_sq", 1, "d", n * d, 1);
    P->low = hold(P, loop, "low", 0, "d", P->a, 1);
    P->high = hold(P, loop, "high", 0, "d", P->a, 1);
    P->returns = hold(P, results, "returns", 1, "d", K, 0);
    P->lengths = hold(P, results, "lengths", 1, "q", K, 0);
    P->bad = hold(P, results, "nonfinite", 1, "?", K, 0);
    P->res_counts = hold(P, results, "counts", 1, "q", K * nodes, 1);
    P->res_sum = hold(P, results, "obs_sum", 1, "d", K * d, 1);
    P->res_sq = hold(P, results, "obs_sq", 1, "d", K * d, 1);
    if (!PyErr_Occurred() && (!P->counts != !P->res_counts || !P->sum != !P->res_sum || !P->sum != !P->sq ||
                              !P->sq != !P->res_sq || !P->low != !P->high)) {
        PyErr_SetString(PyExc_ValueError, "Population: visits and sums are kept live and in the results, or neither");
    }
    for (Py_ssize_t k = 0; !PyErr_Occurred() && k < n; k++) {
        if (P->rows[k] < 0 || P->rows[k] >= K) {
            PyErr_SetString(PyExc_ValueError, "Population: a live row outside the results");
        }
    }
    Py_XDECREF(tree);
    Py_XDECREF(results);
    Py_XDECREF(returns);
    return PyErr_Occurred() ? -1 : 0;
}

static void population_dealloc(Population *P)
{
    for (int i = 0; i < P->nheld; i++) {
        PyBuffer_Release(&P->held[i]);
    }
    Py_TYPE(P)->tp_free((PyObject *)P);
}

/* The leaf live row r reaches from inputs x (Algorithm 2: from the root, at a split go left if
 * its output is > 0, else right; NaN > 0 is false: right, as Tree.leaf_for), visits counted. */
static int64_t leaf_of(const Population *P, Py_ssize_t r, const double *x)
{
    const Py_ssize_t d = P->d, S = P->S;
    for (int64_t node = 0;;) {
        if (P->counts) {
            P->counts[r * P->nodes + node] += 1;
        }
        const int64_t p = P->pos[node];
        if (P->left[node] < 0) {
            return p;
        }
        double s = dot(P->sw + (r * S + p) * d, x, d) + P->sb[r * S + p];
        node = s > 0.0 ? P->left[node] : P->right[node];
    }
}

/* Row r's action from its leaf outputs o: mode 'd' the outputs, 'i' np.argmax (the first
 * maximum; a NaN counts as the maximum) as int32, 'f' np.minimum(np.maximum(o, low), high)
 * (NaN kept) as float32. */
static void map_action(const Population *P, char mode, const double *o, void *acts, Py_ssize_t r)
{
    const Py_ssize_t a = P->a;
    if (mode == 'd') {
        memcpy((double *)acts + r * a, o, sizeof(double) * (size_t)a);
    }
    else if (mode == 'i') {
        int32_t best = 0;
        double m = o[0];
        for (Py_ssize_t j = 1; j < a && !isnan(m); j++) {
            if (!(o[j] <= m)) {
                m = o[j];
                best = (int32_t)j;
            }
        }
        ((int32_t *)acts)[r] = best;
    }
    else {
        for (Py_ssize_t j = 0; j < a; j++) {
            double y = (o[j] >= P->low[j] || isnan(o[j])) ? o[j] : P->low[j];
            y = (y <= P->high[j] || isnan(y)) ? y : P->high[j];
            ((float *)acts)[r * a + j] = (float)y;
        }
    }
}

/* The map acts asks for by its format (see `map_action`), its buffer in va; 0 (error set) if none. */
static char acts_mode(const Population *P, PyObject *acts, Py_buffer *va)
{
    const char modes[3] = {'i', 'f', 'd'};
    const Py_ssize_t counts[3] = {P->n, P->low ? P->n * P->a : -1, P->n * P->a};
    for (int i = 0; i < 3; i++) {
        if (get(acts, va, 1, (char[]){modes[i], 0}, counts[i], "acts") == 0) {
            return modes[i];
        }
        PyErr_Clear();
    }
    PyErr_SetString(PyExc_ValueError, "act: acts must be (n,) int32, (n, a) float32 (with bounds) or (n, a) float64");
    return 0;
}

/* Step one of act: for every live row its observation added to the sums (if kept), then
 * Algorithm 2 on its inputs X with the node visits, and its action into acts by `mode`; -1 if
 * out of memory (error set). */
static int act_rows(Population *P, const double *obs, const double *X, char mode, void *acts)
{
    const Py_ssize_t n = P->n, d = P->d, a = P->a;
    double out[64], *o = a <= 64 ? out : PyMem_Malloc(sizeof(double) * (size_t)a);
    if (o == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t i = 0; P->sum && i < n * d; i++) {
        double v = obs[i], v2 = v * v;
        P->sum[i] += v;
        P->sq[i] += v2;
    }
    for (Py_ssize_t r = 0; r < n; r++) {
        const double *x = X + r * d;
        const Py_ssize_t at = (r * P->L + leaf_of(P, r, x)) * a;
        for (Py_ssize_t j = 0; j < a; j++) {
            o[j] = P->linear ? dot(P->lw + (at + j) * d, x, d) + P->lb[at + j] : P->lw[at + j];
        }
        map_action(P, mode, o, acts, r);
    }
    if (o != out) {
        PyMem_Free(o);
    }
    return 0;
}

/* act(obs, inputs, acts): `act_rows`, with acts' format picking the map (`map_action`): (n,)
 * int32, (n, a) float32 (needs bounds) or (n, a) float64. obs and inputs are (n, d) float64
 * (often the same array). */
static PyObject *population_act(Population *P, PyObject *args)
{
    PyObject *oobs, *oin, *oacts;
    if (!PyArg_ParseTuple(args, "OOO", &oobs, &oin, &oacts)) {
        return NULL;
    }
    const Py_ssize_t n = P->n, d = P->d;
    Py_buffer vo, vi, va;
    int got = get(oobs, &vo, 0, "d", n * d, "obs") == 0;
    got += got && get(oin, &vi, 0, "d", n * d, "inputs") == 0;
    char mode = got == 2 ? acts_mode(P, oacts, &va) : 0;
    int ok = mode && act_rows(P, vo.buf, vi.buf, mode, va.buf) == 0;
    if (got > 0) {
        PyBuffer_Release(&vo);
    }
    if (got > 1) {
        PyBuffer_Release(&vi);
    }
    if (mode) {
        PyBuffer_Release(&va);
    }
    return ok ? Py_NewRef(Py_None) : NULL;
}

/* Move the rows where keep is true of an array of n rows, `row` bytes each, to its front. */
static void compact(void *buf, Py_ssize_t row, Py_ssize_t n, const char *keep)
{
    for (Py_ssize_t i = 0, j = 0; buf != NULL && row > 0 && i < n; i++) {
        if (keep[i]) {
            if (i != j) {
                memmove((char *)buf + j * row, (char *)buf + i * row, (size_t)row);
            }
            j++;
        }
    }
}

/* Row k's results into row live[k] of the results: return, length, visits, sums. */
static void book_result(Population *P, Py_ssize_t k, Py_ssize_t t)
{
    const Py_ssize_t d = P->d, nodes = P->nodes;
    const int64_t row = P->rows[k];
    P->returns[row] = P->ret[k];
    P->lengths[row] = t - P->start[k];
    if (P->counts) {
        memcpy(P->res_counts + row * nodes, P->counts + k * nodes, sizeof(int64_t) * (size_t)nodes);
    }
    if (P->sum) {
        memcpy(P->res_sum + row * d, P->sum + k * d, sizeof(double) * (size_t)d);
        memcpy(P->res_sq + row * d, P->sq + k * d, sizeof(double) * (size_t)d);
    }
}

/* Step t of the live rows (see `book`); the number kept. */
static Py_ssize_t book_rows(Population *P, Py_ssize_t t, const double *obs, const void *rew, int single,
                            const char *ended, char *keep)
{
    const Py_ssize_t n = P->n, d = P->d;
    Py_ssize_t m = 0;
    for (Py_ssize_t k = 0; k < n; k++) {
        P->ret[k] += single ? (double)((const float *)rew)[k] : ((const double *)rew)[k];
        int finite = isfinite(P->ret[k]) != 0;
        for (Py_ssize_t i = 0; i < d; i++) {
            finite &= isfinite(obs[k * d + i]) != 0;
        }
        P->bad[P->rows[k]] |= !finite;
        keep[k] = !ended[k] && finite && !(P->limit && t - P->start[k] >= P->limit);
        if (!keep[k]) {
            book_result(P, k, t);
        }
        m += keep[k];
    }
    if (m < n) { /* every live array keeps its rows that go on, in order, at its front */
        void *live[] = {P->rows, P->ret, P->start, P->counts, P->sum, P->sq, P->sw, P->sb, P->lw, P->lb};
        const Py_ssize_t bytes[] = {8, 8, 8, P->nodes * 8, d * 8, d * 8, P->S * d * 8, P->S * 8,
                                    P->L * P->a * (P->linear ? d : 1) * 8, P->linear ? P->L * P->a * 8 : 0};
        for (int i = 0; i < 10; i++) {
            compact(live[i], bytes[i], n, keep);
        }
        P->n = m;
    }
    return m;
}

/* book(t, obs, rewards, ended, keep) -> m: step t's rewards (n float32 or float64) added to the
 * returns; a row ends if `ended` (n bools) says so, if its return or an observation ((n, d)
 * float64) is not finite (then marked non-finite) or if it has taken the step limit's steps;
 * ended rows get their results; keep (n bools) says which rows go on, and every live array
 * (rows, returns, starts, visits, sums, the tree's weights) holds them in its first m rows. */
static PyObject *population_book(Population *P, PyObject *args)
{
    Py_ssize_t t, m = -1;
    PyObject *oobs, *orew, *oended, *okeep;
    if (!PyArg_ParseTuple(args, "nOOOO", &t, &oobs, &orew, &oended, &okeep)) {
        return NULL;
    }
    const Py_ssize_t n = P->n;
    Py_buffer v[4];
    int got = get(oobs, &v[0], 0, "d", n * P->d, "obs") == 0;
    got += got == 1 && get(oended, &v[1], 0, "?", n, "ended") == 0;
    got += got == 2 && get(okeep, &v[2], 1, "?", n, "keep") == 0;
    const int single = got == 3 && get(orew, &v[3], 0, "f", n, "rewards") == 0; /* envpool's are float32 */
    if (got == 3 && !single) {
        PyErr_Clear();
    }
    got += single || (got == 3 && get(orew, &v[3], 0, "d", n, "rewards") == 0);
    if (got == 4) {
        m = book_rows(P, t, v[0].buf, v[3].buf, single, v[1].buf, v[2].buf);
    }
    for (int i = 0; i < got; i++) {
        PyBuffer_Release(&v[i]);
    }
    return m < 0 ? NULL : PyLong_FromSsize_t(m);
}

/* One envpool group of rows in `run`: its population and lane, its pool's calls, its rows'
 * pool ids and float64 observations (buffers held for the call), and where it stands. */
typedef struct {
    Population *P;
    PyObject *lane, *loop, *recv, *send, *inputs, *tick, *ids, *obs, *acts; /* new references */
    Py_buffer vids, vobs;
    int held;
    char *ended, *keep;
    Py_ssize_t t;
    int pending;
} Group;

static PyTypeObject PopulationType;

/* Group g from lane (see `run`); -1 (error set) if it is not what `run` steps. */
static int group_of(Group *g, PyObject *lane)
{
    g->lane = Py_NewRef(lane);
    g->loop = PyObject_GetAttrString(lane, "loop");
    PyObject *pop = g->loop ? PyObject_GetAttrString(g->loop, "population") : NULL;
    PyObject *control = pop ? PyObject_GetAttrString(g->loop, "control") : NULL;
    if (control == NULL) {
        Py_XDECREF(pop);
        return -1;
    }
    if (!PyObject_TypeCheck(pop, &PopulationType)) {
        PyErr_SetString(PyExc_ValueError, "run: a lane without a compiled population");
    }
    g->P = (Population *)pop;
    g->tick = control == Py_None || PyErr_Occurred() ? NULL : PyObject_GetAttrString(control, "tick");
    Py_DECREF(control);
    const char *names[] = {"pool_recv", "pool_send", "ids", "obs", "acts"};
    PyObject **slots[] = {&g->recv, &g->send, &g->ids, &g->obs, &g->acts};
    for (int i = 0; i < 5 && !PyErr_Occurred(); i++) {
        *slots[i] = PyObject_GetAttrString(lane, names[i]);
    }
    g->inputs = PyErr_Occurred() ? NULL : PyObject_GetAttrString(g->loop, "inputs");
    g->t = size_of(g->loop, "t");
    if (PyErr_Occurred()) {
        return -1;
    }
    const Py_ssize_t n = g->P->n;
    if (get(g->ids, &g->vids, 1, "i", n, "ids") < 0) {
        return -1;
    }
    if (get(g->obs, &g->vobs, 1, "d", n * g->P->d, "obs") < 0) {
        PyBuffer_Release(&g->vids);
        return -1;
    }
    g->held = 1;
    g->pending = 1;
    g->ended = PyMem_Malloc((size_t)(2 * n + 1));
    g->keep = g->ended ? g->ended + n : NULL;
    return g->ended ? 0 : (PyErr_NoMemory(), -1);
}

static void group_clear(Group *g)
{
    if (g->held) {
        PyBuffer_Release(&g->vids);
        PyBuffer_Release(&g->vobs);
    }
    PyMem_Free(g->ended);
    PyObject *refs[] = {(PyObject *)g->P, g->lane, g->loop, g->recv, g->send,
                        g->inputs, g->tick, g->ids, g->obs, g->acts};
    for (int i = 0; i < 10; i++) {
        Py_XDECREF(refs[i]);
    }
}

/* A pool's answer to g's step, as `run` books it: buffers of its ids (int32, equal to the
 * rows' ids, in order), observations (float32 or float64), rewards (float32 or float64), done
 * and truncated (bools); 0 with nothing held if it is anything else (a step for Python). */
static int answer_of(const Group *g, PyObject *ans, Py_buffer v[5], int *obs32, int *rew32)
{
    const Py_ssize_t n = g->P->n, counts[5] = {n, n * g->P->d, n, n, n};
    const char *formats[5][2] = {{"i", "i"}, {"f", "d"}, {"f", "d"}, {"?", "?"}, {"?", "?"}};
    int got = 0, which[5] = {0};
    for (; PyTuple_Check(ans) && PyTuple_GET_SIZE(ans) == 5 && got < 5; got++) {
        PyObject *item = PyTuple_GET_ITEM(ans, got);
        which[got] = get(item, &v[got], 0, formats[got][0], counts[got], "answer") == 0 ? 0 : 1;
        if (which[got]) {
            PyErr_Clear();
            if (get(item, &v[got], 0, formats[got][1], counts[got], "answer") < 0) {
                PyErr_Clear();
                break;
            }
        }
    }
    if (got == 5 && memcmp(v[0].buf, g->vids.buf, sizeof(int32_t) * (size_t)n) == 0) {
        *obs32 = !which[1];
        *rew32 = !which[2];
        return 1;
    }
    for (int i = 0; i < got; i++) {
        PyBuffer_Release(&v[i]);
    }
    return 0;
}

/* g's step t as `Lockstep.end_step` books it, from an answer held in v: the observations cast
 * to float64 into the lane's, the rows that end and the others moved to the front of every
 * live array, the lane's pool ids and observations included. */
static void book_answer(Group *g, Py_buffer v[5], int obs32, int rew32)
{
    Population *P = g->P;
    const Py_ssize_t n = P->n, d = P->d;
    double *obs = g->vobs.buf;
    for (Py_ssize_t i = 0; i < n * d; i++) {
        obs[i] = obs32 ? (double)((const float *)v[1].buf)[i] : ((const double *)v[1].buf)[i];
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        g->ended[k] = ((const char *)v[3].buf)[k] || ((const char *)v[4].buf)[k];
    }
    Py_ssize_t m = book_rows(P, g->t, obs, v[2].buf, rew32, g->ended, g->keep);
    if (m < n) {
        compact(g->vids.buf, sizeof(int32_t), n, g->keep);
        compact(obs, d * (Py_ssize_t)sizeof(double), n, g->keep);
    }
}

/* The next step of g's P->n live rows, as `_Lane.send` does: their inputs (`loop.inputs` of
 * the observations), Algorithm 2 into the lane's `acts`, and the pool's `send(ids, acts)`. */
static int send_step(Group *g)
{
    Population *P = g->P;
    const Py_ssize_t m = P->n;
    PyObject *obs = PySequence_GetSlice(g->obs, 0, m);
    PyObject *acts = obs ? PySequence_GetSlice(g->acts, 0, m) : NULL;
    PyObject *ids = acts ? PySequence_GetSlice(g->ids, 0, m) : NULL;
    PyObject *X = ids ? PyObject_CallOneArg(g->inputs, obs) : NULL, *r = NULL;
    Py_buffer vx, va;
    if (X != NULL && get(X, &vx, 0, "d", m * P->d, "inputs") == 0) {
        char mode = acts_mode(P, acts, &va);
        int ok = mode && act_rows(P, g->vobs.buf, vx.buf, mode, va.buf) == 0;
        if (mode) {
            PyBuffer_Release(&va);
        }
        PyBuffer_Release(&vx);
        r = ok ? PyObject_CallFunctionObjArgs(g->send, ids, acts, NULL) : NULL;
    }
    g->pending = r != NULL;
    PyObject *refs[] = {obs, acts, ids, X, r};
    for (int i = 0; i < 5; i++) {
        Py_XDECREF(refs[i]);
    }
    return g->pending ? 0 : -1;
}

/* g's step: receive, count (`control.tick`), book, act, send, as `_Lane.step` does. 1 if it
 * stepped; 0 if the answer is one for Python (in *ans: answered out of order, or of another
 * format); -1 on an error. */
static int group_step(Group *g, PyObject **ans)
{
    g->pending = 0;
    *ans = PyObject_CallNoArgs(g->recv);
    Py_buffer v[5];
    int obs32 = 0, rew32 = 0;
    if (*ans == NULL || !answer_of(g, *ans, v, &obs32, &rew32)) {
        return *ans == NULL ? -1 : 0;
    }
    g->t += 1;
    PyObject *r = g->tick ? PyObject_CallFunction(g->tick, "n", g->P->n) : Py_NewRef(Py_None);
    if (r != NULL) {
        book_answer(g, v, obs32, rew32);
    }
    for (int i = 0; i < 5; i++) {
        PyBuffer_Release(&v[i]);
    }
    Py_CLEAR(*ans);
    if (r == NULL) {
        return -1;
    }
    Py_DECREF(r);
    return g->P->n == 0 || send_step(g) == 0 ? 1 : -1;
}

/* The error set, as an exception object with its traceback (a new reference). */
static PyObject *caught(void)
{
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    if (tb != NULL) {
        PyException_SetTraceback(value, tb);
    }
    Py_XDECREF(type);
    Py_XDECREF(tb);
    return value;
}

/* Population.run(lanes) -> (states, at, answer, error): the envpool runner's loop over its
 * groups of rows (runners.envpool._Lane, each with its step in flight and its lockstep's
 * compiled population), stepped in turn until every row has ended; each step receives,
 * counts, books, acts and sends, as `_Lane.step`, the reference, does. A lane is read by
 * name: `loop` (its `population`, `t`, `control`, `inputs`), `pool_recv`, `pool_send`, `ids`
 * and `obs` (its live rows' pool ids and observations, compacted here in place) and `acts`
 * (where actions are written, held while sent). It stops early at an answer for Python (`at`,
 * that lane's index, and the `answer`) or an error (the exception, not raised); `states` is
 * (live rows, steps, a step in flight) per lane, where the loop left it. */
static PyObject *population_run(PyObject *unused, PyObject *lanes)
{
    PyObject *seq = PySequence_Fast(lanes, "run: a sequence of lanes"), *ans = NULL, *error = NULL;
    const Py_ssize_t L = seq ? PySequence_Fast_GET_SIZE(seq) : 0;
    Group *G = seq ? PyMem_Calloc((size_t)(L ? L : 1), sizeof(Group)) : NULL;
    int ok = G != NULL || (seq && PyErr_NoMemory());
    for (Py_ssize_t i = 0; ok && i < L; i++) {
        ok = group_of(&G[i], PySequence_Fast_GET_ITEM(seq, i)) == 0;
    }
    Py_ssize_t at = -1;
    for (int live = ok; live && error == NULL && at < 0;) {
        live = 0;
        for (Py_ssize_t i = 0; i < L && error == NULL && at < 0; i++) {
            int s = G[i].pending ? group_step(&G[i], &ans) : 1;
            error = s < 0 ? caught() : NULL;
            at = s == 0 ? i : -1;
            live |= G[i].pending;
        }
    }
    PyObject *states = ok ? PyList_New(L) : NULL;
    for (Py_ssize_t i = 0; states && i < L; i++) {
        PyList_SET_ITEM(states, i, Py_BuildValue("(nnO)", G[i].P->n, G[i].t, G[i].pending ? Py_True : Py_False));
    }
    PyObject *out = states ? Py_BuildValue("(NnOO)", states, at, ans ? ans : Py_None, error ? error : Py_None) : NULL;
    for (Py_ssize_t i = 0; G != NULL && i < L; i++) {
        group_clear(&G[i]);
    }
    PyMem_Free(G);
    Py_XDECREF(seq);
    Py_XDECREF(ans);
    Py_XDECREF(error);
    return out;
}

static PyMethodDef population_methods[] = {
    {"act", (PyCFunction)population_act, METH_VARARGS, "Algorithm 2 for every live row: visits, sums, actions."},
    {"book", (PyCFunction)population_book, METH_VARARGS, "Book a step: returns, ended rows, the others kept."},
    {"run", (PyCFunction)population_run, METH_O | METH_STATIC, "Step envpool lanes until their rows end."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject PopulationType = {
    .ob_base = PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "tree_es._step.Population",
    .tp_doc = "A lockstep population's arrays (its tree, live rows and results), held for its steps.",
    .tp_basicsize = sizeof(Population),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)population_init,
    .tp_dealloc = (destructor)population_dealloc,
    .tp_methods = population_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_step", "tree-es's compiled lockstep step.", -1, NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__step(void)
{
    if (PyType_Ready(&PopulationType) < 0) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddObjectRef(m, "Population", (PyObject *)&PopulationType) < 0) {
        Py_CLEAR(m);
    }
    return m;
}
