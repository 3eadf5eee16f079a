pm_add_layer(tensor DEPS OpenMP::OpenMP_CXX pm_xsimd hdf5::hdf5)
