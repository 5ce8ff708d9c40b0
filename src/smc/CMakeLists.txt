kessel_module(smc DEPS Eigen3::Eigen Boost::headers OpenMP::OpenMP_CXX Threads::Threads)
