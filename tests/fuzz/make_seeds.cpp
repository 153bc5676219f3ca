// dplan_fuzz_seeds OUT [SCENE.json ...]: writes seed inputs for the fuzz targets that no text
// file can seed (SQLite stores, payloads, .npz / .npy, the nuPlan fixture) under OUT/<target>/.
// Scenarios for the store and codec seeds come from the nuPlan fixture and from the given WOMD
// scene files (tests/fuzz/make_corpus.sh passes shrunk copies of the shared data).
#include <cstdint>
#include <exception>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/scenario/codec.hpp"
#include "dplan/scenario/store.hpp"
#include "support/nuplan_fixture.hpp"

namespace fs = std::filesystem;
using namespace dplan;

namespace {

void write_bytes(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

io::NpzArchive sample_arrays() {
  io::NpzArchive a;
  a.emplace("f32", io::NpyArray::from_float32({2, 3}, {0.f, 1.f, -2.5f, 3.f, 1e-3f, 7.f}));
  a.emplace("f64", io::NpyArray::from_float64({3}, {1.0, -1.0, 0.5}));
  a.emplace("i64", io::NpyArray::from_int64({2, 2}, {1, -2, 3, 1 << 20}));
  a.emplace("b", io::NpyArray::from_bool({4}, {true, false, true, true}));
  a.emplace("token", io::NpyArray::from_string("us-ma-boston"));
  a.emplace("scalar", io::NpyArray::from_float32({}, {4.f}));
  a.emplace("empty", io::NpyArray::from_float32({0, 5}, {}));
  return a;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: dplan_fuzz_seeds OUT [SCENE.json ...]\n";
    return 2;
  }
  const fs::path out = argv[1];
  try {
    const fs::path work = out / "_work";
    const auto fx = test::write_nuplan_fixture(work / "nuplan", test::NuplanFixtureOptions{});
    fs::create_directories(out / "nuplan_db");
    fs::create_directories(out / "nuplan_map");
    fs::copy_file(fx.db_path, out / "nuplan_db" / "fixture.db", fs::copy_options::overwrite_existing);
    fs::copy_file(fx.gpkg_path, out / "nuplan_map" / "fixture.gpkg",
                  fs::copy_options::overwrite_existing);

    const auto arrays = sample_arrays();
    fs::create_directories(out / "npz");
    io::write_npz(arrays, out / "npz" / "stored.npz", false);
    io::write_npz(arrays, out / "npz" / "deflated.npz", true);
    for (const auto& [name, array] : arrays) {
      const auto bytes = io::serialize_npy(array);
      write_bytes(out / "npy" / (name + ".npy"), std::string(bytes.begin(), bytes.end()));
    }

    std::vector<scenario::Scenario> scenes;
    io::ImportReport report;
    io::ImportOptions options;
    options.nuplan_map = fx.gpkg_path;
    for (auto& sc : io::make_importer("nuplan", options)->import_file(fx.db_path, report)) {
      scenes.push_back(std::move(sc));
      if (scenes.size() == 2) break;
    }
    for (int i = 2; i < argc; ++i) {
      try {
        for (auto& sc : io::make_importer("womd", {})->import_file(argv[i], report))
          scenes.push_back(std::move(sc));
      } catch (const Error& e) {
        std::cerr << "dplan_fuzz_seeds: skipping " << argv[i] << ": " << e.what() << '\n';
      }
    }

    const scenario::Codec codecs[] = {scenario::Codec::kProtobuf, scenario::Codec::kProtobufZlib,
                                      scenario::Codec::kProtobufZstd};
    for (std::size_t i = 0; i < scenes.size(); ++i) {
      for (std::uint8_t c = 0; c < 3; ++c) {
        write_bytes(out / "codec" / (std::to_string(i) + "_" + scenario::to_string(codecs[c])),
                    std::string(1, static_cast<char>(c)) + encode_scenario(scenes[i], codecs[c]));
      }
    }
    fs::create_directories(out / "store");
    for (std::uint8_t c = 0; c < 3; ++c) {
      const fs::path p = out / "store" / (std::string(scenario::to_string(codecs[c])) + ".db");
      fs::remove(p);
      auto st = scenario::ScenarioStore::open(p, scenario::ScenarioStore::Mode::kReadWrite);
      st.set_codec(codecs[c]);
      auto tx = st.begin();
      // The smallest scene keeps the seed small: mutations of a big file are slow.
      std::size_t smallest = 0;
      for (std::size_t i = 0; i < scenes.size(); ++i)
        if (encode_scenario(scenes[i], codecs[0]).size() <
            encode_scenario(scenes[smallest], codecs[0]).size())
          smallest = i;
      if (!scenes.empty()) tx.put(scenes[smallest]);
      tx.log("dplan_fuzz_seeds", "seed store");
      tx.commit();
    }
    fs::remove_all(work);
  } catch (const std::exception& e) {
    std::cerr << "dplan_fuzz_seeds: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
