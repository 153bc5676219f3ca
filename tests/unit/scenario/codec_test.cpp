#include "dplan/scenario/codec.hpp"

#include <gtest/gtest.h>

#include <random>

#include "dplan/core/error.hpp"
#include "dplan/scenario.pb.h"
#include "support/test_support.hpp"

namespace dplan::scenario {
namespace {

void expect_same(const Scenario& a, const Scenario& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.source, b.source);
  EXPECT_EQ(a.dataset, b.dataset);
  EXPECT_EQ(a.split, b.split);
  EXPECT_EQ(a.city, b.city);
  EXPECT_EQ(a.tags, b.tags);
  EXPECT_EQ(a.frame.crs, b.frame.crs);
  EXPECT_EQ(a.frame.origin_x, b.frame.origin_x);
  EXPECT_EQ(a.timestamps_us, b.timestamps_us);
  EXPECT_EQ(a.current_step, b.current_step);
  EXPECT_EQ(a.notes, b.notes);
  EXPECT_EQ(a.route.roadblock_ids, b.route.roadblock_ids);
  EXPECT_EQ(a.route.lane_ids, b.route.lane_ids);
  ASSERT_EQ(a.mission_goal.has_value(), b.mission_goal.has_value());
  ASSERT_EQ(a.tracks.size(), b.tracks.size());
  for (std::size_t i = 0; i < a.tracks.size(); ++i) {
    EXPECT_EQ(a.tracks[i].id, b.tracks[i].id);
    EXPECT_EQ(a.tracks[i].category, b.tracks[i].category);
    for (std::size_t t = 0; t < a.num_steps(); ++t) {
      EXPECT_EQ(a.tracks[i].states[t].x, b.tracks[i].states[t].x);
      EXPECT_EQ(a.tracks[i].states[t].valid, b.tracks[i].states[t].valid);
    }
  }
  for (std::size_t t = 0; t < a.num_steps(); ++t) {
    EXPECT_EQ(a.ego.states[t].x, b.ego.states[t].x);
    EXPECT_EQ(a.ego.states[t].v_lon, b.ego.states[t].v_lon);
  }
  const auto& ma = a.map.data();
  const auto& mb = b.map.data();
  ASSERT_EQ(ma.lanes.size(), mb.lanes.size());
  for (std::size_t i = 0; i < ma.lanes.size(); ++i) {
    EXPECT_EQ(ma.lanes[i].id, mb.lanes[i].id);
    EXPECT_EQ(ma.lanes[i].centerline.points(), mb.lanes[i].centerline.points());
    EXPECT_EQ(ma.lanes[i].polygon.outer, mb.lanes[i].polygon.outer);
    EXPECT_EQ(ma.lanes[i].speed_limit_mps, mb.lanes[i].speed_limit_mps);
    EXPECT_EQ(ma.lanes[i].outgoing, mb.lanes[i].outgoing);
  }
  EXPECT_EQ(ma.lane_connectors.size(), mb.lane_connectors.size());
  EXPECT_EQ(ma.lane_connectors[0].traffic_light_link, mb.lane_connectors[0].traffic_light_link);
  EXPECT_EQ(ma.roadblocks.size(), mb.roadblocks.size());
  EXPECT_EQ(ma.roadblock_connectors.size(), mb.roadblock_connectors.size());
  EXPECT_EQ(ma.crosswalks.size(), mb.crosswalks.size());
  EXPECT_EQ(ma.stop_lines.size(), mb.stop_lines.size());
  EXPECT_EQ(ma.intersections.size(), mb.intersections.size());
  EXPECT_EQ(ma.road_lines.size(), mb.road_lines.size());
  ASSERT_EQ(a.traffic_lights.size(), b.traffic_lights.size());
  EXPECT_EQ(a.traffic_lights[0].states, b.traffic_lights[0].states);
}

TEST(Codec, RoundTripBothCodecs) {
  const Scenario sc = test::make_test_scenario();
  for (Codec codec : {Codec::kProtobuf, Codec::kProtobufZlib, Codec::kProtobufZstd}) {
    const std::string bytes = encode_scenario(sc, codec);
    const Scenario back = decode_scenario(bytes, codec, "mem");
    expect_same(sc, back);
    // Encoding is deterministic: the same scenario gives the same bytes.
    EXPECT_EQ(encode_scenario(back, codec), bytes);
  }
}

TEST(Codec, CodecNames) {
  EXPECT_EQ(parse_codec("protobuf", "x"), Codec::kProtobuf);
  EXPECT_EQ(parse_codec("protobuf+zlib", "x"), Codec::kProtobufZlib);
  EXPECT_EQ(parse_codec("protobuf+zstd", "x"), Codec::kProtobufZstd);
  EXPECT_THROW(parse_codec("lz4", "x"), DataError);
}

TEST(Codec, TruncatedAndCorruptInputThrowDataError) {
  const Scenario sc = test::make_test_scenario();
  for (Codec codec : {Codec::kProtobuf, Codec::kProtobufZlib, Codec::kProtobufZstd}) {
    const std::string bytes = encode_scenario(sc, codec);
    for (std::size_t cut : {std::size_t{0}, std::size_t{3}, bytes.size() / 2, bytes.size() - 1}) {
      EXPECT_THROW(decode_scenario(bytes.substr(0, cut), codec, "mem"), DataError) << cut;
    }
  }
}

TEST(Codec, RandomBytesNeverCrash) {
  const std::string good = encode_scenario(test::make_test_scenario(), Codec::kProtobuf);
  std::mt19937 rng(1234);
  for (int i = 0; i < 300; ++i) {
    std::string bytes = good;
    // Flip a few bytes: decode either succeeds with a valid scenario or throws DataError.
    for (int k = 0; k < 4; ++k) bytes[rng() % bytes.size()] = static_cast<char>(rng());
    try {
      Scenario sc = decode_scenario(bytes, Codec::kProtobuf, "mem");
      sc.validate();
    } catch (const DataError&) {
    }
  }
}

TEST(Codec, WrongFormatVersionIsNamed) {
  dplan::store::v1::Scenario msg;
  msg.ParseFromString(encode_scenario(test::make_test_scenario(), Codec::kProtobuf));
  msg.set_format_version(99);
  try {
    decode_scenario(msg.SerializeAsString(), Codec::kProtobuf, "mem");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "format_version");
    EXPECT_NE(std::string(e.what()).find("99"), std::string::npos);
  }
}

TEST(Codec, ArrayLengthMismatchIsNamed) {
  dplan::store::v1::Scenario msg;
  msg.ParseFromString(encode_scenario(test::make_test_scenario(), Codec::kProtobuf));
  msg.mutable_tracks(1)->mutable_vx()->RemoveLast();
  try {
    decode_scenario(msg.SerializeAsString(), Codec::kProtobuf, "store.db:abc");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "tracks[1].vx");
    EXPECT_EQ(e.file(), "store.db:abc");
  }
}

TEST(Codec, BadEnumAndNonFiniteGeometry) {
  dplan::store::v1::Scenario msg;
  msg.ParseFromString(encode_scenario(test::make_test_scenario(), Codec::kProtobuf));
  auto bad_enum = msg;
  bad_enum.mutable_tracks(0)->set_category(42);
  EXPECT_THROW(decode_scenario(bad_enum.SerializeAsString(), Codec::kProtobuf, "m"), DataError);
  auto bad_point = msg;
  bad_point.mutable_map()->mutable_lanes(0)->mutable_centerline()->set_x(0, std::nan(""));
  EXPECT_THROW(decode_scenario(bad_point.SerializeAsString(), Codec::kProtobuf, "m"), DataError);
  auto dup = msg;
  *dup.mutable_map()->add_lanes() = msg.map().lanes(0);
  EXPECT_THROW(decode_scenario(dup.SerializeAsString(), Codec::kProtobuf, "m"), DataError);
}

TEST(Codec, Sha256) {
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

}  // namespace
}  // namespace dplan::scenario
