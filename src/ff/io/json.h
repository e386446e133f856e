// JSON files and the JSON round trip of options structs (nlohmann-json).
//
// Every options struct declares its JSON form once, next to the struct, in the struct's
// namespace:
//
//   struct TumSequenceOptions { double depth_factor = 5000; ...; void Check() const; };
//   FF_JSON_OPTIONS(TumSequenceOptions, depth_factor, ...)
//
// Missing keys keep the in-class defaults. OptionsFromJson / LoadOptionsJson are strict: a key
// that the struct does not have ("FILE: unknown key 'x'") or a value of the wrong type
// ("FILE: key 'x': expected a number, got string") is an error, then T::Check() runs when T has
// one. Nested options structs are checked recursively (keys reported as 'outer.inner').
#pragma once

#include <string>
#include <type_traits>
#include <utility>

#include <nlohmann/json.hpp>

#include "ff/core/error.h"

/// Declares to_json/from_json for an options struct; missing keys keep their defaults.
#define FF_JSON_OPTIONS(Type, ...) NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Type, __VA_ARGS__)

namespace ff {

/// Parses a JSON file. Throws ff::Error naming the file when it is missing or malformed (with
/// the parser's byte position).
nlohmann::json ReadJsonFile(const std::string& path);

/// Writes pretty JSON (2-space indent, trailing newline). Atomic.
void WriteJsonFile(const std::string& path, const nlohmann::json& j);

namespace detail {

/// Throws ff::Error when `j` has keys `reference` lacks or values of another JSON type.
/// `context` prefixes messages (a file name), `prefix` is the key path so far.
void CheckJsonAgainstReference(const nlohmann::json& j, const nlohmann::json& reference,
                               const std::string& context, const std::string& prefix);

template <class T, class = void>
struct HasCheck : std::false_type {};
template <class T>
struct HasCheck<T, std::void_t<decltype(std::declval<const T&>().Check())>> : std::true_type {};

}  // namespace detail

/// Options from a JSON object: unknown keys and wrong types rejected, defaults for missing
/// keys, then T::Check(). Errors start with `context` (e.g. the file name).
template <class T>
T OptionsFromJson(const nlohmann::json& j, const std::string& context) {
  const nlohmann::json reference = T{};
  detail::CheckJsonAgainstReference(j, reference, context, "");
  T options{};
  try {
    options = j.get<T>();
  } catch (const nlohmann::json::exception& e) {
    Fail(context, ": ", e.what());
  }
  if constexpr (detail::HasCheck<T>::value) {
    try {
      options.Check();
    } catch (const Error& e) {
      Fail(context, ": ", e.what());
    }
  }
  return options;
}

/// OptionsFromJson(ReadJsonFile(path), path).
template <class T>
T LoadOptionsJson(const std::string& path) {
  return OptionsFromJson<T>(ReadJsonFile(path), path);
}

/// Writes every field of the options (defaults included) as pretty JSON. Atomic.
template <class T>
void SaveOptionsJson(const std::string& path, const T& options) {
  WriteJsonFile(path, nlohmann::json(options));
}

}  // namespace ff
