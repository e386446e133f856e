// JSON round trip of the fusion options (`freeform fuse --options FILE.json`).
//
// Keys are the field names of options.h, nested by step:
//   {"depth": {...}, "tracking": {...}, "volume": {...}, "integration": {...}, "raycast": {...}}
// Missing keys keep their defaults; unknown keys and wrong types are errors naming the key.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "ff/fusion/options.h"

namespace ff::fusion {

nlohmann::json ToJson(const FusionOptions& options);
/// Parses and checks options; `context` (a file name) prefixes error messages.
FusionOptions FusionOptionsFromJson(const nlohmann::json& j, const std::string& context);
/// Reads options from a JSON file (unknown keys rejected, then Check()).
FusionOptions LoadFusionOptions(const std::string& path);

}  // namespace ff::fusion
