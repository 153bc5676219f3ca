// Binary encoding of a Scenario (protobuf message dplan.store.v1.Scenario, optionally
// zlib- or zstd-compressed). Used by the scenario store; usable on its own for caching.
//
//   std::string bytes = encode_scenario(sc, Codec::kProtobufZlib);
//   Scenario back = decode_scenario(bytes, Codec::kProtobufZlib, "cache/x.bin");
#pragma once

#include <string>
#include <string_view>

#include "dplan/scenario/scenario.hpp"

namespace dplan::scenario {

enum class Codec { kProtobuf, kProtobufZlib, kProtobufZstd };

/// Name as stored in the store's `codec` column: "protobuf", "protobuf+zlib", "protobuf+zstd".
const char* to_string(Codec c);
/// Throws dplan::DataError naming `origin` for an unknown name.
Codec parse_codec(const std::string& name, const std::string& origin);

std::string encode_scenario(const Scenario& scenario, Codec codec);
/// Compresses an already serialised payload (encode_scenario(sc, Codec::kProtobuf)) as `codec`.
std::string compress_payload(std::string protobuf_bytes, Codec codec);

/// Decodes and validates. Throws dplan::DataError (naming `origin` and the field) on corrupt,
/// truncated or inconsistent input; never crashes on arbitrary bytes.
Scenario decode_scenario(std::string_view bytes, Codec codec, const std::string& origin);

/// Hex SHA-256 of a byte string (content hashes in the store).
std::string sha256_hex(std::string_view bytes);

}  // namespace dplan::scenario
