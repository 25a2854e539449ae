//! A URDF element's geometry as a point set or a body: meshes read with mesh-loader (STL,
//! COLLADA, OBJ), `package://` resolved without ROS.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Vector3};

use super::InitError;
use crate::collision::Capsule;
use crate::model::{UrdfElement, UrdfShape};

/// Where `package://NAME/…` URIs point: `--package NAME=DIR` first, then the ament index of
/// `AMENT_PREFIX_PATH` (a sourced ROS 2 workspace), as `ament_index_python` looks them up.
#[derive(Debug, Clone, Default)]
pub struct Packages {
    /// NAME → its share directory, from the command line.
    pub given: Vec<(String, PathBuf)>,
    /// The prefixes of `AMENT_PREFIX_PATH`, in order.
    pub ament_prefixes: Vec<PathBuf>,
}

impl Packages {
    /// `given`, and the ament prefixes of the environment.
    pub fn from_env(given: Vec<(String, PathBuf)>) -> Self {
        let ament_prefixes = std::env::var_os("AMENT_PREFIX_PATH")
            .map(|v| std::env::split_paths(&v).collect())
            .unwrap_or_default();
        Self {
            given,
            ament_prefixes,
        }
    }

    /// The share directory of package `name`.
    fn share(&self, name: &str) -> Option<PathBuf> {
        if let Some((_, dir)) = self.given.iter().find(|(n, _)| n == name) {
            return Some(dir.clone());
        }
        self.ament_prefixes.iter().find_map(|prefix| {
            let marker = prefix
                .join("share/ament_index/resource_index/packages")
                .join(name);
            marker.is_file().then(|| prefix.join("share").join(name))
        })
    }

    /// The file a URDF `filename` names: `package://NAME/rest`, `file://PATH`, or a path relative
    /// to the URDF's directory.
    pub(crate) fn resolve(
        &self,
        filename: &str,
        urdf_dir: &Path,
        link: &str,
    ) -> Result<PathBuf, InitError> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (name, inside) = rest.split_once('/').unwrap_or((rest, ""));
            let Some(share) = self.share(name) else {
                return Err(InitError::Package {
                    link: link.to_string(),
                    filename: filename.to_string(),
                    package: name.to_string(),
                });
            };
            return Ok(share.join(inside));
        }
        if let Some(path) = filename.strip_prefix("file://") {
            return Ok(PathBuf::from(path));
        }
        Ok(urdf_dir.join(filename))
    }
}

/// The vertices of the mesh at `path`, scaled, in the frame the element places it.
pub(crate) fn mesh_points(
    path: &Path,
    scale: [f64; 3],
    place: &Isometry3<f64>,
    link: &str,
) -> Result<Vec<Vector3<f64>>, InitError> {
    let unreadable = |why: String| InitError::Mesh {
        link: link.to_string(),
        path: path.to_path_buf(),
        why,
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !matches!(ext.as_str(), "stl" | "dae" | "obj") {
        return Err(unreadable(format!(
            "the format {ext:?} is not read: STL, DAE (COLLADA) and OBJ are"
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| unreadable(e.to_string()))?;
    let loader = mesh_loader::Loader::default();
    // mesh-loader takes the format from the name, and reads an OBJ's material file from disk.
    let scene = loader
        .load_from_slice(&bytes, path)
        .map_err(|e| unreadable(e.to_string()))?;
    let points: Vec<Vector3<f64>> = scene
        .meshes
        .iter()
        .flat_map(|m| m.vertices.iter())
        .map(|v| {
            let p = Point3::new(
                f64::from(v[0]) * scale[0],
                f64::from(v[1]) * scale[1],
                f64::from(v[2]) * scale[2],
            );
            place.transform_point(&p).coords
        })
        .collect();
    if points.is_empty() {
        return Err(unreadable("it has no vertices".into()));
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(unreadable(
            "it has a vertex that is not a finite number".into(),
        ));
    }
    Ok(points)
}

/// What one element becomes, in its chain link's frame.
#[derive(Debug, Clone)]
pub(crate) struct Fitted {
    /// The body (unpadded).
    pub(crate) capsule: Capsule,
    /// Where it came from, for the comment beside it.
    pub(crate) source: String,
    /// The vertices it encloses (a mesh's or a box's corners); empty for a sphere, a capsule or
    /// a cylinder, which are their own bodies.
    pub(crate) points: Vec<Vector3<f64>>,
}

/// The body of one URDF element: spheres and capsules as they are, a cylinder as the capsule
/// that encloses it (the same axis and radius), a box and a mesh as their fitted capsule
/// ([`super::fit::enclosing_capsule`]).
pub(crate) fn fit_element(
    e: &UrdfElement,
    packages: &Packages,
    urdf_dir: &Path,
) -> Result<Fitted, InitError> {
    let place = e.link_from_shape;
    let at = |x: f64, y: f64, z: f64| place.transform_point(&Point3::new(x, y, z)).coords;
    let tag = if e.visual { "<visual>" } else { "<collision>" };
    let on = if e.link == e.chain_link {
        String::new()
    } else {
        format!(" of {} (fixed to it)", e.link)
    };
    let bad = |what: &str, v: f64| InitError::Shape {
        link: e.link.clone(),
        why: format!("{tag} {what} {v}: must be a finite number > 0"),
    };
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(bad(what, v))
        }
    };
    let (capsule, source, points) = match &e.shape {
        UrdfShape::Sphere { radius } => {
            let r = positive("sphere radius", *radius)?;
            (
                Capsule::sphere(at(0.0, 0.0, 0.0), r),
                format!("{tag} sphere r {r}{on}"),
                vec![],
            )
        }
        UrdfShape::Capsule { radius, length } | UrdfShape::Cylinder { radius, length } => {
            let (r, l) = (positive("radius", *radius)?, positive("length", *length)?);
            let kind = if matches!(e.shape, UrdfShape::Capsule { .. }) {
                "capsule"
            } else {
                "cylinder (its enclosing capsule)"
            };
            let c = Capsule {
                a: at(0.0, 0.0, -0.5 * l),
                b: at(0.0, 0.0, 0.5 * l),
                radius: r,
            };
            (c, format!("{tag} {kind} r {r} length {l}{on}"), vec![])
        }
        UrdfShape::Box { size } => {
            for v in size {
                positive("box size", *v)?;
            }
            let h = size.map(|s| 0.5 * s);
            let mut corners = Vec::with_capacity(8);
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    for sz in [-1.0, 1.0] {
                        corners.push(at(sx * h[0], sy * h[1], sz * h[2]));
                    }
                }
            }
            let c =
                super::fit::enclosing_capsule(&corners).ok_or_else(|| bad("box size", f64::NAN))?;
            (
                c,
                format!("{tag} box {:?} (fitted capsule){on}", size),
                corners,
            )
        }
        UrdfShape::Mesh { filename, scale } => {
            for v in scale {
                if !(v.is_finite() && *v != 0.0) {
                    return Err(bad("mesh scale", *v));
                }
            }
            let path = packages.resolve(filename, urdf_dir, &e.link)?;
            let points = mesh_points(&path, *scale, &place, &e.link)?;
            let c = super::fit::enclosing_capsule(&points).ok_or_else(|| InitError::Mesh {
                link: e.link.clone(),
                path: path.clone(),
                why: "no capsule fits its vertices".into(),
            })?;
            let scaled = if *scale == [1.0; 3] {
                String::new()
            } else {
                format!(" scale {scale:?}")
            };
            (
                c,
                format!(
                    "{tag} mesh {filename}{scaled}, {} vertices (fitted capsule){on}",
                    points.len()
                ),
                points,
            )
        }
    };
    Ok(Fitted {
        capsule,
        source,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube as OBJ and as ASCII STL, each read, scaled and placed.
    #[test]
    fn obj_and_stl_files_give_their_vertices_scaled_and_placed() {
        let dir = std::env::temp_dir().join(format!("setik_mesh_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut obj = String::new();
        for x in [0, 1] {
            for y in [0, 1] {
                for z in [0, 1] {
                    obj.push_str(&format!("v {x} {y} {z}\n"));
                }
            }
        }
        obj.push_str("f 1 2 4\nf 1 4 3\nf 5 6 8\nf 5 8 7\n");
        std::fs::write(dir.join("cube.obj"), obj).unwrap();
        let stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        std::fs::write(dir.join("tri.stl"), stl).unwrap();
        let place = Isometry3::translation(1.0, 0.0, 0.0);
        let p = mesh_points(&dir.join("cube.obj"), [2.0, 1.0, 1.0], &place, "l").unwrap();
        let max_x = p.iter().map(|v| v.x).fold(f64::MIN, f64::max);
        assert!(p.len() >= 8 && (max_x - 3.0).abs() < 1e-6, "{p:?}");
        let p = mesh_points(&dir.join("tri.stl"), [1.0; 3], &Isometry3::identity(), "l").unwrap();
        assert!(
            p.len() >= 3 && p.iter().any(|v| (v.y - 1.0).abs() < 1e-6),
            "{p:?}"
        );
        let e = mesh_points(&dir.join("cube.ply"), [1.0; 3], &place, "l")
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"ply\"") && e.contains("STL, DAE"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn package_uris_resolve_through_the_given_directory_then_the_ament_index() {
        let dir = std::env::temp_dir().join(format!("setik_ament_test_{}", std::process::id()));
        let marker = dir.join("share/ament_index/resource_index/packages");
        std::fs::create_dir_all(&marker).unwrap();
        std::fs::write(marker.join("arm_description"), "").unwrap();
        let p = Packages {
            given: vec![("given".into(), PathBuf::from("/x"))],
            ament_prefixes: vec![dir.clone()],
        };
        let here = Path::new("/urdf");
        assert_eq!(
            p.resolve("package://given/m/a.stl", here, "l").unwrap(),
            PathBuf::from("/x/m/a.stl")
        );
        assert_eq!(
            p.resolve("package://arm_description/m/a.stl", here, "l")
                .unwrap(),
            dir.join("share/arm_description/m/a.stl")
        );
        assert_eq!(
            p.resolve("file:///abs/a.stl", here, "l").unwrap(),
            PathBuf::from("/abs/a.stl")
        );
        assert_eq!(
            p.resolve("m/a.stl", here, "l").unwrap(),
            PathBuf::from("/urdf/m/a.stl")
        );
        let e = p
            .resolve("package://other/a.stl", here, "link_3")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("link_3") && e.contains("--package other=DIR"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
