//! Solids from mesh files (OBJ / PLY / STL), so real object sets plug into the benchmark.

use std::fmt;
use std::path::Path;

use mmgrasp_data::mesh::read_mesh;
use mmgrasp_data::{DataError, TriMesh};
use mmgrasp_geometry::{Point3, Vector3};
use rapier3d::parry::query::PointQuery;
use rapier3d::parry::shape::{TriMesh as ParryMesh, TriMeshFlags};
use rapier3d::prelude::Vector;

/// A closed, consistently oriented triangle mesh as a solid: its signed distance is the distance to
/// the nearest triangle, negative inside (parry's pseudo-normal test).
pub struct MeshSolid {
    /// The mesh, centred and scaled.
    pub mesh: TriMesh,
    query: ParryMesh,
}

impl fmt::Debug for MeshSolid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "MeshSolid({} vertices, {} faces)",
            self.mesh.vertices.len(),
            self.mesh.faces.len()
        )
    }
}

impl PartialEq for MeshSolid {
    fn eq(&self, other: &Self) -> bool {
        self.mesh == other.mesh
    }
}

impl MeshSolid {
    /// Builds the solid from a mesh; fails on an empty or degenerate one.
    pub fn new(mesh: TriMesh) -> Result<Self, String> {
        let verts: Vec<Vector> = mesh
            .vertices
            .iter()
            .map(|v| Vector::new(v.x as f32, v.y as f32, v.z as f32))
            .collect();
        let query = ParryMesh::with_flags(
            verts,
            mesh.faces.clone(),
            TriMeshFlags::ORIENTED | TriMeshFlags::MERGE_DUPLICATE_VERTICES,
        )
        .map_err(|e| format!("not a usable triangle mesh: {e:?}"))?;
        Ok(Self { mesh, query })
    }

    /// Loads a mesh file, centres its bounding box at the origin and scales it so its longest extent
    /// is `longest_m` (m).
    pub fn from_file(path: &Path, longest_m: f64) -> Result<Self, DataError> {
        let mut mesh = read_mesh(path)?;
        if mesh.faces.is_empty() {
            return Err(DataError::format(path, "the mesh has no faces"));
        }
        let (mut lo, mut hi) = (mesh.vertices[0], mesh.vertices[0]);
        for v in &mesh.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        let extent = (hi - lo).max();
        if extent.is_nan() || extent <= 0.0 {
            return Err(DataError::format(path, "the mesh has zero extent"));
        }
        let c = (lo.coords + hi.coords) / 2.0;
        let s = longest_m / extent;
        for v in &mut mesh.vertices {
            *v = Point3::from((v.coords - c) * s);
        }
        Self::new(mesh).map_err(|m| DataError::format(path, m))
    }

    /// Signed distance, m.
    pub fn sdf(&self, p: &Point3<f64>) -> f64 {
        let proj = self
            .query
            .project_local_point(Vector::new(p.x as f32, p.y as f32, p.z as f32), false);
        let q = Vector3::new(
            f64::from(proj.point.x),
            f64::from(proj.point.y),
            f64::from(proj.point.z),
        );
        let d = (p.coords - q).norm();
        if proj.is_inside {
            -d
        } else {
            d
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cube_file_becomes_a_solid_with_the_right_distances() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cube.obj");
        mmgrasp_data::mesh::write_obj(&path, &TriMesh::cuboid(Vector3::new(1.0, 1.0, 1.0)))
            .unwrap();
        let s = MeshSolid::from_file(&path, 0.1).unwrap();
        assert!((s.sdf(&Point3::origin()) + 0.05).abs() < 1e-6);
        assert!((s.sdf(&Point3::new(0.08, 0.0, 0.0)) - 0.03).abs() < 1e-6);
        assert!(s.sdf(&Point3::new(0.0, 0.049, 0.0)) < 0.0);
    }
}
