kessel_test_module(lpn DEPS kessel_lpn kessel_io OpenMP::OpenMP_CXX)
