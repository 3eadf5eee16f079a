pm_add_layer(train DEPS pm_infer pm_nn pm_data)
