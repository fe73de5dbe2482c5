#include "readers/megadepth.h"

#include "formats/colmap_model.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;
using testing::TestDir;

constexpr const char* kPython = "/usr/bin/python3";

bool PythonHas(const std::string& modules) {
  const std::string command =
      std::string(kPython) + " -c 'import " + modules + "' > /dev/null 2>&1";
  return std::system(command.c_str()) == 0;
}

// Accept every pair sharing a 3D point, no cap.
MegaDepthPairOptions AllPairs() {
  MegaDepthPairOptions options;
  options.min_overlap = 0.0;
  options.max_overlap = 1.0;
  options.max_pairs_per_image = 0;
  return options;
}

// Synth writes scene 0000 (binary model) and, with sequences = 2, 0001 (text
// model); `frames` usable views each plus one view with an ordinal depth file.
fs::path SynthRoot(int sequences = 2, int frames = 4) {
  const fs::path root = TestDir() / "megadepth";
  SynthOptions synth;
  synth.out = root;
  synth.seed = 11;
  synth.sequences = sequences;
  synth.frames = frames;
  MegaDepthReader().Synth(synth);
  return root;
}

// Opens with `pairs` as the declared options (--min-overlap etc.).
std::unique_ptr<SampleSource> Open(const fs::path& root,
                                   const MegaDepthPairOptions& pairs,
                                   uint64_t limit = 0) {
  ReaderOptions options;
  options.root = root;
  options.limit = limit;
  options.declared = {{"min_overlap", pairs.min_overlap},
                      {"max_overlap", pairs.max_overlap},
                      {"pairs_per_image", pairs.max_pairs_per_image}};
  return MegaDepthReader().Open(options);
}

// Independent decode of the stored depth: h5py in one subprocess writes the
// raw float32 values of every file.
std::map<std::string, cv::Mat> ReadDepthsWithH5py(
    const std::vector<fs::path>& files, const fs::path& scratch) {
  std::string command =
      std::string(kPython) +
      " -c \"import sys,h5py,numpy as np\n"
      "for i,f in enumerate(sys.argv[2:]):\n"
      "  d=np.asarray(h5py.File(f,'r')['depth'][()],'<f4')\n"
      "  open(sys.argv[1]+'/%d.raw'%i,'wb').write(d.tobytes())\n"
      "  open(sys.argv[1]+'/%d.shape'%i,'w').write('%d %d'%d.shape)\n\" '" +
      scratch.string() + "'";
  for (const fs::path& file : files) command += " '" + file.string() + "'";
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
  std::map<std::string, cv::Mat> depths;
  for (size_t i = 0; i < files.size(); ++i) {
    std::ifstream shape(scratch / (std::to_string(i) + ".shape"));
    int rows = 0, cols = 0;
    shape >> rows >> cols;
    cv::Mat depth(rows, cols, CV_32FC1);
    std::ifstream in(scratch / (std::to_string(i) + ".raw"), std::ios::binary);
    in.read(reinterpret_cast<char*>(depth.data),
            static_cast<std::streamsize>(depth.total() * 4));
    EXPECT_TRUE(in.good()) << files[i];
    depths[files[i].string()] = depth;
  }
  return depths;
}

// A camera of the model by hand: COLMAP PINHOLE (fx, fy, cx, cy) with the
// first pixel centre at (0.5, 0.5) -> ours at (0, 0); pose from the stored
// quaternion by Eigen directly.
RayCastCamera HandCamera(const ColmapCamera& camera, const ColmapImage& image) {
  PinholeCamera pinhole;
  pinhole.width = static_cast<int>(camera.width);
  pinhole.height = static_cast<int>(camera.height);
  pinhole.fx = camera.params.at(0);
  pinhole.fy = camera.params.at(1);
  pinhole.cx = camera.params.at(2) - 0.5;
  pinhole.cy = camera.params.at(3) - 0.5;
  const Eigen::Quaterniond q(image.qvec_wxyz[0],
                             image.qvec_wxyz[1],
                             image.qvec_wxyz[2],
                             image.qvec_wxyz[3]);
  Rigid3d pose;
  pose.rotation = q.normalized().toRotationMatrix();
  pose.translation = image.tvec;
  return RayCastCamera(pinhole, pose);
}

struct HandModel {
  std::map<std::string, ColmapImage> images;  // by name
  std::map<uint32_t, ColmapCamera> cameras;
  std::vector<ColmapPoint3D> points;
};

HandModel ReadModel(const fs::path& root, const std::string& scene) {
  const fs::path dir = root / "Undistorted_SfM" / scene;
  const bool binary = fs::exists(dir / "sparse" / "images.bin");
  const fs::path model = binary ? dir / "sparse" : dir / "sparse-txt";
  const std::string ext = binary ? ".bin" : ".txt";
  HandModel out;
  for (const ColmapCamera& c : ReadColmapCameras(model / ("cameras" + ext))) {
    out.cameras[c.camera_id] = c;
  }
  for (const ColmapImage& im : ReadColmapImages(model / ("images" + ext))) {
    out.images[im.name] = im;
  }
  out.points = ReadColmapPoints3D(model / ("points3D" + ext));
  return out;
}

std::string ImageNameOf(const std::string& source_path) {
  return fs::path(source_path).filename().string();
}

TEST(MegaDepth, SynthConvertsToTheStoredDepthAndTheExactGeometry) {
  if (!PythonHas("h5py, numpy")) GTEST_SKIP() << "no h5py/numpy in python3";
  // Scene 0000 (binary model) and 0001 (text model), 3 pairs each.
  const fs::path root = SynthRoot(2, 3);
  const fs::path scratch = root.parent_path() / "raw";
  fs::create_directories(scratch);
  const auto source = Open(root, AllPairs());
  ASSERT_GT(source->NumSamples(), 0u);
  const Scene scene = MakeSynthScene(11);
  std::map<std::string, HandModel> models;
  std::set<fs::path> depth_files;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    depth_files.insert(root / source->Describe(i).source_paths[2]);
  }
  const std::map<std::string, cv::Mat> depths = ReadDepthsWithH5py(
      std::vector<fs::path>(depth_files.begin(), depth_files.end()), scratch);
  auto depth_of = [&](const std::string& relative) {
    return depths.at((root / relative).string());
  };

  double max_stored_error = 0.0, max_exact_excess = 0.0, max_exact = 0.0;
  int64_t compared = 0, agree = 0, agree_strict = 0, judged = 0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    const std::string scene_name = sample.meta["scene"];
    if (!models.count(scene_name))
      models[scene_name] = ReadModel(root, scene_name);
    const HandModel& model = models[scene_name];
    const ColmapImage& im0 =
        model.images.at(ImageNameOf(planned.source_paths[0]));
    const ColmapImage& im1 =
        model.images.at(ImageNameOf(planned.source_paths[1]));
    const RayCastCamera cam0 = HandCamera(model.cameras.at(im0.camera_id), im0);
    const RayCastCamera cam1 = HandCamera(model.cameras.at(im1.camera_id), im1);
    const cv::Mat depth0 = depth_of(planned.source_paths[2]);
    const cv::Mat depth1 = depth_of(planned.source_paths[3]);

    // Metadata: K in the integer-centre convention, T_10 = T1 T0^-1.
    EXPECT_EQ(sample.meta["camera_model"], "pinhole");
    EXPECT_EQ(sample.meta["depth_unit"], "sfm");
    const PinholeCamera& pin0 = std::get<PinholeCamera>(cam0.camera());
    EXPECT_DOUBLE_EQ(sample.meta["K0"][0][2].get<double>(), pin0.cx);
    EXPECT_DOUBLE_EQ(sample.meta["K0"][1][2].get<double>(), pin0.cy);
    const Matrix4d t10 = (cam1.cam_from_world().ToMatrix() *
                          cam0.cam_from_world().ToMatrix().inverse());
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        EXPECT_NEAR(sample.meta["T_10"][r][c].get<double>(), t10(r, c), 1e-12);
      }
    }

    const DepthProjectionResult stored =
        ProjectDepthMap(cam0, depth0, DepthKind::kPlanarZ, cam1);
    const CorrespondenceResult exact = Correspondence(scene, cam0, cam1);
    const double epsilon = std::ldexp(1.0, -24);  // float32 relative step
    for (int y = 0; y < depth0.rows; ++y) {
      for (int x = 0; x < depth0.cols; ++x) {
        const bool ours = sample.flow.valid.at<uint8_t>(y, x) == 255;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const auto stored_status =
            static_cast<CorrespondenceStatus>(stored.status.at<uint8_t>(y, x));
        const float z = depth0.at<float>(y, x);
        if (ours) {
          // Ours adds only the occlusion test to the stored-depth route.
          ASSERT_EQ(stored_status, CorrespondenceStatus::kValid)
              << sample.key << " " << x << "," << y;
          const cv::Vec2d g = stored.flow.at<cv::Vec2d>(y, x);
          max_stored_error = std::max(
              {max_stored_error, std::abs(f[0] - g[0]), std::abs(f[1] - g[1])});
          ++compared;
        } else {
          EXPECT_EQ(f, cv::Vec2f(0, 0));
        }
        if (z <= 0.0f) {
          EXPECT_FALSE(ours);  // 0 = hole
          continue;
        }
        // Exact geometry: the bound propagated from float32 rounding of z,
        // |p1(z (1 + 2^-24)) - p1(z)| per pixel, doubled.
        const auto exact_status =
            static_cast<CorrespondenceStatus>(exact.status.at<uint8_t>(y, x));
        if (ours && exact_status == CorrespondenceStatus::kValid) {
          const double zd = z;
          const PointProjection lo = cam1.ProjectPoint(
              cam0.PointFromDepth(x, y, zd, DepthKind::kPlanarZ));
          const PointProjection hi = cam1.ProjectPoint(cam0.PointFromDepth(
              x, y, zd * (1.0 + epsilon), DepthKind::kPlanarZ));
          const double bound = 2.0 * (hi.pixel - lo.pixel).norm() + 1e-9;
          const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
          const double error = std::hypot(f[0] - e[0], f[1] - e[1]);
          max_exact = std::max(max_exact, error);
          // float32 flow storage adds its own rounding (|f| 2^-24).
          const double storage = std::hypot(f[0], f[1]) * epsilon * 2.0;
          max_exact_excess =
              std::max(max_exact_excess, error - bound - storage);
        }
        // Occlusion agreement with the ray caster's visibility. Truth: the
        // point is visible in img1 (Correspondence kValid) and img1 stores a
        // depth > 0 at one of the 4 pixels around the true p1 (the reader
        // cannot test visibility against a hole).
        if (exact_status == CorrespondenceStatus::kNoDepth ||
            exact_status == CorrespondenceStatus::kBehindTarget) {
          continue;
        }
        // Ray-cast visibility with the reader's tolerance: an occluded X
        // whose occluder, the first surface on the ray from camera 1's
        // centre toward X, lies within 5 % of X's depth in camera 1 counts
        // as visible (the depth test cannot and should not see it).
        bool visible = exact_status == CorrespondenceStatus::kValid;
        bool tolerated = visible;
        if (exact_status == CorrespondenceStatus::kOccluded) {
          const std::optional<RayHit> hit0 =
              CastRay(scene, cam0.centre(), cam0.Ray(x, y).world);
          const Vector3d centre1 = cam1.centre();
          const std::optional<RayHit> hit1 =
              hit0 ? CastRay(scene, centre1, hit0->point - centre1)
                   : std::nullopt;
          if (hit1) {
            const double z_x = cam1.ProjectPoint(hit0->point).z;
            const double z_h = cam1.ProjectPoint(hit1->point).z;
            tolerated = (z_x - z_h) / z_h <= kMegaDepthOcclusionThreshold;
          }
        }
        // ... and img1 must store a depth > 0 at one of the 4 pixels around
        // the true p1 (the reader cannot test visibility against a hole).
        bool target_depth = false;
        if (visible || tolerated) {
          const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
          const double px = x + e[0], py = y + e[1];
          const int x0 = static_cast<int>(std::floor(px));
          const int y0 = static_cast<int>(std::floor(py));
          for (int dy = 0; dy <= 1; ++dy) {
            for (int dx = 0; dx <= 1; ++dx) {
              const int xx = std::min(x0 + dx, depth1.cols - 1);
              const int yy = std::min(y0 + dy, depth1.rows - 1);
              target_depth = target_depth || depth1.at<float>(yy, xx) > 0.0f;
            }
          }
        }
        const bool truth = tolerated && target_depth;
        if ((visible && target_depth) == ours) ++agree_strict;
        ++judged;
        if (truth == ours) ++agree;
      }
    }
  }
  const double agreement = static_cast<double>(agree) / judged;
  const double strict = static_cast<double>(agree_strict) / judged;
  std::printf(
      "megadepth synth: %zu samples, %lld valid px, max |flow - stored-depth "
      "route| %.3g px, max |flow - exact| %.3g px (excess over bound %.3g), "
      "occlusion agreement %.4f over %lld px (%.4f with zero tolerance)\n",
      source->NumSamples(),
      static_cast<long long>(compared),
      max_stored_error,
      max_exact,
      max_exact_excess,
      agreement,
      static_cast<long long>(judged),
      strict);
  EXPECT_GT(compared, 10000);
  EXPECT_LE(max_stored_error, 1e-4);
  EXPECT_LE(max_exact_excess, 0.0);
  EXPECT_GE(agreement, 0.995);
  // Self-occlusion of the sphere's limb and the 1 px bands along occlusion
  // edges fall within the 5 % tolerance: a looser floor for the raw rule.
  EXPECT_GE(strict, 0.98);
}

TEST(MegaDepth, EnumeratesBothDirectionsAndSkipsOrdinalDepth) {
  const fs::path root = SynthRoot(2, 4);
  // Scene 0000 has a binary model only, 0001 a text model only.
  EXPECT_TRUE(fs::exists(root / "Undistorted_SfM/0000/sparse/images.bin"));
  EXPECT_FALSE(fs::exists(root / "Undistorted_SfM/0000/sparse-txt"));
  EXPECT_TRUE(fs::exists(root / "Undistorted_SfM/0001/sparse-txt/images.txt"));
  EXPECT_EQ(ListMegaDepthScenes(root),
            (std::vector<std::string>{"0000", "0001"}));
  for (const std::string scene_name : {"0000", "0001"}) {
    const MegaDepthScene scene = ReadMegaDepthScene(root, scene_name);
    EXPECT_EQ(scene.binary_model, scene_name == "0000");
    EXPECT_EQ(scene.images.size(), 4u);  // 5 views, 1 ordinal depth file
    EXPECT_EQ(scene.skipped_small_depth, 1);
    EXPECT_EQ(scene.skipped_no_depth, 0);
  }
  // The ordinal file is the last view of each scene: its name never appears.
  std::set<std::string> ordinal;
  for (const std::string scene_name : {"0000", "0001"}) {
    const HandModel model = ReadModel(root, scene_name);
    ASSERT_EQ(model.images.size(), 5u);
    for (const auto& [name, image] : model.images) {
      if (image.image_id == 5) ordinal.insert(fs::path(name).stem().string());
      const fs::path depth = root / "phoenix/S6/zl548/MegaDepth_v1" /
                             scene_name / "dense0/depths" /
                             fs::path(name).replace_extension(".h5");
      EXPECT_EQ(fs::file_size(depth) < kMegaDepthMinDepthFileBytes,
                image.image_id == 5)
          << depth;
    }
  }

  const auto source = Open(root, AllPairs());
  // Every pair of the 4 usable views shares SfM points: 2 x 6 x 2 scenes.
  ASSERT_EQ(source->NumSamples(), 24u);
  std::set<std::string> keys;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    keys.insert(source->Describe(i).key);
  }
  EXPECT_EQ(keys.size(), 24u);
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(planned.task, TaskKind::kPosed);
    EXPECT_EQ(planned.key.rfind("megadepth_000", 0), 0u) << planned.key;
    for (const std::string& stem : ordinal) {
      EXPECT_EQ(planned.key.find(stem), std::string::npos) << planned.key;
    }
    ASSERT_EQ(planned.source_paths.size(), 5u);
    EXPECT_NE(planned.source_paths[2].find("/dense0/depths/"),
              std::string::npos);
  }
  // reverse_key names the other direction, which is enumerated.
  const Sample first = source->Convert(0);
  const Sample second = source->Convert(1);
  EXPECT_EQ(first.meta["reverse_key"], second.key);
  // The JPEGs are kept as shipped.
  EXPECT_EQ(first.image0_ext, "jpg");
  EXPECT_EQ(first.image1_ext, "jpg");
  EXPECT_EQ(second.meta["reverse_key"], first.key);
  EXPECT_EQ(first.meta["overlap"]["overlap_01"],
            second.meta["overlap"]["overlap_10"]);

  // Deterministic; limit; default options; rejected choices.
  const auto again = Open(root, AllPairs());
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    EXPECT_EQ(again->Describe(i).key, source->Describe(i).key);
  }
  EXPECT_EQ(Open(root, AllPairs(), 3)->NumSamples(), 3u);
  ReaderOptions defaults;
  defaults.root = root;
  const auto by_default = MegaDepthReader().Open(defaults);
  // The defaults (LoFTR's 0.1..0.7) keep some pairs and reject the
  // nearest ones.
  EXPECT_GT(by_default->NumSamples(), 0u);
  EXPECT_LT(by_default->NumSamples(), source->NumSamples());
  ReaderOptions posed = defaults;
  posed.tasks = {TaskKind::kPosed};
  EXPECT_NO_THROW(MegaDepthReader().Open(posed));
  MegaDepthPairOptions inverted;
  inverted.min_overlap = 0.8;
  inverted.max_overlap = 0.2;
  EXPECT_THROW(Open(root, inverted), std::invalid_argument);
}

// A model with known overlaps. Points: A {1..10}, B {1..5, 11..15} (point 1
// observed twice), C {1..10, 16..25}, D {100}.
std::vector<ColmapImage> HandImages() {
  auto make = [](uint32_t id, const std::vector<uint64_t>& points) {
    ColmapImage image;
    image.image_id = id;
    image.name = std::string(1, static_cast<char>('A' + id - 1)) + ".jpg";
    for (uint64_t p : points) {
      image.points2D.push_back(Vector2d(1.5, 2.5));
      image.point3D_ids.push_back(p);
    }
    image.points2D.push_back(Vector2d(3.5, 3.5));
    image.point3D_ids.push_back(kColmapInvalidPoint3D);
    return image;
  };
  std::vector<uint64_t> a, b, c;
  for (uint64_t p = 1; p <= 10; ++p) a.push_back(p);
  for (uint64_t p = 1; p <= 5; ++p) b.push_back(p);
  b.push_back(1);
  for (uint64_t p = 11; p <= 15; ++p) b.push_back(p);
  c = a;
  for (uint64_t p = 16; p <= 25; ++p) c.push_back(p);
  return {make(1, a), make(2, b), make(3, c), make(4, {100})};
}

TEST(MegaDepth, OverlapScoreFollowsD2Net) {
  const std::vector<MegaDepthPair> scored = ScoreD2NetOverlap(HandImages());
  // D shares nothing: three pairs.
  ASSERT_EQ(scored.size(), 3u);
  EXPECT_EQ(scored[0].name0, "A.jpg");
  EXPECT_EQ(scored[0].name1, "B.jpg");
  EXPECT_EQ(scored[0].shared_points, 5);
  EXPECT_EQ(scored[0].points1, 10);  // duplicate observation counted once
  EXPECT_DOUBLE_EQ(scored[0].overlap_01, 0.5);
  EXPECT_DOUBLE_EQ(scored[0].overlap_10, 0.5);
  EXPECT_EQ(scored[1].name1, "C.jpg");  // A-C: 10 / 10 and 10 / 20
  EXPECT_DOUBLE_EQ(scored[1].overlap_01, 1.0);
  EXPECT_DOUBLE_EQ(scored[1].overlap_10, 0.5);
  EXPECT_DOUBLE_EQ(scored[1].score, 0.5);
  EXPECT_DOUBLE_EQ(scored[2].score, 0.25);  // B-C: 5 / 10 and 5 / 20

  MegaDepthPairOptions options;
  options.min_overlap = 0.3;
  options.max_overlap = 0.7;
  options.max_pairs_per_image = 0;
  std::vector<MegaDepthPair> picked = SelectPairsByOverlap(scored, options);
  ASSERT_EQ(picked.size(), 2u);  // A-B, A-C; B-C (0.25) rejected
  EXPECT_EQ(picked[0].name1, "B.jpg");
  EXPECT_EQ(picked[1].name1, "C.jpg");
  // Cap 1 pair per image: A-B and A-C tie at 0.5; the lower index wins.
  options.max_pairs_per_image = 1;
  picked = SelectPairsByOverlap(scored, options);
  ASSERT_EQ(picked.size(), 1u);
  EXPECT_EQ(picked[0].name1, "B.jpg");
  // With B-C in range the cap leaves A-B only (B and A are then full).
  options.min_overlap = 0.2;
  picked = SelectPairsByOverlap(scored, options);
  ASSERT_EQ(picked.size(), 1u);
  options.max_pairs_per_image = 2;
  picked = SelectPairsByOverlap(scored, options);
  EXPECT_EQ(picked.size(), 3u);
  // Scenes beyond 4096 images count pairs in a hash map instead of a dense
  // matrix: same result. A chain, image i observes points i and i + 1.
  for (const size_t count : {size_t{50}, size_t{4100}}) {
    std::vector<ColmapImage> chain(count);
    for (size_t i = 0; i < count; ++i) {
      chain[i].image_id = static_cast<uint32_t>(i + 1);
      chain[i].points2D = {Vector2d(1, 1), Vector2d(2, 2)};
      chain[i].point3D_ids = {i, i + 1};
    }
    const std::vector<MegaDepthPair> linked = ScoreD2NetOverlap(chain);
    ASSERT_EQ(linked.size(), count - 1);
    for (size_t i = 0; i + 1 < count; ++i) {
      EXPECT_EQ(linked[i].index0, i);
      EXPECT_EQ(linked[i].index1, i + 1);
      EXPECT_DOUBLE_EQ(linked[i].score, 0.5);
    }
  }
  // Upper bound: A-C's score is 0.5, so [0.6, 1] keeps nothing.
  options.min_overlap = 0.6;
  options.max_overlap = 1.0;
  EXPECT_TRUE(SelectPairsByOverlap(scored, options).empty());
}

TEST(MegaDepth, SelectionOnSynthMatchesTracksAndFallsWithAngle) {
  const fs::path root = SynthRoot(1, 6);
  const HandModel model = ReadModel(root, "0000");
  // Independent route: shared points from the points3D tracks.
  std::map<uint32_t, std::set<uint64_t>> seen;
  for (const ColmapPoint3D& p : model.points) {
    for (const ColmapTrackElement& e : p.track)
      seen[e.image_id].insert(p.point3D_id);
  }
  const MegaDepthScene scene = ReadMegaDepthScene(root, "0000");
  ASSERT_EQ(scene.images.size(), 6u);
  std::vector<ColmapImage> images;
  for (const MegaDepthImage& image : scene.images)
    images.push_back(image.image);
  const std::vector<MegaDepthPair> scored = ScoreD2NetOverlap(images);
  std::map<std::pair<size_t, size_t>, double> truth;
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t j = i + 1; j < images.size(); ++j) {
      const auto& a = seen[images[i].image_id];
      const auto& b = seen[images[j].image_id];
      int64_t shared = 0;
      for (uint64_t p : a) shared += b.count(p);
      truth[{i, j}] = std::min(static_cast<double>(shared) / a.size(),
                               static_cast<double>(shared) / b.size());
    }
  }
  ASSERT_EQ(scored.size(), truth.size());
  for (const MegaDepthPair& pair : scored) {
    EXPECT_NEAR(pair.score, truth.at({pair.index0, pair.index1}), 1e-12);
  }
  // Views orbit over 48 degrees and pan, and tracks thin out with the
  // angle: the overlap with view 0 falls with the distance to it.
  std::printf("megadepth synth overlap from view 0:");
  for (size_t j = 1; j < images.size(); ++j) {
    std::printf(" %.3f", truth.at({0, j}));
    if (j > 1) {
      EXPECT_LT(truth.at({0, j}), truth.at({0, j - 1}));
    }
  }
  std::printf("\n");
  // A range between the overlaps: exactly the pairs whose true score lies in
  // it are picked.
  MegaDepthPairOptions options;
  options.min_overlap = truth.at({0, 3});
  options.max_overlap = truth.at({0, 1});
  options.max_pairs_per_image = 0;
  std::set<std::pair<size_t, size_t>> expected;
  for (const auto& [pair, score] : truth) {
    if (score >= options.min_overlap && score <= options.max_overlap) {
      expected.insert(pair);
    }
  }
  std::set<std::pair<size_t, size_t>> picked;
  for (const MegaDepthPair& pair : SelectPairsByOverlap(scored, options)) {
    picked.insert({pair.index0, pair.index1});
  }
  EXPECT_EQ(picked, expected);
  EXPECT_LT(picked.size(), truth.size());
  EXPECT_FALSE(picked.empty());
  // MegaDepthPairs (the `pairs` command's list) agrees and names the scene.
  const std::vector<MegaDepthPair> listed = MegaDepthPairs(root, options);
  ASSERT_EQ(listed.size(), expected.size());
  EXPECT_EQ(listed[0].scene, "0000");
}

TEST(MegaDepth, DepthFileSizeRuleAtTheBoundary) {
  const fs::path root = SynthRoot(1, 3);
  const MegaDepthScene scene = ReadMegaDepthScene(root, "0000");
  ASSERT_EQ(scene.images.size(), 3u);
  // One byte below 100 KiB: skipped like an ordinal map; exactly 100 KiB:
  // kept, and its (now truncated) content is a FileError at conversion.
  const fs::path small = scene.images[0].depth_path;
  const fs::path edge = scene.images[1].depth_path;
  fs::resize_file(small, kMegaDepthMinDepthFileBytes - 1);
  fs::resize_file(edge, kMegaDepthMinDepthFileBytes);
  const MegaDepthScene after = ReadMegaDepthScene(root, "0000");
  EXPECT_EQ(after.skipped_small_depth, 2);  // + the synth ordinal view
  ASSERT_EQ(after.images.size(), 2u);
  EXPECT_EQ(after.images[0].depth_path, edge);
  // A missing depth file: skipped too.
  fs::remove(small);
  EXPECT_EQ(ReadMegaDepthScene(root, "0000").skipped_no_depth, 1);
  const auto source = Open(root, AllPairs());
  ASSERT_EQ(source->NumSamples(), 2u);
  ExpectFileError([&] { source->Convert(0); }, edge.filename().string(), "");
}

TEST(MegaDepth, BadInputIsAFileErrorNamingTheFile) {
  const fs::path empty = TestDir() / "empty";
  fs::create_directories(empty);
  ReaderOptions options;
  options.root = empty;
  ExpectFileError(
      [&] { MegaDepthReader().Open(options); }, "empty", "Undistorted_SfM");
  fs::create_directories(empty / "Undistorted_SfM" / "0000" / "images");
  ExpectFileError(
      [&] { MegaDepthReader().Open(options); }, "Undistorted_SfM", "no scene");

  const fs::path root = SynthRoot(2, 2);
  options.root = root;
  // Truncated binary model.
  const fs::path images_bin = root / "Undistorted_SfM/0000/sparse/images.bin";
  const uintmax_t size = fs::file_size(images_bin);
  fs::resize_file(images_bin, size / 2);
  testing::ExpectPlanningReject(
      [&] { return MegaDepthReader().Open(options); }, "images.bin", "");
  fs::remove_all(root / "Undistorted_SfM/0000");
  // A distorted camera in the text model.
  const fs::path cameras_txt =
      root / "Undistorted_SfM/0001/sparse-txt/cameras.txt";
  std::ifstream in(cameras_txt);
  std::stringstream text;
  text << in.rdbuf();
  in.close();
  std::string content = text.str();
  const size_t at = content.find("PINHOLE");
  ASSERT_NE(at, std::string::npos);
  content.replace(at, 7, "OPENCV");
  // OPENCV has 8 params: append four zeros to that line.
  const size_t eol = content.find('\n', at);
  content.insert(eol, " 0 0 0 0");
  std::ofstream(cameras_txt) << content;
  testing::ExpectPlanningReject([&] { return MegaDepthReader().Open(options); },
                                "cameras.txt",
                                "PINHOLE");
}

// The declared pairs_file (--pairs-file, a recipe's "pairs_file") converts
// exactly the listed pairs, both directions, and the plan records the file.
TEST(MegaDepth, PairsFileConvertsExactlyTheListedPairs) {
  const fs::path root = SynthRoot(2, 3);
  const std::vector<MegaDepthPair> selected = MegaDepthPairs(root, AllPairs());
  ASSERT_GE(selected.size(), 2u);
  const fs::path file = root.parent_path() / "pairs.jsonl";
  const MegaDepthPair& pair = selected.back();
  WriteFileBytes(file,
                 AsBytes(nlohmann::json{{"scene", pair.scene},
                                        {"image0", pair.name1},
                                        {"image1", pair.name0}}
                             .dump() +
                         "\n"));
  ReaderOptions options;
  options.root = root;
  options.declared = {{"pairs_file", file.string()}};
  const auto source = MegaDepthReader().Open(options);
  ASSERT_EQ(source->NumSamples(), 2u);
  EXPECT_EQ(source->Describe(0).key,
            MakeSampleKey("megadepth_" + pair.scene + "_" +
                          fs::path(pair.name0).stem().string() + "_" +
                          fs::path(pair.name1).stem().string()));
  const nlohmann::json recorded = source->ByteOptions()["pairs"];
  EXPECT_EQ(recorded["pairs_file"], "pairs.jsonl");
  EXPECT_EQ(recorded["listed_pairs"], 1);
  // A listed scene that is not under the root names the file and line.
  WriteFileBytes(file,
                 AsBytes("{\"scene\": \"9999\", \"image0\": \"a.jpg\", "
                         "\"image1\": \"b.jpg\"}\n"));
  ExpectFileError(
      [&] { MegaDepthReader().Open(options); }, "pairs.jsonl", "line 1");
}

// LoFTR's MegaDepth-1500 scene info for scene 0015 (pickled dict, P-M4):
// no images or depth, but poses (D2-Net w2c 4x4), intrinsics (COLMAP PINHOLE
// K) and per pair a "central match", one 2D-2D correspondence of a shared SfM
// point in COLMAP pixel coordinates. The epipolar distance of that match
// under our relative pose T_10 = T1 T0^-1 and integer-centre K tests the pose
// and centre conventions against the real reconstruction.
TEST(MegaDepth, RealSceneInfoPosesAreWorldToCamera) {
  PANCONVERT_REAL_SAMPLE(info, "megadepth/scene_info/0015_0.1_0.3.npz");
  if (!PythonHas("numpy")) GTEST_SKIP() << "no numpy in /usr/bin/python3";
  const fs::path dump = TestDir() / "pairs.txt";
  const std::string command =
      std::string(kPython) +
      " -c \"import sys,numpy as np\n"
      "d=np.load(sys.argv[1],allow_pickle=True)\n"
      "out=open(sys.argv[2],'w')\n"
      "for (i,j),s,m in d['pair_infos']:\n"
      "  v=[s]+list(m)+list(d['intrinsics'][i].ravel())+"
      "list(d['intrinsics'][j].ravel())+list(np.ravel(d['poses'][i]))+"
      "list(np.ravel(d['poses'][j]))\n"
      "  out.write(' '.join(repr(float(x)) for x in v)+chr(10))\n\" '" +
      info.string() + "' '" + dump.string() + "'";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;

  std::ifstream in(dump);
  std::vector<double> ours, swapped;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    double score;
    double match[4];
    Matrix3d K[2];
    Matrix4d P[2];
    fields >> score >> match[0] >> match[1] >> match[2] >> match[3];
    for (auto& k : K)
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) fields >> k(r, c);
    for (auto& p : P)
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) fields >> p(r, c);
    ASSERT_FALSE(fields.fail()) << line;
    EXPECT_GE(score, 0.1);
    EXPECT_LE(score, 0.3);
    // As COLMAP images: qvec from R, tvec = t (w2c).
    ColmapImage image[2];
    for (int k = 0; k < 2; ++k) {
      const Eigen::Quaterniond q(Matrix3d(P[k].block<3, 3>(0, 0)));
      image[k].qvec_wxyz = Vector4d(q.w(), q.x(), q.y(), q.z());
      image[k].tvec = P[k].block<3, 1>(0, 3);
    }
    PinholeCamera camera[2];
    for (int k = 0; k < 2; ++k) {
      camera[k] =
          PinholeFromConvention(K[k](0, 0),
                                K[k](1, 1),
                                K[k](0, 2),
                                K[k](1, 2),
                                static_cast<int>(std::lround(2 * K[k](0, 2))),
                                static_cast<int>(std::lround(2 * K[k](1, 2))),
                                PixelCentre::kHalf);
    }
    auto epipolar = [&](const Rigid3d& t10) {
      const Vector3d& t = t10.translation;
      Matrix3d tx;
      tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
      const Matrix3d F = camera[1].K().inverse().transpose() * tx *
                         t10.rotation * camera[0].K().inverse();
      const Vector2d p0 =
          ToIntegerCentre(Vector2d(match[0], match[1]), PixelCentre::kHalf);
      const Vector2d p1 =
          ToIntegerCentre(Vector2d(match[2], match[3]), PixelCentre::kHalf);
      const Vector3d l = F * p0.homogeneous();
      return std::abs(p1.homogeneous().dot(l)) / std::hypot(l.x(), l.y());
    };
    const Rigid3d t10 = MegaDepthCam1FromCam0(image[0], image[1]);
    // Same as T1 T0^-1 of the stored 4x4 matrices.
    const Matrix4d direct = P[1] * P[0].inverse();
    EXPECT_LT((t10.ToMatrix() - direct).cwiseAbs().maxCoeff(), 1e-6);
    ours.push_back(epipolar(t10));
    // The c2w reading (SEA-RAFT style, P-M2) of the same matrices.
    const Rigid3d c2w_reading =
        Rigid3d::FromMatrix(Matrix4d(P[1].inverse() * P[0]));
    swapped.push_back(epipolar(c2w_reading));
  }
  ASSERT_EQ(ours.size(), 300u);
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  std::printf(
      "megadepth 0015 central matches: median epipolar distance %.3f px "
      "(w2c, ours), %.1f px (c2w reading)\n",
      median(ours),
      median(swapped));
  EXPECT_LT(median(ours), 1.5);
  EXPECT_GT(median(swapped), 20.0);
}

}  // namespace
}  // namespace panconvert
