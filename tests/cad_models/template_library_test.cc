#include "cad_models/template_library.h"

#include <gtest/gtest.h>

#include <algorithm>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <string>

#include "cad_models/car_generator.h"
#include "solver/box3d.h"
#include "solver/geometry.h"

namespace keylift::cad {
namespace {

std::string SourceTemplates() {
  const char* dir = std::getenv("KEYLIFT_SOURCE_DIR");
  return std::string(dir ? dir : KEYLIFT_TEST_SOURCE_DIR) +
         "/cad_models/templates.json";
}

double PointTriangleDistance(const Eigen::Vector3d& p,
                             const Eigen::Vector3d& a,
                             const Eigen::Vector3d& b,
                             const Eigen::Vector3d& c) {
  // Closest point on a triangle (Ericson, Real-Time Collision Detection 5.1.5).
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return (p - a).norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return (p - b).norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0)
    return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return (p - c).norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0)
    return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  }
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * vb * denom + ac * vc * denom)).norm();
}

double DistanceToMesh(const Eigen::Vector3d& p, const TriangleMesh& mesh) {
  double best = 1e9;
  for (const auto& f : mesh.faces) {
    best = std::min(best,
                    PointTriangleDistance(p, mesh.vertices[f(0)].cast<double>(),
                                          mesh.vertices[f(1)].cast<double>(),
                                          mesh.vertices[f(2)].cast<double>()));
  }
  return best;
}

class TemplatesTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    library_ = new std::vector<TemplateEntry>(LoadTemplates(SourceTemplates()));
  }
  static void TearDownTestSuite() { delete library_; }
  static std::vector<TemplateEntry>* library_;
};
std::vector<TemplateEntry>* TemplatesTest::library_ = nullptr;

TEST_F(TemplatesTest, FiveTemplatesWithFourteenNamedKeypoints) {
  const auto& library = *library_;
  ASSERT_EQ(library.size(), 5u);
  std::set<std::string> names;
  for (const TemplateEntry& e : library) {
    names.insert(e.cad.name);
    EXPECT_NO_THROW(e.cad.Check());
    EXPECT_GE(e.mesh.faces.size(), 300u) << e.cad.name;
    EXPECT_LE(e.mesh.faces.size(), 5000u) << e.cad.name;
    EXPECT_TRUE(e.cad.mean_dims.IsValid());
    for (int p = 0; p < kNumVerticalPairs; ++p) {
      EXPECT_EQ(e.cad.vertical_pairs[p].top, kVerticalPairs[p].top);
      EXPECT_EQ(e.cad.vertical_pairs[p].bottom, kVerticalPairs[p].bottom);
    }
  }
  EXPECT_EQ(names.size(), 5u);
}

TEST_F(TemplatesTest, KeypointsLieOnTheMeshSurface) {
  for (const TemplateEntry& e : *library_) {
    for (int k = 0; k < kNumKeypoints; ++k) {
      EXPECT_LT(DistanceToMesh(e.cad.keypoints[k], e.mesh), 1e-4)
          << e.cad.name << " " << kKeypointNames[k];
    }
  }
}

TEST_F(TemplatesTest, MeshesAreNormalisedClosedAndFaceOutwards) {
  for (const TemplateEntry& e : *library_) {
    Eigen::Vector3f lo = e.mesh.vertices[0], hi = lo;
    for (const auto& v : e.mesh.vertices) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    EXPECT_TRUE(lo.isApprox(Eigen::Vector3f(-0.5f, -1.0f, -0.5f), 1e-5f))
        << e.cad.name;
    EXPECT_NEAR(hi.x(), 0.5f, 1e-5f);
    EXPECT_NEAR(hi.y(), 0.0f, 1e-5f);
    EXPECT_NEAR(hi.z(), 0.5f, 1e-5f);
    // Divergence theorem: CCW-from-outside closed pieces give a positive
    // volume; inward or open pieces would cancel or flip it.
    double volume = 0.0;
    for (const auto& f : e.mesh.faces) {
      volume += e.mesh.vertices[f(0)].cast<double>().dot(
                    e.mesh.vertices[f(1)].cast<double>().cross(
                        e.mesh.vertices[f(2)].cast<double>())) /
                6.0;
    }
    EXPECT_GT(volume, 0.45) << e.cad.name;
    EXPECT_LT(volume, 0.9) << e.cad.name;
  }
}

// The vertical pairs: top and bottom share x (vertical seen from the side),
// and lean inward by the greenhouse's tumblehome, at most 25 degrees in the
// object frame; in the image at KITTI poses their median lean is below 15
// degrees and the worst (6 m away, 8 m to the side) below 40 degrees
// (docs/CAD_TEMPLATES.md measures what the lean costs the lifting).
TEST_F(TemplatesTest, VerticalPairsAreNearVerticalInTheImageAtKittiPoses) {
  const Camera camera = Camera::KittiDefault();
  std::vector<double> leans;
  for (const TemplateEntry& e : *library_) {
    for (const VerticalPair& pair : e.cad.vertical_pairs) {
      const Eigen::Vector3d d = ScaledPointInObject<double>(
          e.cad.mean_dims.AsHwl(), e.cad.keypoints[pair.bottom] - e.cad.keypoints[pair.top]);
      EXPECT_EQ(d.x(), 0.0) << e.cad.name;
      ASSERT_GT(d.y(), 0.0) << e.cad.name;
      const double lean = std::atan2(std::abs(d.z()), d.y()) * 180.0 / kPi;
      EXPECT_LT(lean, 25.0) << e.cad.name;
      EXPECT_GT(lean, 5.0) << e.cad.name << ": no tumblehome";
    }
    for (double x : {-8.0, -3.0, 0.0, 4.0, 9.0}) {
      for (double z : {6.0, 15.0, 35.0}) {
        for (int k = 0; k < 12; ++k) {
          Box3d box;
          box.location_in_cam = Eigen::Vector3d(x, 1.65, z);
          box.dims = e.cad.mean_dims;
          box.yaw = -kPi + k * kPi / 6.0;
          for (const VerticalPair& pair : e.cad.vertical_pairs) {
            const Eigen::Vector2d top =
                camera.Project(box.PointInCamera(e.cad.keypoints[pair.top]));
            const Eigen::Vector2d bottom =
                camera.Project(box.PointInCamera(e.cad.keypoints[pair.bottom]));
            const double dv = bottom.y() - top.y();
            ASSERT_GT(dv, 0.0) << e.cad.name;
            const double degrees =
                std::atan2(std::abs(bottom.x() - top.x()), dv) * 180.0 / kPi;
            EXPECT_LT(degrees, 40.0)
                << e.cad.name << " x " << x << " z " << z << " yaw " << box.yaw;
            leans.push_back(degrees);
          }
        }
      }
    }
  }
  std::nth_element(leans.begin(), leans.begin() + leans.size() / 2, leans.end());
  EXPECT_LT(leans[leans.size() / 2], 15.0);
}

TEST_F(TemplatesTest, AssignmentFollowsTheClassCentres) {
  const auto& library = *library_;
  for (size_t t = 0; t < library.size(); ++t) {
    ASSERT_TRUE(library[t].class_centre.IsValid()) << library[t].cad.name;
    // A car at the class centre's (h, l) gets it, whatever its width.
    for (double w : {1.4, 1.7, 2.0}) {
      const Dimensions dims{library[t].class_centre.h, w, library[t].class_centre.l};
      EXPECT_EQ(AssignTemplate(dims, library), static_cast<int>(t));
    }
  }
  // A tall car is a van, a short low one a hatchback, a long low one an estate.
  EXPECT_EQ(library[AssignTemplate(Dimensions{2.0, 1.8, 4.6}, library)].cad.name, "van");
  EXPECT_EQ(library[AssignTemplate(Dimensions{1.45, 1.6, 3.4}, library)].cad.name, "hatchback");
  EXPECT_EQ(library[AssignTemplate(Dimensions{1.45, 1.7, 4.7}, library)].cad.name, "estate");
  EXPECT_EQ(library[AssignTemplate(Dimensions{1.72, 1.7, 4.1}, library)].cad.name, "suv");
  // Without class centres (older files) the ratios decide.
  std::vector<TemplateEntry> legacy = library;
  for (TemplateEntry& e : legacy) e.class_centre = Dimensions{0.0, 0.0, 0.0};
  for (size_t t = 0; t < legacy.size(); ++t) {
    const Dimensions dims{legacy[t].h_over_l * 4.0, legacy[t].w_over_l * 4.0, 4.0};
    EXPECT_EQ(AssignTemplate(dims, legacy), static_cast<int>(t));
  }
  EXPECT_THROW(AssignTemplate(Dimensions{0.0, 1.0, 1.0}, library),
               std::invalid_argument);
  EXPECT_THROW(AssignTemplate(Dimensions{NAN, 1.0, 1.0}, library),
               std::invalid_argument);
  EXPECT_THROW(AssignTemplate(Dimensions{1.5, 1.6, 4.0}, {}),
               std::invalid_argument);
}

TEST(GenerateCarTest, BadProfileThrows) {
  CarProfile p = DefaultCarProfiles()[0];
  p.a_pillar_x = 0.3;  // on the hood, not in the greenhouse
  EXPECT_THROW(GenerateCar(p), std::invalid_argument);
  p = DefaultCarProfiles()[0];
  p.top_line[3].x() = 0.6;
  EXPECT_THROW(GenerateCar(p), std::invalid_argument);
}

// Writes a modified copy of the repository's templates.json next to copies of
// its meshes and expects LoadTemplates to fail with `needle` in the message.
void ExpectLoadError(const std::function<void(nlohmann::json*)>& edit,
                     const std::string& needle) {
  std::ifstream in(SourceTemplates());
  nlohmann::json root = nlohmann::json::parse(in);
  for (auto& t : root["templates"]) {
    t["mesh"] =
        std::filesystem::path(SourceTemplates()).parent_path().string() + "/" +
        t["mesh"].get<std::string>();
  }
  edit(&root);
  const auto path = std::filesystem::temp_directory_path() /
                    ("keylift_bad_templates_" + std::to_string(::getpid()) + ".json");
  std::ofstream(path) << root.dump();
  try {
    LoadTemplates(path.string());
    ADD_FAILURE() << "no error for " << needle;
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path.string()), std::string::npos) << what;
    EXPECT_NE(what.find(needle), std::string::npos) << what;
  }
  std::filesystem::remove(path);
}

TEST(LoadTemplatesTest, BadFilesGiveClearErrors) {
  EXPECT_THROW(LoadTemplates("/nonexistent/templates.json"),
               std::runtime_error);
  ExpectLoadError(
      [](nlohmann::json* j) { (*j)["templates"][1]["keypoints"].erase(3); },
      "expected 14 keypoints");
  ExpectLoadError([](nlohmann::json* j) { (*j)["templates"][2].erase("class_centre_hwl"); },
                  "class_centre_hwl must be given for every template or for none");
  ExpectLoadError(
      [](nlohmann::json* j) { (*j)["templates"][0]["class_centre_hwl"][0] = -1.0; },
      "class_centre_hwl");
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][0]["keypoints"][2]["name"] = "wheel_middle";
      },
      "unknown keypoint name 'wheel_middle'");
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][0]["keypoints"][2]["name"] = "wheel_fl";
      },
      "given twice");
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][2]["mesh"] = "/nonexistent/car.obj";
      },
      "/nonexistent/car.obj");
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][0]["keypoints"][0]["xyz"][1] = "nan";
      },
      "expected a number");
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][0]["keypoints"][0]["xyz"][1] = 2.0;
      },
      "outside the normalised box");
  ExpectLoadError([](nlohmann::json* j) { (*j)["templates"][3]["id"] = 7; },
                  "id must be 3");
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][0]["vertical_pairs"][0] = {"headlight_l", "wheel_fl"};
      },
      "vertical pair 0");
  // Beyond int: must not wrap to some other count.
  ExpectLoadError(
      [](nlohmann::json* j) {
        (*j)["templates"][0]["num_train_cars"] = int64_t{5000000000};
      },
      "num_train_cars");
  // Broken JSON.
  const auto path = std::filesystem::temp_directory_path() /
                    ("keylift_broken_" + std::to_string(::getpid()) + ".json");
  std::ofstream(path) << "{\"templates\": [";
  try {
    LoadTemplates(path.string());
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path.string() + ": malformed JSON at byte"),
              std::string::npos)
        << e.what();
  }
  std::filesystem::remove(path);
}

// The repository's templates.json (meshes by absolute path) as text, edited
// by `edit`, must fail to load with exactly `expected` (the path replaced).
void ExpectLoadTextError(const std::function<std::string(std::string)>& edit,
                         const std::string& expected) {
  std::ifstream in(SourceTemplates());
  nlohmann::json root = nlohmann::json::parse(in);
  for (auto& t : root["templates"]) {
    t["mesh"] = std::filesystem::path(SourceTemplates()).parent_path().string() + "/" +
                t["mesh"].get<std::string>();
  }
  const auto path = std::filesystem::temp_directory_path() /
                    ("keylift_bad_templates_text_" + std::to_string(::getpid()) + ".json");
  std::ofstream(path) << edit(root.dump());
  try {
    LoadTemplates(path.string());
    ADD_FAILURE() << "no error for " << expected;
  } catch (const std::runtime_error& e) {
    std::string want = expected;
    want.replace(want.find("{path}"), 6, path.string());
    EXPECT_EQ(std::string(e.what()), want);
  }
  std::filesystem::remove(path);
}

std::string ReplaceFirst(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// Found by a mutation fuzz: a value nested 70,000 deep crashed (SIGSEGV) in
// nlohmann's recursive dump() while the error message was built.
TEST(LoadTemplatesTest, DeepNestingIsAnErrorNotACrash) {
  std::ifstream in(SourceTemplates());
  const std::string dumped = nlohmann::json::parse(in).dump();
  // mean_dims_hwl of template 0 sits in 3 containers ({, "templates": [, {):
  // its 62nd '[' is the 65th container, the first beyond the limit of 64.
  const size_t at = dumped.find("\"mean_dims_hwl\":") + 16;
  ExpectLoadTextError(
      [](std::string text) {
        const size_t at = text.find("\"mean_dims_hwl\":") + 16;
        return text.substr(0, at) + std::string(70000, '[') + std::string(70000, ']') +
               text.substr(text.find(']', at) + 1);
      },
      "{path}: JSON nested deeper than 64 levels at byte " + std::to_string(at + 62));
}

TEST(LoadTemplatesTest, NumbersBeyondDoubleAndFlatMeshesNameTheFile) {
  ExpectLoadTextError(
      [](std::string text) { return ReplaceFirst(text, "\"h_over_l\":", "\"h_over_l\":1e400,\"x\":"); },
      "{path}: malformed JSON: [json.exception.out_of_range.406] number overflow parsing "
      "'1e400'");
  const std::string flat =
      (std::filesystem::temp_directory_path() / "keylift_flat_mesh.obj").string();
  std::ofstream(flat) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  ExpectLoadError([&](nlohmann::json* j) { (*j)["templates"][0]["mesh"] = flat; },
                  flat + ": NormaliseToUnitBox: mesh has a zero or non-finite extent (1 1 0)");
  ExpectLoadError(
      [](nlohmann::json* j) { (*j)["templates"][1]["mean_dims_hwl"][2] = 1e308; },
      "template 1 'hatchback' mean_dims_hwl: must be in (0, 100] m, got [");
  EXPECT_THROW(
      {
        try {
          LoadTemplates(std::filesystem::temp_directory_path().string());
        } catch (const std::runtime_error& e) {
          EXPECT_EQ(std::string(e.what()),
                    std::filesystem::temp_directory_path().string() +
                        ": is a directory, not a file");
          throw;
        }
      },
      std::runtime_error);
}

}  // namespace
}  // namespace keylift::cad
