kessel_module(optim DEPS Eigen3::Eigen)
