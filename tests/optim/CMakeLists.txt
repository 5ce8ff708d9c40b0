kessel_test_module(optim DEPS kessel_optim kessel_io kessel_lpn kessel_app)
