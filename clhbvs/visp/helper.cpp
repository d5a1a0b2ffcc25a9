// clhbvs-visp: ViSP 3.5's pose, hand-eye calibration and AprilTag detector behind a line protocol
// on stdin/stdout, one reply line a request (clhbvs/visp/__init__.py speaks it).
//
//   version                                   -> ok MAJOR.MINOR.PATCH
//   pose px py u0 v0 n  (X Y Z u v) x n       -> ok cMo(3x4, row-major) residual | fail WHY
//   handeye n  (cMo(3x4) rMe(3x4)) x n        -> ok eMc(3x4) | fail WHY
//   apriltag w h size px py u0 v0 \n  w*h bytes (8-bit grey, row-major)
//                                             -> ok n (id (u v) x 4 cMo(3x4)) x n
//
// Pixels are (u, v) = (column, row) both ways; a vpImagePoint's (i, j) = (row, column) is turned
// into (u, v) = (j, i) here and nowhere else.

#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpConfig.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpPoint.h>
#include <visp3/detection/vpDetectorAprilTag.h>
#include <visp3/vision/vpHandEyeCalibration.h>
#include <visp3/vision/vpPose.h>

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <exception>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace {

vpHomogeneousMatrix read_matrix(std::istream &in) {
  vpHomogeneousMatrix M;  // identity, then the 3x4 block row by row
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 4; ++c) in >> M[r][c];
  return M;
}

void write_matrix(std::ostream &out, const vpHomogeneousMatrix &M) {
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 4; ++c) out << ' ' << M[r][c];
}

std::string pose(std::istream &in) {
  double px, py, u0, v0;
  int n;
  in >> px >> py >> u0 >> v0 >> n;
  if (!in || n < 4) return "fail pose needs camera parameters and at least 4 points";
  vpPose p;
  for (int k = 0; k < n; ++k) {
    double X, Y, Z, u, v, x, y;
    in >> X >> Y >> Z >> u >> v;
    vpPoint P(X, Y, Z);
    x = (u - u0) / px;  // vpPixelMeterConversion without distortion
    y = (v - v0) / py;
    P.set_x(x);
    P.set_y(y);
    p.addPoint(P);
  }
  if (!in) return "fail pose: short input";
  // the lower residual of ViSP's two planar-capable starts, each refined by virtual visual
  // servoing (what vpDetectorAprilTag's BEST_RESIDUAL_VIRTUAL_VS does)
  vpHomogeneousMatrix best;
  double best_res = -1.0;
  for (auto method : {vpPose::DEMENTHON_VIRTUAL_VS, vpPose::LAGRANGE_VIRTUAL_VS}) {
    vpHomogeneousMatrix cMo;
    try {
      if (!p.computePose(method, cMo)) continue;
    } catch (const std::exception &) {
      continue;
    }
    double res = p.computeResidual(cMo);
    if (best_res < 0 || res < best_res) {  // (no comma here: ViSP's matrices overload it)
      best = cMo;
      best_res = res;
    }
  }
  if (best_res < 0) return "fail ViSP found no pose";
  std::ostringstream out;
  out << std::setprecision(17) << "ok";
  write_matrix(out, best);
  out << ' ' << best_res;
  return out.str();
}

std::string handeye(std::istream &in) {
  int n;
  in >> n;
  if (!in || n < 3) return "fail handeye needs at least 3 poses";
  std::vector<vpHomogeneousMatrix> cMo(n), rMe(n);
  for (int k = 0; k < n; ++k) {
    cMo[k] = read_matrix(in);
    rMe[k] = read_matrix(in);
  }
  if (!in) return "fail handeye: short input";
  vpHomogeneousMatrix eMc;
  if (vpHandEyeCalibration::calibrate(cMo, rMe, eMc) != 0) return "fail ViSP's hand-eye calibration failed";
  std::ostringstream out;
  out << std::setprecision(17) << "ok";
  write_matrix(out, eMc);
  return out.str();
}

std::string apriltag(std::istream &in) {
  unsigned w, h;
  double size, px, py, u0, v0;
  in >> w >> h >> size >> px >> py >> u0 >> v0;
  if (!in || w == 0 || h == 0 || w > 20000 || h > 20000) return "fail apriltag: bad header";
  in.get();  // the newline before the pixels
  vpImage<unsigned char> I(h, w);
  in.read(reinterpret_cast<char *>(I.bitmap), static_cast<std::streamsize>(w) * h);
  if (!in) return "fail apriltag: short image";
  static vpDetectorAprilTag detector(vpDetectorAprilTag::TAG_36h11);
  vpCameraParameters cam(px, py, u0, v0);
  std::vector<vpHomogeneousMatrix> poses;
  detector.detect(I, size, cam, poses);
  std::vector<std::vector<vpImagePoint> > corners = detector.getTagsCorners();
  std::vector<int> ids = detector.getTagsId();
  std::ostringstream out;
  out << std::setprecision(17) << "ok " << corners.size();
  for (size_t k = 0; k < corners.size(); ++k) {
    out << ' ' << ids[k];
    for (const vpImagePoint &ip : corners[k]) out << ' ' << ip.get_j() << ' ' << ip.get_i();
    write_matrix(out, poses[k]);
  }
  return out.str();
}

}  // namespace

int main() {
  // ViSP prints its own diagnostics on std::cout: the replies get the real stdout, a descriptor
  // of their own, and std::cout (fd 1) goes to /dev/null.
  FILE *replies = fdopen(dup(1), "w");
  int null = open("/dev/null", O_WRONLY);
  if (replies == nullptr || null < 0 || dup2(null, 1) < 0) return 3;
  std::string command;
  while (std::cin >> command) {
    std::string reply;
    try {
      if (command == "version") {
        std::ostringstream v;
        v << "ok " << VISP_VERSION_MAJOR << '.' << VISP_VERSION_MINOR << '.' << VISP_VERSION_PATCH;
        reply = v.str();
      } else if (command == "pose") {
        reply = pose(std::cin);
      } else if (command == "handeye") {
        reply = handeye(std::cin);
      } else if (command == "apriltag") {
        reply = apriltag(std::cin);
      } else {
        reply = "fail unknown request " + command;
        std::cin.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
      }
    } catch (const std::exception &e) {
      reply = std::string("fail ViSP: ") + e.what();
    }
    for (char &c : reply)
      if (c == '\n') c = ' ';
    std::fputs((reply + "\n").c_str(), replies);
    std::fflush(replies);
    if (!std::cin) break;
  }
  return 0;
}
