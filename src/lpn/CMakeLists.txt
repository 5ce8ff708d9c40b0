kessel_module(lpn DEPS Eigen3::Eigen KLU::KLU)
