kessel_test_module(io DEPS kessel_io kessel_app)
