#include "core/augment.h"

#include "core/check.h"

#include <cstdint>
#include <limits>

namespace panconvert {
namespace {

// k mod 4 in [0, 3], for any int (including INT_MIN).
int QuarterTurns(int k) { return ((k % 4) + 4) % 4; }

void CheckWindowInside(const CropWindow& window,
                       int width,
                       int height,
                       const char* what) {
  PANCONVERT_CHECK_MSG(window.width > 0 && window.height > 0,
                       what << ": crop window must have a positive size, got "
                            << window.width << "x" << window.height);
  const int64_t right = int64_t{window.left} + window.width;
  const int64_t bottom = int64_t{window.top} + window.height;
  PANCONVERT_CHECK_MSG(
      window.left >= 0 && window.top >= 0 && right <= width && bottom <= height,
      what << ": crop window (left " << window.left << ", top " << window.top
           << ", " << window.width << "x" << window.height
           << ") is not inside the " << width << "x" << height << " image");
}

void CheckImage(const cv::Mat& image, const char* what) {
  PANCONVERT_CHECK_MSG(!image.empty(), what << " is empty");
  PANCONVERT_CHECK_MSG(image.dims == 2, what << " must be a 2-D matrix");
}

void CheckFlowField(const FlowField& gt, cv::Size size, const char* what) {
  PANCONVERT_CHECK_MSG(gt.flow.type() == CV_32FC2 && gt.flow.dims == 2,
                       what << ": gt.flow must be a CV_32FC2 matrix, got "
                            << cv::typeToString(gt.flow.type()));
  PANCONVERT_CHECK_MSG(gt.valid.type() == CV_8UC1 && gt.valid.dims == 2,
                       what << ": gt.valid must be a CV_8UC1 matrix, got "
                            << cv::typeToString(gt.valid.type()));
  PANCONVERT_CHECK_MSG(gt.flow.size() == size && gt.valid.size() == size,
                       what << ": gt flow " << gt.flow.cols << "x"
                            << gt.flow.rows << " and valid " << gt.valid.cols
                            << "x" << gt.valid.rows << " must have img0's size "
                            << size.width << "x" << size.height);
}

// -x without producing -0.0f (invalid pixels keep flow (+0, +0)).
float Negate(float x) { return -x + 0.0f; }

// (u, v) after k counter-clockwise quarter turns (k in [0, 3]).
cv::Vec2f RotateVector(const cv::Vec2f& f, int k) {
  switch (k) {
    case 1:
      return {f[1], Negate(f[0])};
    case 2:
      return {Negate(f[0]), Negate(f[1])};
    case 3:
      return {Negate(f[1]), f[0]};
    default:
      return f;
  }
}

}  // namespace

CropWindow ShiftWindowDown(const CropWindow& crop, int dy) {
  const int64_t top = int64_t{crop.top} + dy;
  PANCONVERT_CHECK_MSG(
      top >= std::numeric_limits<int>::min() &&
          top <= std::numeric_limits<int>::max(),
      "ShiftWindowDown: top " << crop.top << " + dy " << dy << " overflows");
  return {crop.left, static_cast<int>(top), crop.width, crop.height};
}

AugmentedPair VerticalShiftCrop(const cv::Mat& img0,
                                const cv::Mat& img1,
                                const FlowField& gt,
                                const CropWindow& crop0,
                                int dy) {
  CheckImage(img0, "VerticalShiftCrop: img0");
  CheckImage(img1, "VerticalShiftCrop: img1");
  CheckFlowField(gt, img0.size(), "VerticalShiftCrop");
  CheckWindowInside(crop0, img0.cols, img0.rows, "VerticalShiftCrop: img0");
  const CropWindow crop1 = ShiftWindowDown(crop0, dy);
  CheckWindowInside(crop1,
                    img1.cols,
                    img1.rows,
                    "VerticalShiftCrop: img1 (window shifted by dy)");

  const cv::Rect rect0(crop0.left, crop0.top, crop0.width, crop0.height);
  const cv::Rect rect1(crop1.left, crop1.top, crop1.width, crop1.height);
  AugmentedPair out;
  out.image0 = img0(rect0).clone();
  out.image1 = img1(rect1).clone();
  out.gt.flow.create(crop0.height, crop0.width, CV_32FC2);
  out.gt.valid.create(crop0.height, crop0.width, CV_8UC1);
  for (int y = 0; y < crop0.height; ++y) {
    const cv::Vec2f* flow_row =
        gt.flow.ptr<cv::Vec2f>(y + crop0.top) + crop0.left;
    const uint8_t* valid_row =
        gt.valid.ptr<uint8_t>(y + crop0.top) + crop0.left;
    cv::Vec2f* out_flow_row = out.gt.flow.ptr<cv::Vec2f>(y);
    uint8_t* out_valid_row = out.gt.valid.ptr<uint8_t>(y);
    for (int x = 0; x < crop0.width; ++x) {
      const float u = flow_row[x][0];
      const float v =
          static_cast<float>(static_cast<double>(flow_row[x][1]) - dy);
      // The in-view test uses the values as stored, so readers agree with it.
      const bool keep =
          valid_row[x] != kInvalid && InView(crop0.width,
                                             crop0.height,
                                             x + static_cast<double>(u),
                                             y + static_cast<double>(v));
      out_flow_row[x] = keep ? cv::Vec2f(u, v) : cv::Vec2f(0.0f, 0.0f);
      out_valid_row[x] = keep ? kValid : kInvalid;
    }
  }
  return out;
}

cv::Mat RotateImage90(const cv::Mat& image, int k) {
  CheckImage(image, "RotateImage90: image");
  cv::Mat rotated;
  switch (QuarterTurns(k)) {
    case 1:  // numpy.rot90 k=1: out(i, j) = in(j, W - 1 - i).
      cv::rotate(image, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
      break;
    case 2:
      cv::rotate(image, rotated, cv::ROTATE_180);
      break;
    case 3:
      cv::rotate(image, rotated, cv::ROTATE_90_CLOCKWISE);
      break;
    default:
      rotated = image.clone();
      break;
  }
  return rotated;
}

AugmentedPair Rotate90(const AugmentedPair& pair, int k) {
  CheckImage(pair.image0, "Rotate90: image0");
  CheckImage(pair.image1, "Rotate90: image1");
  PANCONVERT_CHECK_MSG(pair.image0.size() == pair.image1.size(),
                       "Rotate90: rotation needs images of equal size, got "
                           << pair.image0.cols << "x" << pair.image0.rows
                           << " and " << pair.image1.cols << "x"
                           << pair.image1.rows);
  CheckFlowField(pair.gt, pair.image0.size(), "Rotate90");
  const int turns = QuarterTurns(k);
  AugmentedPair out;
  out.image0 = RotateImage90(pair.image0, turns);
  out.image1 = RotateImage90(pair.image1, turns);
  out.gt.valid = RotateImage90(pair.gt.valid, turns);
  out.gt.flow = RotateImage90(pair.gt.flow, turns);
  for (int y = 0; y < out.gt.flow.rows; ++y) {
    cv::Vec2f* row = out.gt.flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < out.gt.flow.cols; ++x) {
      row[x] = RotateVector(row[x], turns);
    }
  }
  return out;
}

PinholeCamera CropPinhole(const PinholeCamera& camera, const CropWindow& crop) {
  CheckWindowInside(crop, camera.width, camera.height, "CropPinhole");
  PinholeCamera cropped = camera;
  cropped.width = crop.width;
  cropped.height = crop.height;
  cropped.cx = camera.cx - crop.left;
  cropped.cy = camera.cy - crop.top;
  return cropped;
}

PinholeCamera RotatePinhole90(const PinholeCamera& camera, int k) {
  PinholeCamera rotated = camera;
  for (int turn = 0; turn < QuarterTurns(k); ++turn) {
    const PinholeCamera before = rotated;
    rotated.width = before.height;
    rotated.height = before.width;
    rotated.fx = before.fy;
    rotated.fy = before.fx;
    rotated.cx = before.cy;
    rotated.cy = before.width - 1.0 - before.cx;
  }
  return rotated;
}

Matrix3d QuarterTurnRotation(int k) {
  Matrix3d one_turn;
  one_turn << 0.0, 1.0, 0.0,  //
      -1.0, 0.0, 0.0,         //
      0.0, 0.0, 1.0;
  Matrix3d rotation = Matrix3d::Identity();
  for (int turn = 0; turn < QuarterTurns(k); ++turn) {
    rotation = one_turn * rotation;
  }
  return rotation;
}

Rigid3d RotateRelativePose90(const Rigid3d& cam1_from_cam0, int k) {
  const Matrix3d r_z = QuarterTurnRotation(k);
  Rigid3d rotated;
  rotated.rotation = r_z * cam1_from_cam0.rotation * r_z.transpose();
  rotated.translation = r_z * cam1_from_cam0.translation;
  return rotated;
}

}  // namespace panconvert
