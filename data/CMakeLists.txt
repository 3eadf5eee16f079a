pm_add_layer(data DEPS pm_tensor hdf5::hdf5)
