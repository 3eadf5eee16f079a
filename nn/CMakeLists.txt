pm_add_layer(nn DEPS pm_tensor hdf5::hdf5 nlohmann_json::nlohmann_json ICU::uc ICU::i18n)
