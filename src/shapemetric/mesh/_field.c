/* The distance field's three loops, compiled ahead of time (shapemetric.mesh._field, called by
 * shapemetric.mesh.distance_field).
 *
 * They are the numba kernels of shapemetric.mesh._field_numba, written once more in C so
 * that the quick-start commands neither import numba (about 0.5 s a process) nor compile it
 * on their first run after an installation (about 3 s). Arrays come in through the buffer
 * protocol, already C-contiguous and of the right type (the Python side checks); each
 * function releases the GIL, so that several threads can sample one field at once.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

/* no fused multiply-adds: the sums must round as numba's do, bit for bit */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

static int need(Py_buffer *view, Py_ssize_t bytes, const char *name)
{
    if (view->len != bytes) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, expected %zd", name, view->len, bytes);
        return 0;
    }
    return 1;
}

/* x clamped to [0, hi]; NaN goes to 0, so that no cast below sees it */
static double clamp(double x, double hi)
{
    return !(x > 0.0) ? 0.0 : (x < hi ? x : hi);
}

static int need_grid(Py_ssize_t nx, Py_ssize_t ny, Py_ssize_t nz)
{
    if (nx < 2 || ny < 2 || nz < 2) {
        PyErr_SetString(PyExc_ValueError, "the grid needs at least 2 voxels along each side");
        return 0;
    }
    return 1;
}

/* The sampling loop. On x86-64 with GCC it is compiled twice, for AVX2 and for any CPU, and the
 * loader picks one (target_clones); each sum is the same in both (no fused multiply-adds, no
 * reassociation), only more of them run at once. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
__attribute__((target_clones("avx2", "default")))
#endif
static void sample_rows(const float *v, Py_ssize_t nx, Py_ssize_t ny, Py_ssize_t nz,
                        const double *c, Py_ssize_t n, const double *o, Py_ssize_t m, float *w)
{
    const double hx = nx - 1.001, hy = ny - 1.001, hz = nz - 1.001;
    const Py_ssize_t sx = ny * nz, sy = nz;
    for (Py_ssize_t p = 0; p < n; p++) {
        const double cx = c[3 * p], cy = c[3 * p + 1], cz = c[3 * p + 2];
        for (Py_ssize_t q = 0; q < m; q++) {
            double x = clamp(cx + o[3 * q], hx);
            double y = clamp(cy + o[3 * q + 1], hy);
            double z = clamp(cz + o[3 * q + 2], hz);
            Py_ssize_t i = (Py_ssize_t)x, j = (Py_ssize_t)y, k = (Py_ssize_t)z;
            double fx = x - i, fy = y - j, fz = z - k;
            const float *a = v + i * sx + j * sy + k;
            double c00 = a[0] * (1 - fz) + a[1] * fz;
            double c01 = a[sy] * (1 - fz) + a[sy + 1] * fz;
            double c10 = a[sx] * (1 - fz) + a[sx + 1] * fz;
            double c11 = a[sx + sy] * (1 - fz) + a[sx + sy + 1] * fz;
            w[p * m + q] = (float)((c00 * (1 - fy) + c01 * fy) * (1 - fx) +
                                   (c10 * (1 - fy) + c11 * fy) * fx);
        }
    }
}

/* trilinear_around(values, nx, ny, nz, centres, n, offsets, m, out):
 * out[p, q] = field at centres[p] + offsets[q] (grid units), float32 (n, m). */
static PyObject *trilinear_around(PyObject *self, PyObject *args)
{
    Py_buffer values, centres, offsets, out;
    Py_ssize_t nx, ny, nz, n, m;
    if (!PyArg_ParseTuple(args, "y*nnny*ny*nw*", &values, &nx, &ny, &nz, &centres, &n,
                          &offsets, &m, &out))
        return NULL;
    PyObject *result = NULL;
    if (!need_grid(nx, ny, nz) || !need(&values, nx * ny * nz * 4, "values") ||
        !need(&centres, n * 24, "centres") ||
        !need(&offsets, m * 24, "offsets") || !need(&out, n * m * 4, "out"))
        goto done;
    Py_BEGIN_ALLOW_THREADS
    sample_rows(values.buf, nx, ny, nz, centres.buf, n, offsets.buf, m, out.buf);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&values);
    PyBuffer_Release(&centres);
    PyBuffer_Release(&offsets);
    PyBuffer_Release(&out);
    return result;
}

/* closest_point_per_voxel(points, p, origin, spacing, nx, ny, nz, best, who):
 * who[voxel] = 1 + the point inside the voxel nearest its centre (the first of equals), 0 where
 * none; best (float32) and who (int64) of nx * ny * nz entries come in as zeros (a fresh
 * zeroed allocation costs nothing until a page is written; best is read only where who is
 * set). */
static PyObject *closest_point_per_voxel(PyObject *self, PyObject *args)
{
    Py_buffer points, origin, best, who;
    Py_ssize_t count, nx, ny, nz;
    double spacing;
    if (!PyArg_ParseTuple(args, "y*ny*dnnnw*w*", &points, &count, &origin, &spacing, &nx, &ny,
                          &nz, &best, &who))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t voxels = nx * ny * nz;
    if (!need(&points, count * 24, "points") || !need(&origin, 24, "origin") ||
        !need(&best, voxels * 4, "best") || !need(&who, voxels * 8, "who"))
        goto done;
    const double *pt = points.buf, *o = origin.buf;
    float *b = best.buf;
    int64_t *h = who.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < count; p++) {
        double gx = (pt[3 * p] - o[0]) / spacing;
        double gy = (pt[3 * p + 1] - o[1]) / spacing;
        double gz = (pt[3 * p + 2] - o[2]) / spacing;
        /* each axis inside the grid, NaN not (the caller pads the grid: always inside) */
        if (!(gx > -0.5 && gx < nx - 0.5 && gy > -0.5 && gy < ny - 0.5 && gz > -0.5 &&
              gz < nz - 0.5))
            continue;
        Py_ssize_t i = (Py_ssize_t)floor(gx + 0.5), j = (Py_ssize_t)floor(gy + 0.5),
                   k = (Py_ssize_t)floor(gz + 0.5);
        double d2 = (gx - i) * (gx - i) + (gy - j) * (gy - j) + (gz - k) * (gz - k);
        Py_ssize_t lin = (i * ny + j) * nz + k;
        if (h[lin] == 0 || d2 < (double)b[lin]) {
            b[lin] = (float)d2;
            h[lin] = p + 1;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&points);
    PyBuffer_Release(&origin);
    PyBuffer_Release(&best);
    PyBuffer_Release(&who);
    return result;
}

/* splat_gaussian(seeds, normals, s, disc_radius, origin, spacing, nx, ny, nz, reach, width,
 * grid): the Gaussian of the distance from each voxel centre to the nearest surfel within
 * reach (grid: float32 nx * ny * nz, which comes in as reach^2). */
static PyObject *splat_gaussian(PyObject *self, PyObject *args)
{
    Py_buffer seeds, normals, origin, grid;
    Py_ssize_t s_count, nx, ny, nz;
    double disc_radius, spacing, reach, width;
    if (!PyArg_ParseTuple(args, "y*y*ndy*dnnnddw*", &seeds, &normals, &s_count, &disc_radius,
                          &origin, &spacing, &nx, &ny, &nz, &reach, &width, &grid))
        return NULL;
    PyObject *result = NULL;
    if (!need(&seeds, s_count * 24, "seeds") || !need(&normals, s_count * 24, "normals") ||
        !need(&origin, 24, "origin") || !need(&grid, nx * ny * nz * 4, "grid"))
        goto done;
    const double *sd = seeds.buf, *nm = normals.buf, *o = origin.buf;
    float *g = grid.buf;
    const double reach2 = reach * reach;
    const Py_ssize_t radius = (Py_ssize_t)ceil(reach) + 1;
    const double rho = disc_radius / spacing;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t s = 0; s < s_count; s++) {
        double gx = (sd[3 * s] - o[0]) / spacing;
        double gy = (sd[3 * s + 1] - o[1]) / spacing;
        double gz = (sd[3 * s + 2] - o[2]) / spacing;
        double mx = nm[3 * s], my = nm[3 * s + 1], mz = nm[3 * s + 2];
        if (!(fabs(gx) < 1e9 && fabs(gy) < 1e9 && fabs(gz) < 1e9))
            continue; /* NaN or absurd: no voxel is within reach of it */
        Py_ssize_t ci = (Py_ssize_t)floor(gx + 0.5), cj = (Py_ssize_t)floor(gy + 0.5);
        Py_ssize_t i0 = ci - radius > 0 ? ci - radius : 0;
        Py_ssize_t i1 = ci + radius + 1 < nx ? ci + radius + 1 : nx;
        Py_ssize_t j0 = cj - radius > 0 ? cj - radius : 0;
        Py_ssize_t j1 = cj + radius + 1 < ny ? cj + radius + 1 : ny;
        for (Py_ssize_t i = i0; i < i1; i++) {
            double rx = i - gx;
            if (rx * rx >= reach2)
                continue;
            for (Py_ssize_t j = j0; j < j1; j++) {
                double ry = j - gy;
                double rest = reach2 - rx * rx - ry * ry;
                if (rest <= 0.0)
                    continue;
                double half = sqrt(rest);
                Py_ssize_t k0 = (Py_ssize_t)ceil(gz - half);
                Py_ssize_t k1 = (Py_ssize_t)(gz + half) + 1;
                if (k0 < 0)
                    k0 = 0;
                if (k1 > nz)
                    k1 = nz;
                float *row = g + (i * ny + j) * nz;
                for (Py_ssize_t k = k0; k < k1; k++) {
                    double rz = k - gz;
                    double r2 = rx * rx + ry * ry + rz * rz;
                    double along = rx * mx + ry * my + rz * mz;
                    double off = r2 - along * along;
                    double across = sqrt(off > 0.0 ? off : 0.0) - rho;
                    double d2 = along * along + (across > 0.0 ? across * across : 0.0);
                    if (d2 < (double)row[k])
                        row[k] = (float)d2;
                }
            }
        }
    }
    const double scale = -0.5 * (spacing / width) * (spacing / width);
    const Py_ssize_t total = nx * ny * nz;
    for (Py_ssize_t v = 0; v < total; v++)
        g[v] = (double)g[v] < reach2 ? (float)exp(scale * g[v]) : 0.0f;
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&seeds);
    PyBuffer_Release(&normals);
    PyBuffer_Release(&origin);
    PyBuffer_Release(&grid);
    return result;
}

static PyMethodDef methods[] = {
    {"trilinear_around", trilinear_around, METH_VARARGS, "Trilinear samples around centres."},
    {"closest_point_per_voxel", closest_point_per_voxel, METH_VARARGS,
     "The point nearest each voxel centre."},
    {"splat_gaussian", splat_gaussian, METH_VARARGS, "Gaussian of the distance to surfels."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_field", NULL, -1, methods};

PyMODINIT_FUNC PyInit__field(void)
{
    return PyModule_Create(&module);
}
