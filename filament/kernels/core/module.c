/* The Python module filament.kernels._core: it holds the compiled core and tells numba
 * where its functions are (filament/kernels/native.py binds them by these addresses). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

double filament_block_solve(double *blk, double *rhs, long n, long b, long ncol, long lower,
                            long upper, long alike);
int filament_sweep_from_tail(const double *blk, long n, long b);
double filament_step_solve(double *blk, double *rhs, long n, long d, long ncol,
                           const double *seg, const double *tang, const double *stiff,
                           const double *wstar, const double *sigma, const double *hist,
                           const double *u3, double c0, double q, double iso, double anis,
                           double h, double h_c, double h_t, double h_h, long swap);
void filament_bending_stencil_at(long i, long n, double *c4);
void filament_step_rows(double *blk, double *rhs, long n, long d, const double *seg,
                        const double *tang, const double *stiff, const double *wstar,
                        const double *sigma, const double *hist, const double *u3, double c0,
                        double q, double iso, double anis, double h, double h_c, double h_t,
                        double h_h, long swap);

static struct PyModuleDef core_module = {
    PyModuleDef_HEAD_INIT, "_core",
    "The compiled core of filament's step kernel: the interior rows and the block-banded solve.", -1, NULL,
};

PyMODINIT_FUNC PyInit__core(void)
{
    PyObject *m = PyModule_Create(&core_module);
    if (m == NULL)
        return NULL;
    PyObject *addresses = Py_BuildValue(
        "{s:K,s:K,s:K,s:K,s:K}",
        "filament_block_solve", (unsigned long long)(size_t)&filament_block_solve,
        "filament_sweep_from_tail", (unsigned long long)(size_t)&filament_sweep_from_tail,
        "filament_step_solve", (unsigned long long)(size_t)&filament_step_solve,
        "filament_bending_stencil_at", (unsigned long long)(size_t)&filament_bending_stencil_at,
        "filament_step_rows", (unsigned long long)(size_t)&filament_step_rows);
    if (addresses == NULL || PyModule_AddObject(m, "addresses", addresses) < 0) {
        Py_XDECREF(addresses);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
