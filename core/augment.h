#pragma once

// Exact geometric augmentation of image pairs (DESIGN.md §2 "Augmentation").
//
// (a) Vertical shift: img0 is cropped at a window, img1 at the same window
//     shifted down by dy rows (dy = top(img1) - top(img0), any integer). In
//     crop coordinates the GT becomes F' = F + (0, -dy) for any flow, which is
//     (-d, -dy) for a left-reference stereo pair and (+d, -dy) for a right one.
//     Targets that leave img1's crop (in-view rule 0 <= x <= w - 1,
//     0 <= y <= h - 1) become invalid with flow (0, 0).
// (b) Rotation by k counter-clockwise quarter turns, exactly as numpy.rot90:
//     one turn maps pixel (x, y) of a W x H image to (y, W - 1 - x) of an
//     H x W image, and flow vectors (u, v) to (v, -u). Only for pairs of
//     equal image size.
// The shift comes first, then the rotation. Cameras follow with CropPinhole
// (img0: crop0; img1: ShiftWindowDown(crop0, dy)) and RotatePinhole90, poses
// with RotateRelativePose90 (a crop or shift leaves cam1_from_cam0 unchanged).

#include "core/camera.h"
#include "core/pose.h"
#include "core/types.h"

#include <opencv2/core.hpp>

namespace panconvert {

// A crop window in pixels: columns [left, left + width), rows [top, top +
// height).
struct CropWindow {
  int left = 0;
  int top = 0;
  int width = 0;
  int height = 0;
};

// An image pair with its GT flow (img0 -> img1) after augmentation.
struct AugmentedPair {
  cv::Mat image0;
  cv::Mat image1;
  FlowField gt;
};

// The window `crop` moved down by dy rows (img1's window for a vertical shift).
CropWindow ShiftWindowDown(const CropWindow& crop, int dy);

// Crops img0 at crop0 and img1 at ShiftWindowDown(crop0, dy); gt (flow
// CV_32FC2 and valid CV_8UC1 in img0's shape, nonzero = valid) becomes
// F + (0, -dy) in crop coordinates, invalid where the target leaves img1's
// crop. Images of any type, copied (not views). Throws std::invalid_argument
// when a window is empty or not inside its image, or gt does not match img0.
AugmentedPair VerticalShiftCrop(const cv::Mat& img0,
                                const cv::Mat& img1,
                                const FlowField& gt,
                                const CropWindow& crop0,
                                int dy);

// `image` (any type, non-empty) rotated by k counter-clockwise quarter turns
// like numpy.rot90(image, k); k is any integer (taken mod 4). Always a copy.
cv::Mat RotateImage90(const cv::Mat& image, int k);

// Both images and the GT rotated by k counter-clockwise quarter turns; flow
// vectors turn with the image ((u, v) -> (v, -u) per turn). Throws
// std::invalid_argument unless image0, image1 and gt have the same size.
AugmentedPair Rotate90(const AugmentedPair& pair, int k);

// Intrinsics of a crop: cx -= left, cy -= top, size = the window's. Throws
// std::invalid_argument when the window is empty or not inside the camera.
PinholeCamera CropPinhole(const PinholeCamera& camera, const CropWindow& crop);

// Intrinsics after k counter-clockwise quarter turns; per turn fx <-> fy,
// cx' = cy, cy' = W - 1 - cx, width <-> height (W = width before the turn).
PinholeCamera RotatePinhole90(const PinholeCamera& camera, int k);

// R_z with X_new_cam = R_z X_old_cam for k counter-clockwise image quarter
// turns; one turn maps (X, Y, Z) to (Y, -X, Z). Pairs with RotatePinhole90.
Matrix3d QuarterTurnRotation(int k);

// cam1_from_cam0 of a pair whose two images were both rotated by k quarter
// turns: R_z T R_z^T with R_z = QuarterTurnRotation(k).
Rigid3d RotateRelativePose90(const Rigid3d& cam1_from_cam0, int k);

}  // namespace panconvert
