//! Object particles from fixed depth cameras: back-project each camera's
//! 16-bit depth image, fuse the clouds in the world frame, crop to the
//! workspace, drop the table, remove statistical outliers, even out the
//! density on a voxel grid and pick `n` particles by farthest-point sampling.
//! A virtual camera ([`render_depth`]) renders depth images by ray casting,
//! for tests and the pseudo-real domain.
//!
//! Cameras follow the OpenCV convention (x right, y down, z forward);
//! `world_from_camera` maps camera coordinates to the world (table) frame, in
//! which the table top is the plane z = `table_z`.

use crate::error::{DataError, Result};
use crate::ply::write_ply;
use dexwm_cloud::{Cloud, PlyEncoding, farthest_point_sampling};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// One calibrated depth camera, in the conventions of OpenCV and librealsense
/// (`rs2_intrinsics` without distortion): the centre of pixel (u, v) is at
/// whole-number coordinates (u, v), so pixel (0, 0)'s centre is (0, 0) and a
/// centred principal point of a `w`-pixel image is `(w - 1) / 2`; x right, y
/// down, z along the optical axis; depth is the distance along the optical
/// axis (not along the ray), in units of `depth_scale` metres. A point at
/// pixel (u, v) and depth z is `z · ((u - cx) / fx, (v - cy) / fy, 1)` in the
/// camera frame, as `rs2_deproject_pixel_to_point` gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Name; its depth image is `<name>.png` in a frame folder.
    pub name: String,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point x (pixels; RealSense `ppx`, OpenCV `cx`).
    pub cx: f64,
    /// Principal point y (pixels; RealSense `ppy`, OpenCV `cy`).
    pub cy: f64,
    /// Metres per depth unit (RealSense: 0.001, or 0.0001 in high-accuracy mode).
    pub depth_scale: f64,
    /// Camera-to-world transform, 4 × 4 row-major.
    pub world_from_camera: [[f64; 4]; 4],
}

impl Camera {
    fn check(&self, file: &Path) -> Result<()> {
        let bad = |reason: String| DataError::Format { path: file.to_path_buf(), reason };
        let finite = [self.fx, self.fy, self.cx, self.cy, self.depth_scale].iter().all(|v| v.is_finite())
            && self.world_from_camera.iter().flatten().all(|v| v.is_finite());
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 || self.depth_scale <= 0.0 {
            return Err(bad(format!(
                "camera {:?}: fx, fy and depth_scale must be positive and every value finite",
                self.name
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(bad(format!("camera {:?}: empty image size {}x{}", self.name, self.width, self.height)));
        }
        let r = &self.world_from_camera;
        let bottom = r[3] == [0.0, 0.0, 0.0, 1.0];
        // The rotation block must be orthonormal (a calibration, not any matrix).
        let ortho = (0..3).all(|i| {
            (0..3).all(|j| {
                let d: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                (d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-4
            })
        });
        if !bottom || !ortho {
            return Err(bad(format!("camera {:?}: world_from_camera is not a rigid transform", self.name)));
        }
        Ok(())
    }

    /// The world point of pixel (u, v) (its centre at whole-number u, v) at
    /// `depth` metres along the optical axis.
    pub fn pixel_to_world(&self, u: f64, v: f64, depth: f64) -> [f64; 3] {
        let p = [(u - self.cx) / self.fx * depth, (v - self.cy) / self.fy * depth, depth];
        let m = &self.world_from_camera;
        [0, 1, 2].map(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3])
    }

    /// The camera centre and the world direction of the ray through pixel (u, v) (unit length).
    pub fn ray(&self, u: f64, v: f64) -> ([f64; 3], [f64; 3]) {
        let m = &self.world_from_camera;
        let d = [(u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0];
        let w = [0, 1, 2].map(|i| m[i][0] * d[0] + m[i][1] * d[1] + m[i][2] * d[2]);
        let n = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        ([m[0][3], m[1][3], m[2][3]], w.map(|c| c / n))
    }
}

/// Reads a cameras file: a JSON list of [`Camera`]s. Every error names the file
/// and, where it can, the camera and the field.
pub fn read_cameras(path: impl AsRef<Path>) -> Result<Vec<Camera>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| DataError::Io { path: path.to_path_buf(), source })?;
    let cameras: Vec<Camera> = serde_json::from_str(&text)
        .map_err(|e| DataError::Format { path: path.to_path_buf(), reason: format!("cameras: {e}") })?;
    if cameras.is_empty() {
        return Err(DataError::Format { path: path.to_path_buf(), reason: "no cameras".into() });
    }
    for (i, c) in cameras.iter().enumerate() {
        c.check(path)?;
        if cameras[..i].iter().any(|o| o.name == c.name) {
            return Err(DataError::Format { path: path.to_path_buf(), reason: format!("camera {:?} twice", c.name) });
        }
    }
    Ok(cameras)
}

/// A 16-bit depth image (0 = no reading), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// Depth units per pixel.
    pub depth: Vec<u16>,
}

/// Reads a 16-bit grayscale PNG depth image.
pub fn read_depth_png(path: impl AsRef<Path>) -> Result<DepthImage> {
    let path = path.as_ref();
    let bad = |reason: String| DataError::Format { path: path.to_path_buf(), reason };
    let file = std::fs::File::open(path).map_err(|source| DataError::Io { path: path.to_path_buf(), source })?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(|e| bad(format!("not a PNG image: {e}")))?;
    let info = reader.info();
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        return Err(bad(format!(
            "a depth image must be 16-bit grayscale, found {:?} {:?}",
            info.bit_depth, info.color_type
        )));
    }
    let (width, height) = (info.width, info.height);
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buf).map_err(|e| bad(format!("truncated or corrupt PNG: {e}")))?;
    let depth = buf[..frame.buffer_size()].chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
    Ok(DepthImage { width, height, depth })
}

/// Writes a 16-bit grayscale PNG depth image.
pub fn write_depth_png(path: impl AsRef<Path>, image: &DepthImage) -> Result<()> {
    let path = path.as_ref();
    let io = |source: std::io::Error| DataError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), image.width, image.height);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Sixteen);
    let bad = |e: png::EncodingError| DataError::Format { path: path.to_path_buf(), reason: e.to_string() };
    let mut writer = encoder.write_header().map_err(bad)?;
    let bytes: Vec<u8> = image.depth.iter().flat_map(|d| d.to_be_bytes()).collect();
    writer.write_image_data(&bytes).map_err(bad)
}

/// Renders what `camera` sees: `hit(origin, direction)` returns the distance
/// along the ray to the nearest surface, if any; the result stores the depth
/// along the optical axis, quantised to the camera's depth units.
pub fn render_depth(camera: &Camera, hit: &dyn Fn([f64; 3], [f64; 3]) -> Option<f64>) -> DepthImage {
    let mut depth = vec![0u16; (camera.width * camera.height) as usize];
    let axis = [camera.world_from_camera[0][2], camera.world_from_camera[1][2], camera.world_from_camera[2][2]];
    for v in 0..camera.height {
        for u in 0..camera.width {
            let (o, d) = camera.ray(u as f64, v as f64);
            if let Some(t) = hit(o, d) {
                let z = t * (d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2]);
                let units = (z / camera.depth_scale).round();
                if units > 0.0 && units < u16::MAX as f64 {
                    depth[(v * camera.width + u) as usize] = units as u16;
                }
            }
        }
    }
    DepthImage { width: camera.width, height: camera.height, depth }
}

/// Parameters of [`perceive`]. Recorded with perceived data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// Workspace box in the world frame: lower corner (m).
    pub workspace_min: [f64; 3],
    /// Workspace box: upper corner (m).
    pub workspace_max: [f64; 3],
    /// Height of the table top in the world frame (m).
    pub table_z: f64,
    /// Points below `table_z + table_margin` are the table (m).
    pub table_margin: f64,
    /// Neighbours of the statistical outlier test.
    pub outlier_neighbours: usize,
    /// A point is an outlier where its mean neighbour distance exceeds the
    /// cloud's mean by this many standard deviations.
    pub outlier_std: f64,
    /// Voxel size that evens out the density of overlapping views (m).
    pub voxel: f64,
    /// Readings farther than this from the camera are dropped (m).
    pub max_depth: f64,
    /// Points closer than this to a hand point (its particles or mesh vertices,
    /// passed to [`perceive`]) are the hand, not the object (m).
    pub exclude_radius: f64,
    /// Surface reconstruction for an object resting on the table (clay, a box):
    /// the seen cloud is taken as a height field over its footprint, and the
    /// surfaces no camera sees are closed — the underside on the table, the
    /// lower sides down to it, and unseen cells of the top (filled from their
    /// neighbours). Off: particles lie on the seen surface only. Wrong for
    /// shapes that overhang their footprint (a sphere's lower half).
    pub close_resting: bool,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            workspace_min: [-0.25, -0.25, -0.01],
            workspace_max: [0.25, 0.25, 0.3],
            table_z: 0.0,
            table_margin: 0.002,
            outlier_neighbours: 8,
            outlier_std: 2.5,
            voxel: 0.002,
            max_depth: 2.0,
            exclude_radius: 0.008,
            close_resting: false,
        }
    }
}

/// What [`perceive`] found: the particles and how each stage and camera contributed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Perceived {
    /// The object particles (world frame).
    pub particles: Vec<[f32; 3]>,
    /// Points per stage: back-projected, in the workspace, above the table, inliers, voxels.
    pub stages: Vec<(String, usize)>,
    /// Per camera: its points in the fused object cloud, and the share of
    /// particles it saw (within two voxels of one of its points).
    pub coverage: Vec<CameraCoverage>,
    /// Where an assumption of the pipeline looks broken (an object that
    /// overhangs its footprint under `close_resting`), one line each.
    pub warnings: Vec<String>,
}

/// One camera's share of a perceived cloud.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraCoverage {
    /// The camera.
    pub camera: String,
    /// Its points in the object cloud after cropping and the table.
    pub points: usize,
    /// Fraction of the particles it saw.
    pub particles_seen: f64,
}

/// Squared-distance neighbour search over a uniform grid.
struct Grid {
    cell: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl Grid {
    fn new(points: &[[f64; 3]], cell: f64) -> Self {
        let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        for (i, p) in points.iter().enumerate() {
            cells.entry(Self::key(p, cell)).or_default().push(i);
        }
        Self { cell, cells }
    }

    fn key(p: &[f64; 3], cell: f64) -> [i64; 3] {
        p.map(|c| (c / cell).floor() as i64)
    }

    /// Indices of the points within `rings` cells of `p`.
    fn around(&self, p: &[f64; 3], rings: i64) -> impl Iterator<Item = usize> + '_ {
        let k = Self::key(p, self.cell);
        (-rings..=rings).flat_map(move |dx| {
            (-rings..=rings).flat_map(move |dy| {
                (-rings..=rings).flat_map(move |dz| {
                    self.cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]).into_iter().flatten().copied()
                })
            })
        })
    }
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// Object particles from one frame of every camera: `frames[i]` is camera
/// `i`'s depth image; `source` names the frame in errors, which also name the
/// camera (size mismatch, nothing seen). With `dump`, every stage's cloud is
/// written there as PLY (`1_object.ply`, `2_inliers.ply`, `3_voxels.ply`, `4_particles.ply`).
/// Points within `config.exclude_radius` of a point of `exclude` (the hand) are dropped.
pub fn perceive(
    cameras: &[Camera],
    frames: &[DepthImage],
    n: usize,
    config: &PerceptionConfig,
    source: &Path,
    dump: Option<&Path>,
    exclude: &[[f32; 3]],
) -> Result<Perceived> {
    let write = |name: &str, points: Vec<[f32; 3]>| -> Result<()> {
        match dump {
            Some(dir) => write_ply(dir.join(name), &Cloud::from_points(points), PlyEncoding::BinaryLittleEndian),
            None => Ok(()),
        }
    };
    let as_f32 = |pts: &[[f64; 3]]| pts.iter().map(|p| p.map(|v| v as f32)).collect::<Vec<_>>();
    let bad = |reason: String| DataError::Perception { path: source.to_path_buf(), reason };
    if cameras.len() != frames.len() {
        return Err(bad(format!("{} cameras but {} depth images", cameras.len(), frames.len())));
    }
    if n == 0 || !config.voxel.is_finite() || config.voxel <= 0.0 || config.outlier_neighbours == 0 {
        return Err(bad("n, voxel and outlier_neighbours must be positive".into()));
    }
    let mut stages = Vec::new();
    let mut warnings = Vec::new();
    // Back-project, crop, drop the table and the hand; remember which camera saw each point.
    let hand: Vec<[f64; 3]> = exclude.iter().map(|p| p.map(|v| v as f64)).collect();
    let hand_grid = Grid::new(&hand, config.exclude_radius.max(1e-6));
    let r2 = config.exclude_radius * config.exclude_radius;
    let near_hand = |p: &[f64; 3]| !hand.is_empty() && hand_grid.around(p, 1).any(|j| dist2(p, &hand[j]) < r2);
    let (mut points, mut owner) = (Vec::new(), Vec::new());
    let mut raw = 0;
    for (ci, (cam, img)) in cameras.iter().zip(frames).enumerate() {
        if (img.width, img.height) != (cam.width, cam.height) {
            return Err(bad(format!(
                "camera {:?}: depth image is {}x{}, the camera is {}x{}",
                cam.name, img.width, img.height, cam.width, cam.height
            )));
        }
        if img.depth.iter().all(|&d| d == 0) {
            return Err(bad(format!("camera {:?}: the depth image has no readings (all zero)", cam.name)));
        }
        for v in 0..img.height {
            for u in 0..img.width {
                let d = img.depth[(v * img.width + u) as usize];
                if d == 0 {
                    continue;
                }
                let z = d as f64 * cam.depth_scale;
                if z > config.max_depth {
                    continue;
                }
                raw += 1;
                let p = cam.pixel_to_world(u as f64, v as f64, z);
                let inside = (0..3).all(|k| p[k] >= config.workspace_min[k] && p[k] <= config.workspace_max[k]);
                if inside && p[2] > config.table_z + config.table_margin && !near_hand(&p) {
                    points.push(p);
                    owner.push(ci);
                }
            }
        }
    }
    stages.push(("back-projected".to_string(), raw));
    stages.push(("object (workspace, above the table)".to_string(), points.len()));
    write("1_object.ply", as_f32(&points))?;
    if points.len() < n {
        return Err(bad(format!(
            "the cameras see {} object points; {n} particles were asked for (check the workspace box and table_z)",
            points.len()
        )));
    }
    // Statistical outlier removal: mean distance to the k nearest neighbours.
    let k = config.outlier_neighbours;
    let grid = Grid::new(&points, config.voxel * 2.0);
    // One neighbour buffer for every point: no allocation per point.
    let mut d: Vec<f64> = Vec::new();
    let mut mean_knn = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        let mut rings = 1;
        d.clear();
        while d.len() < k && rings <= 8 {
            d.clear();
            d.extend(grid.around(p, rings).filter(|&j| j != i).map(|j| dist2(p, &points[j])));
            rings *= 2;
        }
        d.sort_by(f64::total_cmp);
        let m = d.len().min(k).max(1);
        // Points with fewer than k neighbours in reach are penalised as isolated.
        mean_knn.push(d.iter().take(m).map(|x| x.sqrt()).sum::<f64>() / m as f64 + if d.len() < k { 1.0 } else { 0.0 });
    }
    let mean = mean_knn.iter().sum::<f64>() / mean_knn.len() as f64;
    let sd = (mean_knn.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / mean_knn.len() as f64).sqrt();
    let limit = mean + config.outlier_std * sd;
    let keep: Vec<usize> = (0..points.len()).filter(|&i| mean_knn[i] <= limit).collect();
    let (inliers, inlier_owner): (Vec<[f64; 3]>, Vec<usize>) = keep.iter().map(|&i| (points[i], owner[i])).unzip();
    stages.push(("inliers".to_string(), inliers.len()));
    write("2_inliers.ply", as_f32(&inliers))?;
    // One point per voxel (the centroid), so overlapping views do not weigh twice.
    let mut voxels: HashMap<[i64; 3], ([f64; 3], usize)> = HashMap::new();
    for p in &inliers {
        let e = voxels.entry(Grid::key(p, config.voxel)).or_insert(([0.0; 3], 0));
        for (sum, v) in e.0.iter_mut().zip(p) {
            *sum += v;
        }
        e.1 += 1;
    }
    let mut keys: Vec<_> = voxels.keys().copied().collect();
    keys.sort();
    let even: Vec<[f32; 3]> = keys
        .iter()
        .map(|key| {
            let (s, c) = voxels[key];
            s.map(|v| (v / c as f64) as f32)
        })
        .collect();
    stages.push(("voxels".to_string(), even.len()));
    write("3_voxels.ply", even.clone())?;
    let even = if config.close_resting {
        let mut closed = even;
        // Closed surfaces near the hand are masked like seen points there.
        let (hidden, overhang) = close_resting(&closed, config.table_z, config.voxel);
        if overhang > OVERHANG_WARNING {
            warnings.push(format!(
                "{:.0} % of the footprint's edge is seen only from {:.0} mm above the table up: the object \
                 seems to overhang its footprint (a lying cylinder, a sphere), and close_resting fills the space \
                 under the overhang with points in the air; turn close_resting off for such objects",
                overhang * 100.0,
                OVERHANG_HEIGHT_CELLS * config.voxel * 1e3
            ));
        }
        closed.extend(hidden.into_iter().filter(|p| !near_hand(&p.map(|v| v as f64))));
        stages.push(("closed on the table".to_string(), closed.len()));
        write("3b_closed.ply", closed.clone())?;
        closed
    } else {
        even
    };
    if even.len() < n {
        return Err(bad(format!(
            "{} voxels of {} m hold the object; {n} particles were asked for (use a smaller voxel)",
            even.len(),
            config.voxel
        )));
    }
    let particles: Vec<[f32; 3]> = farthest_point_sampling(&even, n, 0).into_iter().map(|i| even[i]).collect();
    write("4_particles.ply", particles.clone())?;
    // Coverage: which camera's points support each particle.
    let seen = Grid::new(&inliers, config.voxel * 2.0);
    let coverage = cameras
        .iter()
        .enumerate()
        .map(|(ci, cam)| {
            let seen_by = particles
                .iter()
                .filter(|p| {
                    let q = p.map(|v| v as f64);
                    seen.around(&q, 1)
                        .any(|j| inlier_owner[j] == ci && dist2(&q, &inliers[j]) <= (2.0 * config.voxel).powi(2))
                })
                .count();
            CameraCoverage {
                camera: cam.name.clone(),
                points: inlier_owner.iter().filter(|&&o| o == ci).count(),
                particles_seen: seen_by as f64 / particles.len() as f64,
            }
        })
        .collect();
    Ok(Perceived { particles, stages, coverage, warnings })
}

/// Reads `<frames>/<camera>.png` for every camera of `cameras_file` and perceives them.
pub fn perceive_files(
    cameras_file: impl AsRef<Path>,
    frames: impl AsRef<Path>,
    n: usize,
    config: &PerceptionConfig,
    dump: Option<&Path>,
) -> Result<Perceived> {
    let cameras = read_cameras(cameras_file.as_ref())?;
    let dir = frames.as_ref();
    let images =
        cameras.iter().map(|c| read_depth_png(dir.join(format!("{}.png", c.name)))).collect::<Result<Vec<_>>>()?;
    perceive(&cameras, &images, n, config, dir, dump, &[])
}

/// A camera at `eye` looking at `target` with the world's +z up in the image
/// (OpenCV axes), for tests and virtual rigs.
#[allow(clippy::too_many_arguments)]
pub fn look_at(
    name: &str,
    eye: [f64; 3],
    target: [f64; 3],
    width: u32,
    height: u32,
    f: f64,
    depth_scale: f64,
) -> Camera {
    let norm = |v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    };
    let cross =
        |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let z = norm([target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]]);
    let x = norm(cross(z, [0.0, 0.0, 1.0]));
    let y = cross(z, x);
    let m = [[x[0], y[0], z[0], eye[0]], [x[1], y[1], z[1], eye[1]], [x[2], y[2], z[2], eye[2]], [0.0, 0.0, 0.0, 1.0]];
    Camera {
        name: name.into(),
        width,
        height,
        fx: f,
        fy: f,
        cx: (width as f64 - 1.0) / 2.0,
        cy: (height as f64 - 1.0) / 2.0,
        depth_scale,
        world_from_camera: m,
    }
}

/// The surfaces of an object resting on the table that the cameras cannot see,
/// as points `cell` apart. The object is taken as a height field over its
/// footprint: the `cell`-sized columns holding seen points, with every hole the
/// outside cannot reach (a flood fill that does not pass one-column gaps) filled
/// in. Returns points for unseen top cells (their neighbours' mean top), the
/// underside at `table_z`, and the sides of the footprint's border columns from
/// the table up to where the cameras saw them.
/// A footprint edge column whose lowest seen point is this many voxels above
/// the table was seen from the side only higher up: the side curves inward.
const OVERHANG_HEIGHT_CELLS: f64 = 3.0;

/// Above this share of such edge columns, perception warns of an overhang.
/// A resting block's sides are seen down to the table (no warning in the
/// tests); a sphere's are not (100 % of its edge columns, 6 mm and more up).
const OVERHANG_WARNING: f64 = 0.5;

/// The hidden faces of an object resting on the table (its underside, the
/// sides below what was seen), and the share of the footprint's edge columns
/// whose lowest seen point is [`OVERHANG_HEIGHT_CELLS`] above the table.
fn close_resting(seen: &[[f32; 3]], table_z: f64, cell: f64) -> (Vec<[f32; 3]>, f64) {
    let key = |p: &[f32; 3]| [(p[0] as f64 / cell).floor() as i64, (p[1] as f64 / cell).floor() as i64];
    // Per column: highest and lowest seen point.
    let mut columns: HashMap<[i64; 2], (f64, f64)> = HashMap::new();
    for p in seen {
        let z = p[2] as f64;
        let e = columns.entry(key(p)).or_insert((z, z));
        (e.0, e.1) = (e.0.max(z), e.1.min(z));
    }
    if columns.is_empty() {
        return (Vec::new(), 0.0);
    }
    let (lo, hi) = columns.keys().fold(([i64::MAX; 2], [i64::MIN; 2]), |(lo, hi), k| {
        ([lo[0].min(k[0]), lo[1].min(k[1])], [hi[0].max(k[0]), hi[1].max(k[1])])
    });
    let (lo, hi) = ([lo[0] - 2, lo[1] - 2], [hi[0] + 2, hi[1] + 2]);
    let (w, h) = ((hi[0] - lo[0] + 1) as usize, (hi[1] - lo[1] + 1) as usize);
    let at = |k: [i64; 2]| (k[0] - lo[0]) as usize * h + (k[1] - lo[1]) as usize;
    let seen_at: Vec<bool> =
        (0..w * h).map(|i| columns.contains_key(&[lo[0] + (i / h) as i64, lo[1] + (i % h) as i64])).collect();
    const SIDES: [[i64; 2]; 4] = [[-1, 0], [1, 0], [0, -1], [0, 1]];
    let inside = |k: [i64; 2]| k[0] >= lo[0] && k[0] <= hi[0] && k[1] >= lo[1] && k[1] <= hi[1];
    // The outside: flood fill from a corner through columns that neither hold seen points
    // nor touch one (so it cannot slip through a one-column gap in the border) ...
    let blocked = |k: [i64; 2]| {
        seen_at[at(k)]
            || SIDES.iter().any(|d| inside([k[0] + d[0], k[1] + d[1]]) && seen_at[at([k[0] + d[0], k[1] + d[1]])])
    };
    let mut outside = vec![false; w * h];
    let mut stack = vec![lo];
    outside[at(lo)] = true;
    while let Some(k) = stack.pop() {
        for d in SIDES {
            let n = [k[0] + d[0], k[1] + d[1]];
            if inside(n) && !outside[at(n)] && !blocked(n) {
                outside[at(n)] = true;
                stack.push(n);
            }
        }
    }
    // ... then grown back over the empty columns it touches (undoing the margin).
    let touching: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let k = [lo[0] + (i / h) as i64, lo[1] + (i % h) as i64];
            !outside[i]
                && !seen_at[i]
                && SIDES.iter().any(|d| inside([k[0] + d[0], k[1] + d[1]]) && outside[at([k[0] + d[0], k[1] + d[1]])])
        })
        .collect();
    for i in touching {
        outside[i] = true;
    }
    // Holes: footprint columns with no seen point, their tops from known neighbours, inward.
    let mut top: Vec<Option<f64>> =
        (0..w * h).map(|i| columns.get(&[lo[0] + (i / h) as i64, lo[1] + (i % h) as i64]).map(|c| c.0)).collect();
    let mut holes: Vec<usize> = (0..w * h).filter(|&i| !outside[i] && !seen_at[i]).collect();
    while !holes.is_empty() {
        let mut next = Vec::new();
        let mut found = Vec::new();
        for &i in &holes {
            let k = [lo[0] + (i / h) as i64, lo[1] + (i % h) as i64];
            let known: Vec<f64> = [[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 1], [1, -1], [1, 0], [1, 1]]
                .iter()
                .map(|d| [k[0] + d[0], k[1] + d[1]])
                .filter(|&n| inside(n))
                .filter_map(|n| top[at(n)].filter(|_| !outside[at(n)]))
                .collect();
            if known.is_empty() {
                next.push(i);
            } else {
                found.push((i, known.iter().sum::<f64>() / known.len() as f64));
            }
        }
        if found.is_empty() {
            break;
        }
        for (i, t) in found {
            top[i] = Some(t);
        }
        holes = next;
    }
    let mut out = Vec::new();
    let (mut edge, mut high) = (0usize, 0usize);
    for i in (0..w * h).filter(|&i| !outside[i]) {
        let k = [lo[0] + (i / h) as i64, lo[1] + (i % h) as i64];
        let (x, y) = (((k[0] as f64 + 0.5) * cell) as f32, ((k[1] as f64 + 0.5) * cell) as f32);
        let low = match (columns.get(&k), top[i]) {
            (Some(&(_, low)), _) => low,
            (None, Some(t)) => {
                out.push([x, y, t as f32]);
                t
            }
            (None, None) => continue,
        };
        // The underside rests on the table.
        out.push([x, y, table_z as f32]);
        // A border column's side, from the table up to its lowest seen point.
        if SIDES.iter().any(|d| outside[at([k[0] + d[0], k[1] + d[1]])]) {
            if columns.contains_key(&k) {
                edge += 1;
                high += usize::from(low > table_z + OVERHANG_HEIGHT_CELLS * cell);
            }
            let mut z = table_z + cell;
            while z < low - 0.5 * cell {
                out.push([x, y, z as f32]);
                z += cell;
            }
        }
    }
    (out, if edge == 0 { 0.0 } else { high as f64 / edge as f64 })
}
