/* Farthest point sampling and ball query of the PointNet++ encoder, one fused loop each.
 *
 * Why C: in torch each FPS step is ~10 tensor ops over all objects' points and each ball query a
 * matmul plus mask passes, so a 35-object serving shard spends most of its time moving tensors
 * between ops (bench/bench_sampling.py). Here one object's points stay in L1 for all its steps.
 *
 * Exactness: the results equal the torch formulation they replace, bit for bit, because the
 * arithmetic is the same IEEE operations in the same order. torch's addcmul and bmm kernels on
 * x86-64 use fused multiply-adds, so this file does too, written out as fmaf and built with
 * -ffp-contract=off so the compiler adds no other fusion:
 *   FPS distance      d = fma(dz, dz, fma(dy, dy, dx * dx))
 *   ball membership   fma(cz, pz, fma(cy, py, cx * px)) + pw >= thresh
 * where pw = -|p|^2 / 2 and thresh = (|c|^2 - r^2) / 2 come from the caller (torch), as before.
 * tests/model/test_sampling_kernel.py checks both against the torch formulation on real clouds.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HAVE_AVX2_PATH 1
#endif

/* One object's FPS: planes x, y, z [n]; nearest [n] scratch; start index; out [m]. */
static void fps_scalar(const float *x, const float *y, const float *z, float *nearest, int64_t n,
                       int64_t m, int64_t far, int64_t *out) {
    for (int64_t i = 0; i < n; i++) nearest[i] = INFINITY;
    for (int64_t k = 0; k < m; k++) {
        out[k] = far;
        const float px = x[far], py = y[far], pz = z[far];
        float best = -INFINITY;
        int64_t best_i = 0;
        for (int64_t i = 0; i < n; i++) {
            const float dx = x[i] - px, dy = y[i] - py, dz = z[i] - pz;
            const float d = fmaf(dz, dz, fmaf(dy, dy, dx * dx));
            const float near = d < nearest[i] ? d : nearest[i];
            nearest[i] = near;
            if (near > best) { /* strict: the first maximum, as torch.max */
                best = near;
                best_i = i;
            }
        }
        far = best_i;
    }
}

#ifdef HAVE_AVX2_PATH
/* The same loop, 8 points per instruction. Each lane keeps its first maximum; the lanes are then
 * merged by value, ties to the lowest index, which is the first maximum overall. n % 8 == 0. */
__attribute__((target("avx2,fma"))) static void fps_avx2(const float *x, const float *y, const float *z,
                                                        float *nearest, int64_t n, int64_t m, int64_t far,
                                                        int64_t *out) {
    for (int64_t i = 0; i < n; i++) nearest[i] = INFINITY;
    const __m256i step = _mm256_set1_epi32(8);
    for (int64_t k = 0; k < m; k++) {
        out[k] = far;
        const __m256 px = _mm256_set1_ps(x[far]), py = _mm256_set1_ps(y[far]), pz = _mm256_set1_ps(z[far]);
        __m256 best = _mm256_set1_ps(-INFINITY);
        __m256i best_i = _mm256_setzero_si256();
        __m256i idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        for (int64_t i = 0; i < n; i += 8) {
            const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(x + i), px);
            const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(y + i), py);
            const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(z + i), pz);
            const __m256 d = _mm256_fmadd_ps(dz, dz, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx)));
            const __m256 near = _mm256_min_ps(d, _mm256_loadu_ps(nearest + i));
            _mm256_storeu_ps(nearest + i, near);
            const __m256 gt = _mm256_cmp_ps(near, best, _CMP_GT_OQ);
            best = _mm256_blendv_ps(best, near, gt);
            best_i = _mm256_blendv_epi8(best_i, idx, _mm256_castps_si256(gt));
            idx = _mm256_add_epi32(idx, step);
        }
        float values[8];
        int32_t index[8];
        _mm256_storeu_ps(values, best);
        _mm256_storeu_si256((__m256i *)index, best_i);
        float top = values[0];
        int32_t top_i = index[0];
        for (int lane = 1; lane < 8; lane++) {
            if (values[lane] > top || (values[lane] == top && index[lane] < top_i)) {
                top = values[lane];
                top_i = index[lane];
            }
        }
        far = top_i;
    }
}

static int cpu_has_avx2_fma(void) {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#endif

/* One object's balls: scan its points in priority order until k members are found (an average
 * ball of the `cpu` preset's first level holds a fifth of the cloud, so ~80 points are read, not n).
 * planes [4][n]: x, y, z, -|p|^2/2 in priority order; out [s][k] positions in that order. Without
 * FMA hardware fmaf is a libm call: same result. */
static void balls_scalar(const float *planes, int64_t n, const float *centres, const float *thresh, int64_t s,
                         int64_t k, int64_t *out) {
    const float *px = planes, *py = px + n, *pz = py + n, *pw = pz + n;
    for (int64_t c = 0; c < s; c++) {
        const float cx = centres[3 * c], cy = centres[3 * c + 1], cz = centres[3 * c + 2], t = thresh[c];
        int64_t *dst = out + c * k;
        int64_t got = 0;
        for (int64_t i = 0; i < n && got < k; i++) {
            if (fmaf(cz, pz[i], fmaf(cy, py[i], cx * px[i])) + pw[i] >= t) dst[got++] = i;
        }
        const int64_t pad = got ? dst[0] : 0;
        for (int64_t j = got; j < k; j++) dst[j] = pad;
    }
}

#ifdef HAVE_AVX2_PATH
/* The same scan, 8 points per compare; the members of a block are taken in order off its mask. */
__attribute__((target("avx2,fma"))) static void balls_avx2(const float *planes, int64_t n, const float *centres,
                                                          const float *thresh, int64_t s, int64_t k, int64_t *out) {
    const float *px = planes, *py = px + n, *pz = py + n, *pw = pz + n;
    for (int64_t c = 0; c < s; c++) {
        const float cx = centres[3 * c], cy = centres[3 * c + 1], cz = centres[3 * c + 2], t = thresh[c];
        const __m256 vx = _mm256_set1_ps(cx), vy = _mm256_set1_ps(cy), vz = _mm256_set1_ps(cz);
        const __m256 vt = _mm256_set1_ps(t);
        int64_t *dst = out + c * k;
        int64_t got = 0, i = 0;
        for (; i + 8 <= n && got < k; i += 8) {
            const __m256 xy = _mm256_fmadd_ps(vy, _mm256_loadu_ps(py + i), _mm256_mul_ps(vx, _mm256_loadu_ps(px + i)));
            const __m256 dot = _mm256_add_ps(_mm256_fmadd_ps(vz, _mm256_loadu_ps(pz + i), xy), _mm256_loadu_ps(pw + i));
            unsigned mask = (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(dot, vt, _CMP_GE_OQ));
            while (mask && got < k) {
                dst[got++] = i + __builtin_ctz(mask);
                mask &= mask - 1;
            }
        }
        for (; i < n && got < k; i++) {
            if (fmaf(cz, pz[i], fmaf(cy, py[i], cx * px[i])) + pw[i] >= t) dst[got++] = i;
        }
        const int64_t pad = got ? dst[0] : 0;
        for (int64_t j = got; j < k; j++) dst[j] = pad;
    }
}
#endif

static int check_buffer(Py_buffer *view, Py_ssize_t items, Py_ssize_t itemsize, const char *name) {
    if (view->len != items * itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd bytes, got %zd", name, items * itemsize, view->len);
        return -1;
    }
    return 0;
}

/* fps(xyz, start, out, b, n, m, simd=1): xyz float32 [b, n, 3], start int64 [b], out int64 [b, m].
 * simd=0 forces the portable loop (what a CPU without AVX2 and FMA runs), for the tests. */
static PyObject *py_fps(PyObject *self, PyObject *args) {
    Py_buffer xyz, start, out;
    Py_ssize_t b, n, m;
    int simd = 1;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*y*w*nnn|p", &xyz, &start, &out, &b, &n, &m, &simd)) return NULL;
    PyObject *result = NULL;
    float *planes = NULL;
    if (b < 0 || n < 1 || m < 0 || m > n) {
        PyErr_SetString(PyExc_ValueError, "fps: need b >= 0, n >= 1 and 0 <= m <= n");
        goto done;
    }
    if (check_buffer(&xyz, b * n * 3, 4, "xyz") || check_buffer(&start, b, 8, "start") ||
        check_buffer(&out, b * m, 8, "out"))
        goto done;
    const float *src = xyz.buf;
    const int64_t *first = start.buf;
    for (Py_ssize_t i = 0; i < b; i++) {
        if (first[i] < 0 || first[i] >= n) {
            PyErr_SetString(PyExc_ValueError, "fps: a start index is out of range");
            goto done;
        }
    }
    planes = malloc(sizeof(float) * 4 * (size_t)n);
    if (planes == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS;
#ifdef HAVE_AVX2_PATH
    const int wide = simd && n % 8 == 0 && cpu_has_avx2_fma();
#else
    (void)simd;
#endif
    for (Py_ssize_t obj = 0; obj < b; obj++) {
        const float *p = src + obj * n * 3;
        float *x = planes, *y = planes + n, *z = planes + 2 * n, *nearest = planes + 3 * n;
        for (Py_ssize_t i = 0; i < n; i++) {
            x[i] = p[3 * i];
            y[i] = p[3 * i + 1];
            z[i] = p[3 * i + 2];
        }
        int64_t *dst = (int64_t *)out.buf + obj * m;
#ifdef HAVE_AVX2_PATH
        if (wide) {
            fps_avx2(x, y, z, nearest, n, m, first[obj], dst);
            continue;
        }
#endif
        fps_scalar(x, y, z, nearest, n, m, first[obj], dst);
    }
    Py_END_ALLOW_THREADS;
    result = Py_None;
    Py_INCREF(result);
done:
    free(planes);
    PyBuffer_Release(&xyz);
    PyBuffer_Release(&start);
    PyBuffer_Release(&out);
    return result;
}

/* ball_query(xyz, order, pw, centres, thresh, out, b, n, s, k, simd=1): xyz float32 [b, n, 3];
 * order int64 [b, n], the priority order (a permutation of each object's points); pw float32 [b, n],
 * -|p|^2/2 of each point; centres float32 [b, s, 3]; thresh float32 [b, s]; out int64 [b, s, k],
 * indices into n: each ball's first k members in priority order, later slots repeating its first
 * member; an empty ball gets the top-priority point. simd=0 as in fps. */
static PyObject *py_ball_query(PyObject *self, PyObject *args) {
    Py_buffer xyz, order, pw, centres, thresh, out;
    Py_ssize_t b, n, s, k;
    int simd = 1, bad_order = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*w*nnnn|p", &xyz, &order, &pw, &centres, &thresh, &out, &b, &n, &s, &k,
                          &simd))
        return NULL;
    PyObject *result = NULL;
    float *planes = NULL;
    if (b < 0 || n < 1 || s < 0 || k < 1) {
        PyErr_SetString(PyExc_ValueError, "ball_query: need b >= 0, n >= 1, s >= 0 and k >= 1");
        goto done;
    }
    if (check_buffer(&xyz, b * n * 3, 4, "xyz") || check_buffer(&order, b * n, 8, "order") ||
        check_buffer(&pw, b * n, 4, "pw") || check_buffer(&centres, b * s * 3, 4, "centres") ||
        check_buffer(&thresh, b * s, 4, "thresh") || check_buffer(&out, b * s * k, 8, "out"))
        goto done;
    planes = malloc(sizeof(float) * 4 * (size_t)n);
    if (planes == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS;
#ifdef HAVE_AVX2_PATH
    const int wide = simd && cpu_has_avx2_fma();
#else
    (void)simd;
#endif
    for (Py_ssize_t obj = 0; obj < b && !bad_order; obj++) {
        const float *p = (const float *)xyz.buf + obj * n * 3, *w = (const float *)pw.buf + obj * n;
        const int64_t *rank = (const int64_t *)order.buf + obj * n;
        for (Py_ssize_t i = 0; i < n; i++) {
            const int64_t at = rank[i];
            if (at < 0 || at >= n) {
                bad_order = 1;
                break;
            }
            planes[i] = p[3 * at];
            planes[n + i] = p[3 * at + 1];
            planes[2 * n + i] = p[3 * at + 2];
            planes[3 * n + i] = w[at];
        }
        if (bad_order) break;
        const float *c = (const float *)centres.buf + obj * s * 3, *t = (const float *)thresh.buf + obj * s;
        int64_t *dst = (int64_t *)out.buf + obj * s * k;
#ifdef HAVE_AVX2_PATH
        if (wide)
            balls_avx2(planes, n, c, t, s, k, dst);
        else
#endif
            balls_scalar(planes, n, c, t, s, k, dst);
        for (Py_ssize_t j = 0; j < s * k; j++) dst[j] = rank[dst[j]]; /* positions -> point indices */
    }
    Py_END_ALLOW_THREADS;
    if (bad_order) {
        PyErr_SetString(PyExc_ValueError, "ball_query: order holds an index out of range");
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    free(planes);
    PyBuffer_Release(&xyz);
    PyBuffer_Release(&order);
    PyBuffer_Release(&pw);
    PyBuffer_Release(&centres);
    PyBuffer_Release(&thresh);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"fps", py_fps, METH_VARARGS, "fps(xyz, start, out, b, n, m, simd=1): farthest point sampling into out."},
    {"ball_query", py_ball_query, METH_VARARGS,
     "ball_query(xyz, order, pw, centres, thresh, out, b, n, s, k, simd=1): first k members of each ball."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sampling", "Fused FPS and ball query.", -1, methods};

PyMODINIT_FUNC PyInit__sampling(void) { return PyModule_Create(&module); }
