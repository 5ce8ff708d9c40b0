kessel_test_module(smc DEPS kessel_smc)
