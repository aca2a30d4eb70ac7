#include "ispace_mapshare/eval/evaluation.h"
#include "ispace_mapshare/eval/trajectory_metrics.h"

#include "ispace_mapshare/io/trajectory_io.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>


namespace ispace_mapshare {


TrajectoryError trajectoryError(const std::vector<TimedPose>& est,
                                const std::vector<TimedPose>& truth_in, double tol) {
  TrajectoryError e;
  if (truth_in.empty()) return e;
  const std::vector<TimedPose> truth = sortedByStamp(truth_in);
  const AteResult ate = absoluteTrajectoryError(est, truth, tol);
  e.ate_rmse = ate.rmse;
  e.max_xy = ate.max;
  e.ate_aligned = ate.aligned_rmse;
  e.matched = ate.matched;
  // The loop-closure error: at the last pose of the estimate that has a truth.
  for (auto it = est.rbegin(); it != est.rend(); ++it) {
    const TimedPose* best = nearestPose(truth, it->first, tol);
    if (!best) continue;
    const PoseError pe = poseError(it->second, best->second);
    e.final_xy = pe.xy;
    e.final_yaw = pe.yaw;
    break;
  }
  return e;
}

bool localSensorError(const Pose2& est, const Pose2& truth, const std::vector<TimedPose>& traj,
                      const std::vector<TimedPose>& truth_traj, double radius, PoseError& out) {
  std::vector<Point2> a, b;
  for (const auto& [t, p] : traj) {
    const TimedPose* q = nearestPose(truth_traj, t, 0.01);
    if (!q || std::hypot(q->second.x - truth.x, q->second.y - truth.y) > radius) continue;
    a.push_back({p.x, p.y});
    b.push_back({q->second.x, q->second.y});
  }
  double extent = 0.0;
  for (const Point2& q : b) extent = std::max(extent, std::sqrt(dist2(q, b.front())));
  if (a.size() < 5 || extent < 0.5) return false;
  out = poseError(rigidFit(a, b).compose(est), truth);
  return true;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double idx = std::clamp(p, 0.0, 100.0) / 100.0 * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(idx)), hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (idx - lo) * (v[hi] - v[lo]);
}

namespace {
std::string num(double v, int prec = 6) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream o;
  o << std::setprecision(prec) << v;
  return o.str();
}
std::string fixed(double v, int prec) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(prec) << v;
  return o.str();
}
std::string signedFixed(double v, int prec) { return (v >= 0 ? "+" : "") + fixed(v, prec); }
/** An odometry error held at zero (its prior's std-dev 0: not estimated) has neither value nor
 * std-dev; report.json gives null and report.md "held at 0" for it, never 0 %. */
bool heldAtZero(double v, double sd) { return v == 0.0 && sd == 0.0; }
std::string quoted(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    o += c;
  }
  return o + "\"";
}
}  // namespace

namespace {
/** `, "<key>": {"xy_m": .., "yaw_deg": ..}` */
std::string errorJson(const char* key, const PoseError& e) {
  std::ostringstream o;
  o << ", \"" << key << "\": {\"xy_m\": " << num(e.xy) << ", \"yaw_deg\": " << num(rad2deg(e.yaw))
    << "}";
  return o.str();
}

std::string trajectoryJson(const TrajectoryError& e) {
  std::ostringstream o;
  o << "{\"ate_rmse_m\": " << num(e.ate_rmse) << ", \"final_xy_m\": " << num(e.final_xy)
    << ", \"max_xy_m\": " << num(e.max_xy) << ", \"ate_aligned_m\": " << num(e.ate_aligned)
    << "}";
  return o.str();
}

std::string refinementJson(const ReplayReport& r) {
  const RefinementSummary& f = r.refinement;
  std::ostringstream o;
  o << "{\"ran\": " << (f.ran ? "true" : "false");
  if (!f.ran) {
    o << ", \"skipped\": " << quoted(f.skipped) << "}";
    return o.str();
  }
  o << ", \"seconds\": " << num(f.seconds) << ", \"phase_s\": " << num(f.phase_seconds)
    << ", \"keyframes\": " << f.keyframes
    << ", \"scan_pairs\": " << f.scan_pairs << ", \"loop_pairs\": " << f.loop_pairs
    << ", \"rejected_loop_pairs\": " << f.rejected_pairs
    << ", \"held_loop_closures\": " << f.held_closures
    << ", \"loop_search\": {\"searched\": " << f.loop_searched
    << ", \"matches\": " << f.loop_matches << ", \"closures\": " << f.loop_closures
    << ", \"missed\": " << f.loop_missed << ", \"searches\": " << f.loop_searches
    << ", \"seconds\": " << num(f.loop_seconds) << "}"
    << ", \"map_spread_before\": " << num(f.spread_before)
    << ", \"map_spread_after\": " << num(f.spread_after)
    << ", \"map_spread_loops\": " << num(f.spread_loops)
    << ", \"path_rejected\": " << (f.path_rejected ? "true" : "false")
    << ", \"path_from_loops\": " << (f.path_from_loops ? "true" : "false")
    << ", \"scans_localised\": {\"between_keyframes\": " << f.scans_between
    << ", \"localised\": " << f.scans_localised << ", \"seconds\": " << num(f.localise_seconds)
    << "}";
  if (f.joint_ran)
    o << ", \"joint_rounds\": {\"rejected\": " << (f.joint_rejected ? "true" : "false")
      << ", \"map_spread\": " << num(f.spread_joint) << "}";
  o << ", \"phase_steps_s\": {\"path\": " << num(f.path_s) << ", \"robot_fits\": "
    << num(f.robot_fits_s) << ", \"sensors\": " << num(f.sensors_s)
    << ", \"localise\": " << num(f.localise_s) << ", \"map\": " << num(f.map_s)
    << ", \"searches\": " << num(f.searches_s) << "}";
  if (f.without_seconds > 0.0) o << ", \"without_sensors_s\": " << num(f.without_seconds);
  if (f.odom_estimated) {
    const auto value = [](double v, double sd, double unit) {
      return heldAtZero(v, sd) ? std::string("null") : num(unit * v);
    };
    const double pct = 100.0, deg = rad2deg(1.0);
    o << ", \"odometry_calibration\": {\"scale_error_pct\": "
      << value(f.odom_scale_error, f.odom_scale_error_std, pct)
      << ", \"scale_error_std_pct\": " << value(f.odom_scale_error_std, f.odom_scale_error, pct)
      << ", \"heading_drift_deg_per_m\": " << value(f.odom_drift, f.odom_drift_std, deg)
      << ", \"heading_drift_std_deg_per_m\": " << value(f.odom_drift_std, f.odom_drift, deg)
      << ", \"rotation_scale_error_pct\": "
      << value(f.odom_rotation_scale_error, f.odom_rotation_scale_error_std, pct)
      << ", \"rotation_scale_error_std_pct\": "
      << value(f.odom_rotation_scale_error_std, f.odom_rotation_scale_error, pct) << "}";
  }
  if (r.has_truth_trajectory) {
    o << ", \"slam_before\": " << trajectoryJson(f.slam_before);
    if (f.has_without) o << ", \"slam_without_sensors\": " << trajectoryJson(f.slam_without);
  }
  o << ", \"sensors\": [";
  for (size_t i = 0; i < f.sensors.size(); ++i) {
    const auto& s = f.sensors[i];
    o << (i ? ", " : "") << "{\"id\": " << s.id << ", \"refined\": " << (s.refined ? "true" : "false")
      << ", \"observable\": " << (s.observable ? "true" : "false")
      << ", \"consistent\": " << (s.consistent ? "true" : "false") << ", \"conflicts\": " << s.conflicts
      << ", \"residuals\": " << s.residuals << ", \"keyframes\": " << s.keyframes
      << ", \"rms_m\": " << num(s.rms) << ", \"weak_std_xy_m\": " << num(s.weak_std_xy)
      << ", \"weak_direction_deg\": " << num(rad2deg(s.weak_direction))
      << ", \"yaw_std_deg\": " << num(rad2deg(s.yaw_std))
      << ", \"robot\": {\"candidates\": " << s.robot_candidates
      << ", \"detections\": " << s.robot_detections << ", \"used\": " << s.robot_detections_used
      << ", \"fit\": " << (s.robot_fit ? "true" : "false")
      << ", \"from_search\": " << (s.robot_from_search ? "true" : "false")
      << ", \"message\": " << quoted(s.robot_message)
      << ", \"clock_offset_s\": " << num(s.clock_offset)
      << ", \"clock_offset_std_s\": " << num(s.clock_offset_std)
      << ", \"clock_observable\": " << (s.clock_observable ? "true" : "false")
      << ", \"rms_m\": " << num(s.robot_rms) << ", \"coverage\": " << num(s.robot_coverage);
    const auto tc = r.truth_clock_offset.find(s.id);
    if (tc != r.truth_clock_offset.end()) o << ", \"true_clock_offset_s\": " << num(tc->second);
    o << "}"
      << ", \"before\": {\"x\": " << num(s.before.x, 9) << ", \"y\": " << num(s.before.y, 9)
      << ", \"yaw_deg\": " << num(rad2deg(s.before.yaw), 9) << "}";
    const auto t = r.truth.find(s.id);
    if (t != r.truth.end()) o << errorJson("error_before", poseError(s.before, t->second));
    o << "}";
  }
  o << "], \"relocated\": [";
  for (size_t i = 0; i < f.relocated.size(); ++i) {
    const auto& x = f.relocated[i];
    o << (i ? ", " : "") << "{\"id\": " << x.id << ", \"why\": " << quoted(x.why)
      << ", \"state\": " << quoted(x.state) << ", \"best_score\": " << num(x.best_score)
      << ", \"second_score\": " << num(x.second_score) << ", \"conflict_ratio\": " << num(x.conflict_ratio)
      << ", \"robot_in_view\": " << x.robot_in_view << ", \"robot_coverage\": " << num(x.robot_coverage)
      << ", \"seconds\": " << num(x.seconds) << ", \"search_s\": " << num(x.search_seconds)
      << ", \"evaluated\": " << x.evaluated << ", \"map_m\": [" << num(x.map_width_m) << ", "
      << num(x.map_height_m) << ", " << num(x.map_resolution) << "], \"modes\": [";
    const auto t = r.truth.find(x.id);
    for (size_t k = 0; k < x.modes.size(); ++k) {
      const auto& m = x.modes[k];
      o << (k ? ", " : "") << "{\"x\": " << num(m.pose.x) << ", \"y\": " << num(m.pose.y)
        << ", \"yaw_deg\": " << num(rad2deg(m.pose.yaw)) << ", \"score\": " << num(m.score)
        << ", \"consistent\": " << (m.consistent ? "true" : "false")
        << ", \"residuals\": " << m.residuals << ", \"conflicts\": " << m.conflicts;
      if (t != r.truth.end()) o << errorJson("error", poseError(m.pose, t->second));
      o << "}";
    }
    o << "]}";
  }
  o << "]}";
  return o.str();
}
}  // namespace

std::string reportJson(const ReplayReport& r) {
  std::ostringstream o;
  o << "{\n  \"mode\": " << quoted(r.mode) << ",\n  \"profile\": " << quoted(r.profile)
    << ",\n  \"seed\": " << r.seed
    << ",\n  \"bag\": " << quoted(r.bag) << ",\n  \"particles\": " << r.particles
    << ",\n  \"keyframes\": " << r.keyframes << ",\n  \"proposals_fitted\": " << r.proposals_fitted
    << ",\n  \"proposals_needed\": " << r.proposals_needed
    << ",\n  \"slips_checked\": " << r.slips_checked
    << ",\n  \"slips_corrected\": " << r.slips_corrected
    << ",\n  \"interrupted\": " << (r.interrupted ? "true" : "false");
  if (!r.read_error.empty()) o << ",\n  \"read_error\": " << quoted(r.read_error);
  o << ",\n  \"sensors\": [";
  for (size_t i = 0; i < r.calibration.sensors.size(); ++i) {
    const auto& e = r.calibration.sensors[i];
    o << (i ? ",\n" : "\n") << "    {\"id\": " << e.id << ", \"frame\": " << quoted(e.frame)
      << ", \"estimate\": {\"x\": " << num(e.pose.x, 9) << ", \"y\": " << num(e.pose.y, 9)
      << ", \"yaw_deg\": " << num(rad2deg(e.pose.yaw), 9)
      << "}, \"state\": " << quoted(toString(e.state)) << ", \"matched_cells\": " << e.matched_cells
      << ", \"slope_diff_deg\": " << num(e.slope_diff_deg);
    if (i < r.sensors.size()) {
      const auto& s = r.sensors[i];
      o << ", \"comparisons\": " << s.comparisons.size() << ", \"matched_per_comparison\": [";
      for (size_t k = 0; k < s.comparisons.size(); ++k)
        o << (k ? ", " : "") << s.comparisons[k].matched_cells;
      o << "], \"slope_deg_per_comparison\": [";
      for (size_t k = 0; k < s.comparisons.size(); ++k)
        o << (k ? ", " : "") << num(rad2deg(s.comparisons[k].slope_diff), 4);
      o << "]";
      if (s.most_matched_cells >= 0)
        o << ", \"most_matched_estimate\": {\"x\": " << num(s.most_matched_pose.x, 9)
          << ", \"y\": " << num(s.most_matched_pose.y, 9)
          << ", \"yaw_deg\": " << num(rad2deg(s.most_matched_pose.yaw), 9) << "}";
      o << ", \"rejected_scans\": " << s.rejected_scans << ", \"robot_seeds\": " << s.robot_seeds
        << ", \"search_seeds\": " << s.search_seeds;
    }
    const bool has_mapping = i < r.mapping_calibration.sensors.size();
    if (has_mapping) {
      const CalibrationEntry& m = r.mapping_calibration.sensors[i];
      o << ", \"mapping_estimate\": {\"x\": " << num(m.pose.x, 9) << ", \"y\": " << num(m.pose.y, 9)
        << ", \"yaw_deg\": " << num(rad2deg(m.pose.yaw), 9) << ", \"state\": "
        << quoted(toString(m.state)) << "}";
    }
    const auto t = r.truth.find(e.id);
    if (t != r.truth.end()) {
      o << errorJson("error", poseError(e.pose, t->second));
      for (const auto& [key, errors] : {std::make_pair("local_error", &r.local_error),
                                        std::make_pair("aligned_error", &r.aligned_error)}) {
        const auto it = errors->find(e.id);
        if (it != errors->end()) o << errorJson(key, it->second);
      }
      if (has_mapping) {
        o << errorJson("mapping_error",
                       poseError(r.mapping_calibration.sensors[i].pose, t->second));
        const auto ml = r.mapping_local_error.find(e.id);
        if (ml != r.mapping_local_error.end()) o << errorJson("mapping_local_error", ml->second);
      }
      if (i < r.sensors.size() && r.sensors[i].most_matched_cells >= 0)
        o << errorJson("most_matched_error", poseError(r.sensors[i].most_matched_pose, t->second));
    }
    o << "}";
  }
  o << "\n  ],\n  \"slam\": {";
  if (r.has_truth_trajectory)
    o << "\"ate_rmse_m\": " << num(r.slam.ate_rmse) << ", \"final_xy_m\": " << num(r.slam.final_xy)
      << ", \"final_yaw_deg\": " << num(rad2deg(r.slam.final_yaw))
      << ", \"max_xy_m\": " << num(r.slam.max_xy) << ", \"ate_aligned_m\": "
      << num(r.slam.ate_aligned) << ", \"matched_poses\": " << r.slam.matched;
  o << "},\n  \"refinement\": " << refinementJson(r);
  o << ",\n  \"timing\": {\"wall_s\": " << num(r.timing.wall_s)
    << ", \"bag_s\": " << num(r.timing.bag_s) << ", \"realtime_factor\": "
    << num(r.timing.wall_s > 0 ? r.timing.bag_s / r.timing.wall_s : 0.0)
    << ", \"scan_ms_p50\": " << num(percentile(r.timing.scan_ms, 50))
    << ", \"scan_ms_p99\": " << num(percentile(r.timing.scan_ms, 99))
    << ", \"scans\": " << r.timing.scan_ms.size() << ", \"live_fit_s\": " << num(r.timing.live_fit_s)
    << ", \"live_fits\": " << r.timing.live_fits << ", \"live_seeds\": " << r.timing.live_seeds
    << ", \"live_search_s\": " << num(r.timing.live_search_s)
    << ", \"live_searches\": " << r.timing.live_searches
    << ", \"live_search_seeds\": " << r.timing.live_search_seeds
    << "}\n}\n";
  return o.str();
}

namespace {
struct Canvas {
  cv::Mat img;
  double x0, y0, scale;
  cv::Point px(double x, double y) const {
    return {static_cast<int>(std::lround((x - x0) * scale)),
            static_cast<int>(std::lround(img.rows - 1 - (y - y0) * scale))};
  }
};

Canvas mapCanvas(const GridMap& m, const ReplayReport& r, const std::vector<TimedPose>& traj) {
  double xmin = 1e9, ymin = 1e9, xmax = -1e9, ymax = -1e9;
  auto grow = [&](double x, double y) {
    xmin = std::min(xmin, x);
    xmax = std::max(xmax, x);
    ymin = std::min(ymin, y);
    ymax = std::max(ymax, y);
  };
  if (!m.empty())
    for (int j = 0; j < m.height; ++j)
      for (int i = 0; i < m.width; ++i)
        if (m.at(i, j) >= 0) grow(m.origin_x + i * m.resolution, m.origin_y + j * m.resolution);
  for (const auto& [t, p] : traj) grow(p.x, p.y);
  for (const auto& e : r.calibration.sensors) grow(e.pose.x, e.pose.y);
  for (const auto& [id, p] : r.truth) grow(p.x, p.y);
  if (xmin > xmax) {
    xmin = ymin = -1;
    xmax = ymax = 1;
  }
  xmin -= 1;
  ymin -= 1;
  xmax += 1;
  ymax += 1;
  const double scale = std::min(1400.0 / (xmax - xmin), 1000.0 / (ymax - ymin));
  Canvas c{cv::Mat(static_cast<int>((ymax - ymin) * scale), static_cast<int>((xmax - xmin) * scale),
                   CV_8UC3, cv::Scalar(205, 205, 205)),
           xmin, ymin, scale};
  if (!m.empty())
    for (int j = 0; j < m.height; ++j)
      for (int i = 0; i < m.width; ++i) {
        const float p = m.at(i, j);
        if (p < 0) continue;
        const int v = static_cast<int>(255 * (1.0 - p));
        const cv::Point a =
            c.px(m.origin_x + i * m.resolution, m.origin_y + (j + 1) * m.resolution);
        const cv::Point b =
            c.px(m.origin_x + (i + 1) * m.resolution, m.origin_y + j * m.resolution);
        cv::rectangle(c.img, a, b, cv::Scalar(v, v, v), cv::FILLED);
      }
  return c;
}

void drawPose(Canvas& c, const Pose2& p, const cv::Scalar& col, int r) {
  const cv::Point a = c.px(p.x, p.y);
  cv::circle(c.img, a, r, col, 2, cv::LINE_AA);
  cv::arrowedLine(c.img, a, c.px(p.x + 0.6 * std::cos(p.yaw), p.y + 0.6 * std::sin(p.yaw)), col, 2,
                  cv::LINE_AA, 0, 0.3);
}

void writePng(const std::string& path, const cv::Mat& img) {
  std::vector<uchar> buf;
  cv::imencode(".png", img, buf);
  writeFileAtomic(path, std::string(buf.begin(), buf.end()));
}
}  // namespace

void drawMapFigure(const std::string& png, const GridMap& map, const ReplayReport& r,
                   const std::vector<TimedPose>& traj, const std::vector<TimedPose>& truth) {
  Canvas c = mapCanvas(map, r, traj);
  auto polyline = [&](const std::vector<TimedPose>& t, const cv::Scalar& col) {
    std::vector<cv::Point> pts;
    for (const auto& [s, p] : t) pts.push_back(c.px(p.x, p.y));
    if (pts.size() > 1) cv::polylines(c.img, pts, false, col, 2, cv::LINE_AA);
  };
  polyline(truth, cv::Scalar(0, 160, 0));
  polyline(traj, cv::Scalar(0, 140, 255));
  for (size_t i = 0; i < r.calibration.sensors.size(); ++i) {
    const auto& e = r.calibration.sensors[i];
    if (i < r.sensors.size() && r.sensors[i].config.has_initial_pose) {
      drawPose(c, r.sensors[i].config.initial_pose, cv::Scalar(255, 80, 0), 7);  // blue: initial
      const double range =
          r.sensors[i].config.monitoring_range > 0 ? r.sensors[i].config.monitoring_range : 5.0;
      cv::circle(c.img, c.px(e.pose.x, e.pose.y), static_cast<int>(range * c.scale),
                 cv::Scalar(230, 170, 120), 1, cv::LINE_AA);
    }
    const auto t = r.truth.find(e.id);
    if (t != r.truth.end()) drawPose(c, t->second, cv::Scalar(0, 170, 0), 9);  // green: actual
    drawPose(c, e.pose, cv::Scalar(0, 0, 230), 5);                             // red: estimated
    cv::putText(c.img, "sensor " + std::to_string(e.id), c.px(e.pose.x + 0.3, e.pose.y + 0.3),
                cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  cv::putText(
      c.img,
      "blue: initial guess  green: actual  red: estimated  orange: SLAM path  green line: truth",
      {10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  writePng(png, c.img);
}

void drawComparisonsFigure(const std::string& png, const ReplayReport& r) {
  const int w = 900, rowh = 220;
  const int n = std::max<size_t>(1, r.sensors.size());
  cv::Mat img(rowh * n, w, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int s = 0; s < static_cast<int>(r.sensors.size()); ++s) {
    const auto& cmp = r.sensors[s].comparisons;
    const int top = s * rowh + 30, h = rowh - 60, left = 60, right = w - 60;
    cv::rectangle(img, {left, top}, {right, top + h}, cv::Scalar(0, 0, 0), 1);
    cv::putText(img,
                "sensor " + std::to_string(r.sensors[s].config.id) +
                    ": matched cells (blue, left), |slope diff| deg (red, right)",
                {left, top - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    if (cmp.empty()) continue;
    int maxm = 1;
    double maxs = 1.0;
    for (const auto& c : cmp) {
      maxm = std::max(maxm, c.matched_cells);
      if (std::isfinite(c.slope_diff)) maxs = std::max(maxs, std::fabs(rad2deg(c.slope_diff)));
    }
    for (size_t k = 0; k < cmp.size(); ++k) {
      const int x = left + static_cast<int>((k + 0.5) * (right - left) / cmp.size());
      const int ym =
          top + h - static_cast<int>(h * cmp[k].matched_cells / static_cast<double>(maxm));
      cv::circle(img, {x, ym}, 4,
                 cmp[k].accepted ? cv::Scalar(255, 0, 0) : cv::Scalar(200, 200, 200), cv::FILLED);
      if (std::isfinite(cmp[k].slope_diff)) {
        const int ys = top + h - static_cast<int>(h * std::fabs(rad2deg(cmp[k].slope_diff)) / maxs);
        cv::drawMarker(img, {x, ys}, cv::Scalar(0, 0, 255), cv::MARKER_CROSS, 8, 2);
      }
    }
    cv::putText(img, std::to_string(maxm), {5, top + 12}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(255, 0, 0), 1);
    std::ostringstream ms;
    ms << std::setprecision(3) << maxs;
    cv::putText(img, ms.str(), {right + 5, top + 12}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 255), 1);
  }
  writePng(png, img);
}

void drawSensorFigure(const std::string& png, const LocalMap& m, const std::vector<Point2>& scan) {
  const int px = 4;
  cv::Mat img(m.height() * px, m.width() * px, CV_8UC3, cv::Scalar(205, 205, 205));
  for (int idx = 0; idx < m.width() * m.height(); ++idx) {
    if (!m.observed(idx)) continue;
    const int v = static_cast<int>(255 * (1.0 - m.probability(idx)));
    const int i = idx % m.width(), j = idx / m.width();
    cv::rectangle(img, {i * px, (m.height() - 1 - j) * px},
                  {(i + 1) * px - 1, (m.height() - j) * px - 1},
                  m.isStatic(idx) ? cv::Scalar(0, 0, 0) : cv::Scalar(v, v, v), cv::FILLED);
  }
  auto toPx = [&](const Point2& p) {
    return cv::Point(
        static_cast<int>((p.x - m.geometry().origin_x) / m.resolution() * px),
        static_cast<int>((m.height() - (p.y - m.geometry().origin_y) / m.resolution()) * px));
  };
  for (const auto& q : scan) {
    const int idx = m.cellIndex(q);
    const bool matched = idx >= 0 && m.isStatic(idx);
    cv::circle(img, toPx(q), matched ? 2 : 1,
               matched ? cv::Scalar(255, 0, 0) : cv::Scalar(0, 0, 255), cv::FILLED);
  }
  const auto& rep = m.representativePoints();
  if (rep.valid) {
    cv::circle(img, toPx(rep.p1), 6, cv::Scalar(0, 220, 255), 2);
    cv::circle(img, toPx(rep.p2), 6, cv::Scalar(0, 220, 255), 2);
    cv::line(img, toPx(rep.p1), toPx(rep.p2), cv::Scalar(0, 220, 255), 1);
  }
  cv::drawMarker(img, toPx({0, 0}), cv::Scalar(0, 128, 0), cv::MARKER_TRIANGLE_UP, 12, 2);
  writePng(png, img);
}

namespace {
std::string refinementMarkdown(const ReplayReport& r) {
  const RefinementSummary& f = r.refinement;
  std::ostringstream o;
  o << std::fixed;
  if (!f.ran) {
    if (!f.skipped.empty()) o << "Joint refinement not run: " << f.skipped << "\n\n";
    return o.str();
  }
  o << "## Joint refinement\n\n" << std::setprecision(2) << f.seconds
    << " s (the whole phase after the bag, robot fits and map included: " << f.phase_seconds
    << " s: the path " << f.path_s << ", the robot fits " << f.robot_fits_s << ", the sensors "
    << f.sensors_s << ", the poses between keyframes " << f.localise_s << ", the map " << f.map_s
    << ", the searches " << f.searches_s << "); " << f.keyframes
    << " keyframes, " << f.scan_pairs << " scan pairs (" << f.loop_pairs << " loop closures, "
    << f.rejected_pairs << " loop candidates rejected for too little overlap, " << f.held_closures
    << " of them the loop search's closures, held by its match). Loop search first: "
    << f.loop_searched
    << " keyframe pairs searched, " << f.loop_matches << " matched, " << f.loop_closures
    << " kept by the pose graph (" << f.loop_missed
    << " of them loops the SLAM's path missed), " << f.loop_searches << " search(es), in "
    << std::setprecision(2) << f.loop_seconds << " s. Map spread (cells per scan point) "
    << std::setprecision(4) << f.spread_before << " with the SLAM's path, ";
  if (f.spread_loops > 0.0) o << f.spread_loops << " with the loop search's graph, ";
  o << f.spread_after;
  if (f.path_rejected)
    o << " with the refined one, which was rejected (the sensors are fitted to the "
      << (f.path_from_loops ? "graph's" : "SLAM's") << " path)";
  else
    o << " refined";
  if (f.joint_ran)
    o << "; " << f.spread_joint << " after the rounds where the sensors move the path too"
      << (f.joint_rejected ? ", which were rejected (the sensors are fitted to the refined path)"
                           : "");
  o << ".";
  if (f.scans_between > 0)
    o << " The " << f.scans_between << " poses between the keyframes: " << f.scans_localised
      << " matched against the keyframes around them, the rest moved with the keyframe before"
      << " (" << std::setprecision(2) << f.localise_seconds << " s).";
  o << "\n\n";
  if (f.odom_estimated) {
    // "+v unit (+- sd)" in \a unit x the value, \a prec decimals; or held.
    const auto part = [](double v, double sd, double scale, int prec, const char* unit) {
      return heldAtZero(v, sd) ? std::string("(held at 0)")
                               : signedFixed(scale * v, prec) + unit + " (+- " +
                                     fixed(scale * sd, prec) + ")";
    };
    o << "Odometry's systematic errors, estimated with the path: distances read "
      << part(f.odom_scale_error, f.odom_scale_error_std, 100.0, 2, " %") << ", the heading drifts "
      << part(f.odom_drift, f.odom_drift_std, rad2deg(1.0), 3, " deg per metre")
      << ", rotations read "
      << part(f.odom_rotation_scale_error, f.odom_rotation_scale_error_std, 100.0, 2, " %")
      << ".\n\n";
  }
  if (r.has_truth_trajectory) {
    const auto row = [&o](const char* what, const TrajectoryError& e) {
      o << "| " << what << " | " << e.ate_rmse << " | " << e.ate_aligned << " | " << e.final_xy
        << " |\n";
    };
    o << std::setprecision(4)
      << "| robot trajectory | ATE RMSE (m) | aligned (SE(2), m) | final error (m) |\n"
         "|---|---|---|---|\n";
    row("RBPF (before)", f.slam_before);
    if (f.has_without) row("refined without the sensors", f.slam_without);
    row("refined with the sensors", r.slam);
    o << "\n";
  }
  o << "| sensor | error before xy (m) / yaw (deg) | error after | residuals | RMS (m) | weakest "
       "std (m) along (deg) | yaw std (deg) | conflicts | verdict |\n|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& s : f.sensors) {
    o << "| " << s.id << " | ";
    const auto t = r.truth.find(s.id);
    if (t != r.truth.end()) {
      const PoseError b = poseError(s.before, t->second), a = poseError(s.after, t->second);
      o << std::setprecision(4) << b.xy << " / " << std::setprecision(3) << rad2deg(b.yaw) << " | "
        << std::setprecision(4) << a.xy << " / " << std::setprecision(3) << rad2deg(a.yaw);
    } else {
      o << "- | -";
    }
    o << " | " << s.residuals << " | " << std::setprecision(4) << s.rms << " | " << s.weak_std_xy
      << " along " << std::setprecision(0) << rad2deg(s.weak_direction) << " | "
      << std::setprecision(3) << rad2deg(s.yaw_std) << " | " << s.conflicts << " | "
      << (!s.refined        ? "not refined"
          : !s.consistent   ? "**inconsistent** (robot points in its free space)"
          : !s.observable   ? "**unobservable**"
                            : "converged")
      << " |\n";
  }
  o << "\n";
  bool any_robot = false;
  for (const auto& s : f.sensors) any_robot = any_robot || s.robot_candidates > 0;
  if (any_robot) {
    o << "The robot seen by the sensors (its footprint as a calibration target):\n\n"
         "| sensor | candidates | robot detections / used | coverage | RMS to the outline (m) | clock "
         "offset (s), refined +- the fit's std | true offset (s) | initial pose from |\n|---|---|---|---|---|---|---|---|\n";
    for (const auto& s : f.sensors) {
      o << "| " << s.id << " | " << s.robot_candidates << " | " << s.robot_detections << " / "
        << s.robot_detections_used << " | " << std::setprecision(2) << s.robot_coverage << " | ";
      if (s.robot_fit && !s.clock_observable)
        o << std::setprecision(3) << s.robot_rms << " | held at 0: the robot passed in one "
          << "direction at one speed";
      else if (s.robot_fit)
        o << std::setprecision(3) << s.robot_rms << " | " << std::showpos << std::fixed
          << std::setprecision(3) << s.clock_offset << std::noshowpos << " +- "
          << s.clock_offset_std << std::defaultfloat;
      else
        o << "- | no fit: " << s.robot_message;
      o << " | ";
      const auto tc = r.truth_clock_offset.find(s.id);
      if (tc != r.truth_clock_offset.end() || r.truth.count(s.id))
        o << std::showpos << std::fixed << std::setprecision(3)
          << (tc != r.truth_clock_offset.end() ? tc->second : 0.0) << std::noshowpos
          << std::defaultfloat;
      else
        o << "-";
      o << " | "
        << (!s.robot_fit ? "the filter" : s.robot_from_search ? "the robot's detections" : "the filter")
        << " |\n";
    }
    o << "\n";
  }
  if (!f.relocated.empty()) {
    o << "Global search (no guess):\n\n| sensor | why | best / second score | error before -> after (m) | state | search / with the fits (s) |\n"
         "|---|---|---|---|---|---|\n";
    for (const auto& x : f.relocated) {
      o << "| " << x.id << " | " << x.why << " | " << std::setprecision(3) << x.best_score << " / "
        << x.second_score << " | ";
      const auto t = r.truth.find(x.id);
      if (t != r.truth.end())
        o << std::setprecision(3) << poseError(x.before, t->second).xy << " -> "
          << poseError(x.after, t->second).xy;
      else
        o << "-";
      o << " | " << x.state;
      if (x.robot_in_view)
        o << " (robot in view in " << x.robot_in_view << " scans, seen in "
          << static_cast<int>(100 * x.robot_coverage) << " %)";
      o << " | " << std::setprecision(2) << x.search_seconds << " / " << x.seconds << " |\n";
    }
    o << "\n";
  }
  return o.str();
}
}  // namespace

std::string reportMarkdown(const ReplayReport& r, const std::vector<std::string>& figures) {
  std::ostringstream o;
  o << std::fixed;
  o << "# ispace_mapshare replay report\n\n";
  if (r.interrupted) o << "**Interrupted**: the results cover the part of the bag read before it.\n\n";
  if (!r.read_error.empty())
    o << "**The bag could not be read to its end** (" << r.read_error
      << "): the results cover the part read before it.\n\n";
  o << "- bag: `" << r.bag << "`\n- mode: `" << r.mode << "`"
    << (r.profile.empty() ? std::string() : ", profile `" + r.profile + "`") << ", seed " << r.seed << ", "
    << r.particles << " particles, " << r.keyframes << " RBPF steps";
  if (r.proposals_needed > 0)
    o << ", " << r.proposals_fitted << " proposals fitted for " << r.proposals_needed
      << " particle draws (resampled copies share theirs)";
  if (r.slips_checked > 0)
    o << "; wheel slips between steps: " << r.slips_corrected << " of " << r.slips_checked
      << " scans corrected (track_scans)";
  o << "\n";
  o << std::setprecision(2) << "- timing: " << r.timing.wall_s << " s wall for " << r.timing.bag_s
    << " s of data (" << (r.timing.wall_s > 0 ? r.timing.bag_s / r.timing.wall_s : 0.0)
    << "x real time), per scan p50 " << percentile(r.timing.scan_ms, 50) << " ms, p99 "
    << percentile(r.timing.scan_ms, 99) << " ms\n";
  if (r.has_truth_trajectory)
    o << std::setprecision(3) << "- SLAM: ATE RMSE " << r.slam.ate_rmse
      << " m, final (loop closure) error " << r.slam.final_xy << " m / "
      << rad2deg(r.slam.final_yaw) << " deg\n";
  o << "\n| sensor | state | comparisons | estimate x, y (m), yaw (deg) | error xy (m) | error yaw "
       "(deg) | in the map around it: xy (m), yaw (deg) | matched cells |\n";
  o << "|---|---|---|---|---|---|---|---|\n";
  for (size_t i = 0; i < r.calibration.sensors.size(); ++i) {
    const auto& e = r.calibration.sensors[i];
    o << "| " << e.id << " | " << toString(e.state) << " | "
      << (i < r.sensors.size() ? r.sensors[i].comparisons.size() : 0) << " | "
      << std::setprecision(3) << e.pose.x << ", " << e.pose.y << ", " << std::setprecision(2)
      << rad2deg(e.pose.yaw) << " | ";
    const auto t = r.truth.find(e.id);
    if (t != r.truth.end()) {
      const PoseError pe = poseError(e.pose, t->second);
      o << std::setprecision(4) << pe.xy << " | " << std::setprecision(3) << rad2deg(pe.yaw);
    } else {
      o << "- | -";
    }
    const auto local = r.local_error.find(e.id);
    if (local != r.local_error.end())
      o << " | " << std::setprecision(4) << local->second.xy << ", " << std::setprecision(3)
        << rad2deg(local->second.yaw);
    else
      o << " | -";
    o << " | " << e.matched_cells << " |\n";
  }
  o << "\n" << refinementMarkdown(r);
  for (const auto& f : figures) o << "![" << f << "](" << f << ")\n\n";
  return o.str();
}

}  // namespace ispace_mapshare
