kessel_module(io DEPS kessel_lpn nlohmann_json::nlohmann_json hdf5::hdf5 hdf5::hdf5_hl)
