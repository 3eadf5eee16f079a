pm_add_layer(infer DEPS pm_nn pm_data)
