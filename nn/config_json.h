// Reading one optional key of a model config (args.json), with an error that names the key and
// the type found when the value has the wrong type.
#pragma once

#include <nlohmann/json.hpp>

#include <string>

#include "tensor/check.h"

namespace pm::nn {

// Leaves `out` unchanged when `key` is absent. `what` labels the error ("MDM config", ...).
template <class V>
void read_config_key(const nlohmann::json& j, const char* key, V& out, const char* what) {
  if (!j.contains(key)) return;
  try {
    out = j.at(key).get<V>();
  } catch (const nlohmann::json::exception&) {
    throw Error(std::string(what) + ": key '" + key + "' has the wrong type (" + j.at(key).type_name() + ")");
  }
}

}  // namespace pm::nn
