#include "ff/io/json.h"

#include <cmath>
#include <sstream>

#include "ff/io/atomic_file.h"

namespace ff {

using nlohmann::json;

json ReadJsonFile(const std::string& path) {
  const std::string text = ReadTextFile(path);
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    // e.what() reads "[json.exception.parse_error.101] parse error at line 3, column 5: ...".
    std::string what = e.what();
    const std::size_t pos = what.find("] ");
    if (pos != std::string::npos) what = what.substr(pos + 2);
    Fail(path, ": malformed JSON: ", what);
  }
}

void WriteJsonFile(const std::string& path, const json& j) {
  WriteTextFileAtomic(path, j.dump(2) + "\n");
}

namespace detail {

namespace {

const char* Describe(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::object: return "an object";
    case json::value_t::array: return "an array";
    case json::value_t::string: return "a string";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "an integer";
    case json::value_t::number_float: return "a number";
    default: return "an unsupported value";
  }
}

void CheckValue(const json& v, const json& ref, const std::string& context, const std::string& key) {
  auto mismatch = [&](const char* expected) {
    Fail(context, ": key '", key, "': expected ", expected, ", got ", Describe(v), " (", v.dump(), ")");
  };
  switch (ref.type()) {
    case json::value_t::null: return;  // optional field: anything goes to from_json
    case json::value_t::boolean:
      if (!v.is_boolean()) mismatch("true or false");
      return;
    case json::value_t::string:
      if (!v.is_string()) mismatch("a string");
      return;
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
      if (v.is_number_integer()) {
        if (ref.is_number_unsigned() && v.get<long long>() < 0 && !v.is_number_unsigned())
          mismatch("a non-negative integer");
        return;
      }
      if (v.is_number_float() && std::isfinite(v.get<double>()) &&
          v.get<double>() == std::floor(v.get<double>()))
        return;
      mismatch("an integer");
      return;
    case json::value_t::number_float:
      if (!v.is_number()) mismatch("a number");
      return;
    case json::value_t::object:
      if (!v.is_object()) mismatch("an object");
      if (!ref.empty()) CheckJsonAgainstReference(v, ref, context, key + ".");
      return;
    case json::value_t::array:
      if (!v.is_array()) mismatch("an array");
      if (!ref.empty())
        for (std::size_t i = 0; i < v.size(); ++i)
          CheckValue(v[i], ref[0], context, key + "[" + std::to_string(i) + "]");
      return;
    default: return;
  }
}

}  // namespace

void CheckJsonAgainstReference(const json& j, const json& reference, const std::string& context,
                               const std::string& prefix) {
  if (!j.is_object()) {
    Fail(context, ": ", prefix.empty() ? std::string("expected a JSON object")
                                       : "key '" + prefix.substr(0, prefix.size() - 1) + "': expected an object",
         ", got ", Describe(j));
  }
  for (auto it = j.begin(); it != j.end(); ++it) {
    const auto ref = reference.find(it.key());
    if (ref == reference.end()) {
      std::ostringstream known;
      bool first = true;
      for (auto k = reference.begin(); k != reference.end(); ++k) {
        known << (first ? "" : ", ") << k.key();
        first = false;
      }
      Fail(context, ": unknown key '", prefix, it.key(), "' (known keys: ", known.str(), ")");
    }
    CheckValue(it.value(), *ref, context, prefix + it.key());
  }
}

}  // namespace detail

}  // namespace ff
